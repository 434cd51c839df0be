"""The native (numba) hydrodynamics callback against the Python one (ARCHITECTURE rule 12)."""

from __future__ import annotations

import ctypes
import dataclasses

import mujoco
import numpy as np
import pytest

from robofish_mj import hydro, native, openloop
from robofish_mj import model as fishmodel
from robofish_mj.params import DEFAULT

pytestmark = pytest.mark.skipif(not native.available(), reason="numba not installed")


@pytest.fixture(scope="module")
def m():
    return fishmodel.load()


def _random_state(m, d, rng):
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[:3] = rng.normal(size=3) * 0.1
    q = rng.normal(size=4)
    d.qpos[3:7] = q / np.linalg.norm(q)
    d.qpos[7:] += rng.uniform(-0.6, 0.6, size=m.nq - 7)
    d.qvel[:] = rng.normal(size=m.nv) * rng.choice([0.05, 0.5, 2.0])


def _passive(m, d, *, native_path):
    with hydro.installed(m, native=native_path) as h:
        assert h.native is native_path
        mujoco.mj_forward(m, d)
        return d.qfrc_passive.copy(), h.last.copy()


def test_random_states_agree(m):
    d = mujoco.MjData(m)
    rng = np.random.default_rng(7)
    for _ in range(25):
        _random_state(m, d, rng)
        qp, lp = _passive(m, d, native_path=False)
        qn, ln = _passive(m, d, native_path=True)
        assert np.max(np.abs(qp)) > 1e-3  # the callback did act
        assert np.max(np.abs(qn - qp)) <= 1e-10 * np.max(np.abs(qp))
        assert np.max(np.abs(ln - lp)) <= 1e-10 * max(np.max(np.abs(lp)), 1e-12)


def test_one_second_rollout_agrees(m):
    ctrl = openloop.control_rows(m, DEFAULT, "forward", 1000)
    out = {}
    for native_path in (False, True):
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        with hydro.installed(m, native=native_path) as h:
            thrust = []
            for u in ctrl:
                d.ctrl[:] = u
                mujoco.mj_step(m, d)
                h.check()
                thrust.append(h.last[6])
        out[native_path] = (d.qpos.copy(), d.qvel.copy(), np.array(thrust))
    for a, b in zip(out[False], out[True]):
        assert np.max(np.abs(a - b)) <= 1e-10 * max(np.max(np.abs(a)), 1.0)
    assert out[True][0][0] > 0.02  # it swam forward (MuJoCo x) in 1 s


def test_native_chosen_automatically_and_restored(m):
    assert mujoco.get_mjcb_passive() is None
    with hydro.installed(m) as h:
        assert h.native
        assert mujoco.get_mjcb_passive() is not None
    assert mujoco.get_mjcb_passive() is None
    assert hydro.active(m) is None


def test_without_numba_native_falls_back_to_python(m, monkeypatch):
    """native=True (the default) runs the compiled callback where numba imports, the Python one
    without it (Hydro.native says which); anything but a bool is refused in one line."""
    with hydro.installed(m) as h:
        assert h.native
    monkeypatch.setattr(native._ffi, "numba", None)
    with hydro.installed(m, native=True) as h:
        assert not h.native
    assert mujoco.get_mjcb_passive() is None
    with pytest.raises(ValueError, match="native must be True .* or False, got None"):
        with hydro.installed(m, native=None):
            pass
    assert mujoco.get_mjcb_passive() is None


def test_other_models_unaffected_and_compile_while_installed(m):
    other = fishmodel.load()
    d = mujoco.MjData(other)
    rng = np.random.default_rng(3)
    _random_state(other, d, rng)
    mujoco.mj_forward(other, d)
    bare = d.qfrc_passive.copy()
    with hydro.installed(m):
        third = fishmodel.load()  # compiling while the native callback is installed
        assert third.nq == m.nq
        mujoco.mj_forward(other, d)
        assert np.array_equal(d.qfrc_passive, bare)


def test_mixed_python_and_native_models(m):
    other = fishmodel.load()
    d1, d2 = mujoco.MjData(m), mujoco.MjData(other)
    rng = np.random.default_rng(11)
    _random_state(m, d1, rng)
    _random_state(other, d2, rng)
    ref1, _ = _passive(m, d1, native_path=False)
    ref2, _ = _passive(other, d2, native_path=False)
    with hydro.installed(m, native=True), hydro.installed(other, native=False):
        mujoco.mj_forward(m, d1)
        mujoco.mj_forward(other, d2)
        assert np.allclose(d1.qfrc_passive, ref1, rtol=1e-10, atol=1e-14)
        assert np.allclose(d2.qfrc_passive, ref2, rtol=1e-10, atol=1e-14)
    assert mujoco.get_mjcb_passive() is None


def test_chains_to_previous_native_callback(m):
    calls = []
    proto = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
    prev = proto(lambda mp, dp: calls.append(mp))
    mujoco.set_mjcb_passive(prev)
    try:
        other = fishmodel.load()
        calls.clear()
        with hydro.installed(m, native=True):
            mujoco.mj_forward(m, mujoco.MjData(m))
            assert calls == []
            mujoco.mj_forward(other, mujoco.MjData(other))
            assert calls == [other._address]
        assert mujoco.get_mjcb_passive() is prev
    finally:
        mujoco.set_mjcb_passive(None)


def test_batch_matches_the_stepped_swim():
    """The rollout batch (two fish on two threads) against OpenLoop stepping one mj_step at a time
    (stepped=True)."""
    runs = openloop.simulate_batch(None, gaits=["forward", "ccw"], duration=0.6, nthread=2)
    ref = openloop.simulate(None, gait="forward", duration=0.6, stepped=True)
    tb = runs[0].trajectory
    for k in ("t", "position_ned", "euler_ned", "velocity_body", "joint_angles", "fin_thrust", "tail_tip_ned"):
        a, b = getattr(tb, k), getattr(ref, k)
        assert a.shape == b.shape
        assert np.max(np.abs(a - b)) <= 1e-10 * max(np.max(np.abs(b)), 1e-6), k
    s, r = runs[0].summary, ref.summary()
    for k in ("surge_speed_mps", "mean_thrust_N", "strouhal"):
        assert s[k] == pytest.approx(r[k], rel=1e-9)
    assert np.isfinite(s["cost_of_transport"]) and s["mean_power_W"] > 0
    assert runs[1].trajectory.euler_ned[-1, 2] != tb.euler_ned[-1, 2]  # the ccw fish differs


def _tracking_loop(path, *, config=None):
    from robofish_mj import closedloop
    from robofish_mj.control.tracking import track_config

    loop = closedloop.ClosedLoop(DEFAULT.replace(gait__ramp_time=0.0), config=config or track_config())
    head = path.initial_heading()
    loop.reset(path.position(0.0), yaw=head.yaw, pitch=head.pitch, speed=0.4)
    loop.autopilot.follow(path)
    return loop


RECORD_FIELDS = ("t", "position_ned", "euler_ned", "velocity_body", "joint_angles", "fin_thrust", "tail_tip_ned",
                 "qpos")
RECORD_EXTRA = ("command", "ballast", "drive")


def _assert_same_run(a, b, atol=1e-11):
    """Two closed-loop Trajectories agree sample for sample to ``atol`` in every recorded channel."""
    pairs = [(k, getattr(a, k), getattr(b, k)) for k in RECORD_FIELDS]
    pairs += [(k, a.extra[k], b.extra[k]) for k in RECORD_EXTRA]
    for key, x, y in pairs:
        assert x.shape == y.shape, key
        np.testing.assert_allclose(x, y, rtol=0, atol=atol, err_msg=key)


@pytest.mark.parametrize("path_name", ["p1", "p2"])
def test_compiled_loop_equals_the_per_step_loop(path_name):
    """native=True (autopilot compiled with mj_step) = the per-step Python loop, to round-off,
    and leaves the Python autopilot and filter in the same state (they stay the state of record)."""
    from robofish_mj.control.paths import get_path

    runs = {}
    for nat in (False, True):
        loop = _tracking_loop(get_path(path_name))
        runs[nat] = (loop, loop.run(2.5, native=nat))
    _assert_same_run(runs[True][1], runs[False][1])
    (la, _), (lb, _) = runs[True], runs[False]
    assert la.autopilot.command.as_tuple() == pytest.approx(lb.autopilot.command.as_tuple(), abs=1e-12)
    ra, rb = (dataclasses.astuple(x.autopilot.last_references) for x in (la, lb))
    assert ra == pytest.approx(rb, abs=1e-12)
    for name, c in la.autopilot.controllers.items():
        assert tuple(c.state) == pytest.approx(tuple(lb.autopilot.controllers[name].state), abs=1e-9), name
    assert la._next_sample == pytest.approx(lb._next_sample, abs=1e-12)
    assert la.autopilot._next_sample == pytest.approx(lb.autopilot._next_sample, abs=1e-12)
    np.testing.assert_allclose(la.filter._buf, lb.filter._buf, atol=1e-12)
    assert mujoco.get_mjcb_control() is None


def test_compiled_loop_steps_through_the_bindings_without_arena_headroom(monkeypatch):
    """Once MuJoCo's arena has been over half used (an overflow outside the bindings would end the
    process), the closed loop runs its samples per step in Python: the same run, no stretch after."""
    from robofish_mj import closedloop
    from robofish_mj.control.paths import get_path

    calls = []
    orig = closedloop._CompiledStretch.run

    def counted(self, i, nsample):
        calls.append(i)
        return orig(self, i, nsample)

    monkeypatch.setattr(closedloop._CompiledStretch, "run", counted)
    ref = _tracking_loop(get_path("p2")).run(2.5, native=False)
    loop = _tracking_loop(get_path("p2"))

    def progress(t):  # called at each full check, every plant.CHECK_EVERY steps (1 s)
        loop.data.maxuse_arena = loop.data.narena  # as if the arena had filled up
    out = loop.run(2.5, progress=progress)
    assert calls == [0]  # the first stretch (to the first check) only
    _assert_same_run(out, ref)


def test_compiled_loop_set_points_and_continuation():
    """Set-point mode (callable stairs) in the compiled loop, then per-step Python steps after it:
    the same as the Python loop throughout (the memory is handed back between the two)."""
    from robofish_mj import closedloop
    from robofish_mj.control.speed_map import speed_to_drive

    def stairs(t):
        return np.radians(10.0) if t >= 0.6 else 0.0

    out = {}
    for nat in (False, True):
        loop = closedloop.ClosedLoop(DEFAULT)
        loop.reset(speed=0.0, command=closedloop.Command(speed_drive=speed_to_drive(0.2)))
        loop.autopilot.hold(speed=0.2, yaw=0.0, pitch=stairs, roll=None)  # roll open loop

        first = loop.run(1.2, native=nat)  # compiled (or Python) up to 1.2 s ...
        out[nat] = (first, loop.run(0.5, native=False))  # ... then the per-step Python loop on the same objects
    assert out[True][0].extra["compiled"] and not out[False][0].extra["compiled"]
    _assert_same_run(out[True][0], out[False][0])
    _assert_same_run(out[True][1], out[False][1])
    assert out[True][0].extra["command"][-1, 3] == 0.0  # the open-loop roll channel held its output


def test_compiled_loop_is_the_default():
    """The default run is the compiled loop where it applies (the same run as native=True to the bit);
    where it cannot run (RK4) the run is per step, and compiled_refusal says why."""
    from robofish_mj import closedloop
    from robofish_mj.native import loop_kernel as native_loop
    from robofish_mj.control.paths import p2

    assert native_loop.available()
    loop = _tracking_loop(p2())
    a = loop.run(0.5)
    loop = _tracking_loop(p2())
    b = loop.run(0.5, native=True)
    _assert_same_run(a, b, atol=0.0)
    assert a.extra["compiled"] and loop.compiled_refusal() is None
    with pytest.raises(ValueError, match="native must be True or False"):
        loop.run(0.1, native="loop")
    rk4 = closedloop.ClosedLoop(DEFAULT.replace(integrator="RK4"))
    rk4.reset(speed=0.1)
    rk4.autopilot.hold(speed=0.1)
    assert "other than RK4" in rk4.compiled_refusal()
    assert not rk4.run(0.05, native=True).extra["compiled"]


def test_compiled_loop_blow_up_names_time_and_cause():
    from robofish_mj import closedloop
    from robofish_mj.control.paths import p2
    from robofish_mj.plant import DivergenceError

    loop = _tracking_loop(p2())
    assert loop.run(0.1).extra["compiled"]
    loop.data.qpos[3] = np.nan
    with pytest.raises(DivergenceError, match=r"simulation diverged at t = 0\.10\d s: MuJoCo warning mjWARN_BADQPOS"):
        loop.run(0.9, native=True)
    assert isinstance(loop, closedloop.ClosedLoop)


def test_step_times_are_mujocos_clock():
    """step_times predicts d.time bit for bit (the compiled loop checks its sample clock against it)."""
    from robofish_mj.native import loop_kernel as native_loop

    m = fishmodel.load()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.time = 0.123
    times = native_loop.step_times(d.time, m.opt.timestep, 300)
    for k in range(1, 301):
        mujoco.mj_step(m, d)
        assert d.time == times[k]


def test_python_control_callback_keeps_the_per_step_loop():
    """A Python mjcb_control cannot run inside compiled code: the default path falls back to the
    per-step loop (same result as native=False), and native=True says why it cannot run."""
    from robofish_mj.control.paths import p2

    calls = []
    loops = [_tracking_loop(p2()) for _ in range(3)]
    mujoco.set_mjcb_control(lambda m, d: calls.append(1))
    try:
        a = loops[0].run(0.2)
        assert len(calls) >= 200  # the callback ran at every step
        b = loops[1].run(0.2, native=False)
        assert "no Python control callback" in loops[2].compiled_refusal()
        assert not a.extra["compiled"]
    finally:
        mujoco.set_mjcb_control(None)
    _assert_same_run(a, b, atol=0.0)


def test_compiled_loop_refuses_outputs_beyond_the_gait_ranges():
    """The compiled loop applies amplitude scale and bias without gait's range checks, so it only runs
    when the RLC limits keep them inside ([0, 5], +-pi/2); otherwise the checked paths run."""
    from dataclasses import replace

    from robofish_mj import closedloop
    from robofish_mj.control.autopilot import AutopilotConfig

    cfg = AutopilotConfig()
    wide = replace(cfg, speed=replace(cfg.speed, u_max=8.0))
    assert closedloop._drive_in_range(cfg) and not closedloop._drive_in_range(wide)
    loop = closedloop.ClosedLoop(DEFAULT, config=wide)
    loop.reset(speed=0.1)
    loop.autopilot.hold(speed=0.1)
    assert "output limits" in loop.compiled_refusal()
    assert not loop.run(0.1).extra["compiled"]


def test_counters_exact_when_threads_share_a_model():
    """Two rollout threads stepping fish of one model: every callback evaluation is counted, and so is
    every one the fin-force limiter capped, the same as on one thread (the counters are added to
    atomically; a plain += from two threads lost 3-55 in 10^4 here before). Without added mass and
    under random controls the limiter acts."""
    from mujoco import rollout

    p = DEFAULT.replace(fluid__added_mass=False)
    m = fishmodel.load(p)
    nfish, nstep = 8, 2500
    rng = np.random.default_rng(1)
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    ctrl = np.repeat(rng.uniform(lo, hi, (nfish, nstep // 20, m.nu)), 20, axis=1)  # violent: the limiter acts
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    counts = []
    with hydro.installed(m, p, native=True) as h:
        for nthread in (1, 2, 2):
            before = h.last[11:13].copy()
            datas = [mujoco.MjData(m) for _ in range(nthread)]
            rollout.rollout([m] * nfish, datas if nthread > 1 else datas[0], np.tile(state, (nfish, 1)), ctrl)
            counts.append(tuple(h.last[11:13] - before))
    assert counts[0][0] == nfish * nstep  # one evaluation a step (implicitfast)
    assert 0 < counts[0][1] < counts[0][0]
    assert counts[1] == counts[2] == counts[0]
