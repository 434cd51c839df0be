"""robofish_mj.openloop: hover, trim, forward speed, turns; the batch of one against the stepped swim."""

import math

import mujoco
import numpy as np
import pytest

from robofish_mj import hydro, model, openloop, plant
from robofish_mj.params import DEFAULT


@pytest.fixture(scope="module")
def runs():
    """One 10 s run per gait, shared by the tests below."""
    return {g: openloop.simulate(DEFAULT, gait=g, duration=10.0) for g in ("none", "forward", "ccw", "cw", "wave")}


def test_hover_holds_depth_and_attitude(runs):
    tr = runs["none"]
    s = tr.summary()
    assert abs(s["depth_change_m"]) < 0.002
    assert s["max_abs_pitch_deg"] < 1.0 and s["max_abs_roll_deg"] < 1.0
    assert np.max(np.abs(tr.position_ned - tr.position_ned[0])) < 0.002


def test_denser_fish_sinks():
    tr = openloop.simulate(DEFAULT.replace(masses__density_ratio=1.05), gait="none", duration=3.0)
    # 5 % excess weight: it sinks (z is positive down), by more than a few cm in 3 s
    assert tr.summary()["depth_change_m"] > 0.05
    assert np.all(np.diff(tr.position_ned[::100, 2]) > 0)


def test_ballast_trim_pitch_matches_spec_prediction():
    """+10 mm of x ballast: tan(theta) = -m_x dl / (m BG) (docs/model.md, "Ballast mechanism"),
    within 15 %."""
    m = model.load()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    ids = model.ids(m)
    reader = plant.FishState(m)
    d.ctrl[ids.ballasts[0]] = 0.010
    pitch = []
    with hydro.installed(m):
        for i in range(20000):
            mujoco.mj_step(m, d)
            if i >= 15000 and i % 10 == 0:
                pitch.append(reader.euler_ned(d)[1])
    der = model.derive()
    predicted = -math.atan(DEFAULT.masses.ballast_mass_x * 0.010 / (der.total_mass * DEFAULT.masses.cg_below_cb))
    assert math.degrees(predicted) == pytest.approx(-17.1, abs=0.1)
    assert np.mean(pitch) == pytest.approx(predicted, rel=0.15)


def test_forward_swims_head_first_at_carp_speed(runs):
    s = runs["forward"].summary()
    assert 0.105 <= s["surge_speed_mps"] <= 0.41  # carp's observed range
    assert s["surge_speed_mps"] == pytest.approx(0.184, rel=0.20)  # the paper's free-swim speed
    assert 0.2 <= s["strouhal"] <= 0.5
    assert s["mean_thrust_N"] > 0
    assert s["peak_thrust_N"] > s["mean_thrust_N"]
    assert abs(s["yaw_rate_dps"]) < 2.0
    assert s["mean_speed_mps"] == pytest.approx(s["surge_speed_mps"], rel=0.1)


def test_forward_starts_from_rest(runs):
    tr = runs["forward"]
    assert np.all(tr.velocity_body[0] == 0)
    assert tr.position_ned[-1, 0] - tr.position_ned[0, 0] > 1.0  # head first, over 1 m in 10 s


def test_turns_are_opposite_and_fast(runs):
    ccw, cw = runs["ccw"].summary(), runs["cw"].summary()
    assert ccw["yaw_rate_dps"] > 5.0  # CCW in the paper's plots = psi_dot > 0 (NED)
    assert cw["yaw_rate_dps"] < -5.0
    assert ccw["yaw_rate_dps"] == pytest.approx(-cw["yaw_rate_dps"], rel=0.1)


def test_wave_gait_swims_head_first(runs):
    s = runs["wave"].summary()
    assert 0.105 <= s["surge_speed_mps"] <= 0.41
    assert s["surge_speed_mps"] == pytest.approx(0.184, rel=0.20)  # the forward gait's bounds
    assert 0.2 <= s["strouhal"] <= 0.5
    assert s["mean_thrust_N"] > 0
    assert abs(s["yaw_rate_dps"]) < 2.0


def test_torque_drive_swims():
    """The paper's raw torque drive T = A sin(2 pi f t - i Delta) on sprung joints."""
    tr = openloop.simulate(DEFAULT.replace(servo__drive="torque"), gait="forward", duration=4.0)
    s = tr.summary()
    assert np.all(np.isfinite(tr.joint_angles))
    assert np.max(np.abs(tr.joint_angles[:, :3])) < math.radians(60)
    # head first and fast: measured 0.456 m/s, 1.48 m in 4 s (joints 26-36 deg, beyond the servo gait's);
    # the bounds leave a third for changes of the drive's parameters
    assert s["surge_speed_mps"] > 0.3 and s["mean_thrust_N"] > 0.0
    assert tr.position_ned[-1, 0] > 1.0 and abs(tr.position_ned[-1, 1]) < 0.2


def test_paper_schedule_switches_turns():
    tr = openloop.simulate(DEFAULT, gait="paper", duration=24.0, record_every=10)
    yaw = np.degrees(tr.euler_ned[:, 2])
    t = tr.t

    def beat_mean(t0):  # yaw averaged over one tail beat from t0 (the head yaws within a beat)
        return yaw[(t >= t0) & (t < t0 + 0.35)].mean()

    assert abs(beat_mean(18.0) - beat_mean(10.0)) < 10  # forward until 20 s
    assert beat_mean(23.5) - beat_mean(21.0) > 40  # then CCW


def test_bad_arguments():
    with pytest.raises(ValueError, match="gait must be one of"):
        openloop.simulate(gait="backstroke", duration=1)
    with pytest.raises(ValueError, match="duration"):
        openloop.simulate(duration=-1)
    with pytest.raises(ValueError, match="duration"):
        openloop.simulate(duration=float("nan"))


def test_batch_of_one_equals_the_stepped_swim_across_chunks(monkeypatch):
    """simulate (a batch of one through mujoco.rollout, here in chunks of 300 steps with progress after
    each; without progress in chunks of CHUNK_STEPS) gives the trajectory of OpenLoop stepping one mj_step
    at a time (stepped=True), to the bit: the rollout's sensordata are the stepped data's sensors."""
    stepped = openloop.simulate(DEFAULT, gait="ccw", duration=1.0, record_every=7, stepped=True)
    monkeypatch.setattr(openloop, "PROGRESS_STEPS", 300)  # with progress the rollout runs in these chunks
    seen = []
    rolled = openloop.simulate(DEFAULT, gait="ccw", duration=1.0, record_every=7, progress=seen.append)
    assert seen == pytest.approx([0.3, 0.6, 0.9, 1.0])
    for key in ("t", "position_ned", "euler_ned", "velocity_body", "joint_angles", "fin_thrust", "tail_tip_ned",
                "qpos"):
        a, b = getattr(rolled, key), getattr(stepped, key)
        assert a.shape == b.shape, key
        np.testing.assert_array_equal(a, b, err_msg=key)
    assert rolled.extra["limiter_active_fraction"] == stepped.extra["limiter_active_fraction"] == 0.0
    assert abs(rolled.euler_ned[-1, 2]) > 0.05  # it turned: the comparison is not of a fish at rest
    monkeypatch.setattr(openloop, "CHUNK_STEPS", 400)
    plain = openloop.simulate(DEFAULT, gait="ccw", duration=1.0, record_every=7)
    np.testing.assert_allclose(plain.position_ned, stepped.position_ned, rtol=0, atol=1e-12)


def test_old_module_names_still_work_and_warn():
    """robofish_mj.swim and robofish_mj.batch are deprecated names of openloop (old imports keep working)."""
    from robofish_mj import batch, swim

    with pytest.warns(DeprecationWarning, match="openloop.simulate"):
        assert swim.simulate is openloop.simulate
    with pytest.warns(DeprecationWarning, match="openloop.simulate_batch"):
        assert batch.simulate is openloop.simulate_batch
    with pytest.warns(DeprecationWarning, match="openloop.control_rows"):
        assert batch.open_loop_controls is openloop.control_rows
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        swim.nothing  # noqa: B018


def test_a_diverging_swim_names_the_time_and_mujocos_cause(monkeypatch):
    """NaN tail controls: the rollout's MuJoCo warning sends simulate to the stepped swim, which raises
    with the step's time and the warning (the message ``robofish swim`` prints), not a batch's fish index."""
    def nan_controls(params, gait, t, *, amplitude_scale=1.0):
        t = np.asarray(t, dtype=float)
        return np.full(t.shape + (3,), np.nan), np.zeros(t.shape + (3,))

    monkeypatch.setattr(openloop, "open_loop_controls", nan_controls)
    with pytest.raises(plant.DivergenceError, match=r"^simulation diverged at t = \d+\.\d{3} s: MuJoCo warning mjWARN_BADCTRL"):
        openloop.simulate(DEFAULT, duration=1.5)
    with pytest.raises(ValueError, match="simulate_batch takes many"):
        openloop.simulate([DEFAULT, DEFAULT], duration=0.1)
