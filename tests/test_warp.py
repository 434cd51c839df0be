"""The MuJoCo Warp backend against the C path (ARCHITECTURE rule 12), on Warp's CPU device.

The references are read at run time: ``hydro.fin_forces_core`` for the force law,
``hydro.Hydro`` (the Python callback) for the passive forces and the mass matrix
at identical states, and ``openloop.simulate_batch`` (C MuJoCo with the native callback)
for the swims, so the checks follow any change to the laws or the model.
Warp integrates in float32, C MuJoCo in float64. Only the open loop is ported.
"""

from __future__ import annotations

import sys

import mujoco
import numpy as np
import pytest

from robofish_mj import cli, hydro, openloop
from robofish_mj import model as fishmodel
from robofish_mj import warp as fishwarp
from robofish_mj.params import DEFAULT
from robofish_mj.plant import DivergenceError

needs_warp = pytest.mark.skipif(
    not fishwarp.available(), reason="mujoco_warp is not importable: pip install 'robofish-mj[gpu]'"
)

# The fish of the per-world checks: per-world fluid/fin parameters (callback arrays) and a
# per-world model field (servo gains, fin span: masses, inertias, sizes, positions).
WORLDS = (  # the last two also differ in the water (per-world density and viscosity of the hull's fluid forces)
    DEFAULT,
    DEFAULT.replace(fluid__inflow="fixed", fin__lift_scale=1.5, fluid__viscosity=0.002),
    DEFAULT.replace(fin__span=0.07, fin__reactive_scale=0.8, servo__kp=DEFAULT.servo.kp * 0.8, fluid__density=1010.0),
)


def test_missing_mujoco_warp_names_the_extra(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "mujoco_warp", None)  # import fails as if not installed
    with pytest.raises(ImportError, match=r"pip install 'robofish-mj\[gpu\]'"):
        fishwarp.simulate(DEFAULT, duration=0.01)
    for argv in (["sweep", "--backend", "warp", "--frequencies", "2", "--amplitudes", "1", "--duration", "0.1",
                  "--csv", "never.csv", "--no-plot"],
                 ["optimize", "--backend", "warp", "--budget", "4"]):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "pip install 'robofish-mj[gpu]'" in err, err


def _rotation(rng):
    q = rng.normal(size=4)
    d = np.zeros(9)
    mujoco.mju_quat2Mat(d, q / np.linalg.norm(q))
    return d.reshape(3, 3)


@needs_warp
def test_fin_law_matches_hydro():
    """fin_forces (Warp, float32) = hydro.fin_forces_core on the same inputs, across regimes:
    both inflow modes, the plate backing through the water (u_h < 0), and the stability limiter on."""
    from robofish_mj.warp.hydro_kernel import NOUT, evaluate_fin_forces

    rng = np.random.default_rng(7)
    k = 256
    rows = []
    for i in range(k):
        R, H = _rotation(rng), _rotation(rng)
        v_c, v_t = rng.normal(size=3) * rng.choice([0.05, 0.5, 3.0]), rng.normal(size=3) * rng.choice([0.05, 0.5, 3.0])
        # m_eff from 1e-4 kg (limiter on) to 1 kg (off); dt 0 (off) or 1 ms
        prm = [0.08, 1000.0, 0.06, 0.025, rng.uniform(0, 2), rng.uniform(0, 2), rng.choice([0.0, 1e-3]),
               10 ** rng.uniform(-4, 0), 10 ** rng.uniform(-4, 0)]
        rows.append((R, H, v_c, v_t, i % 2 == 1, prm))
    f32 = lambda a: np.asarray(a, dtype=np.float32).astype(np.float64)  # noqa: E731 - identical inputs both sides
    tau = f32([r[0][:, 0] for r in rows])
    n = f32([r[0][:, 1] for r in rows])
    hx = f32([r[1][:, 0] for r in rows])
    vc, vt, prm = f32([r[2] for r in rows]), f32([r[3] for r in rows]), f32([r[5] for r in rows])
    fixed = np.array([r[4] for r in rows])
    got = evaluate_fin_forces(tau, n, hx, vc, vt, fixed, prm, device="cpu")
    limited = 0
    for i in range(k):
        fin = np.zeros((3, 3))
        fin[:, 0], fin[:, 1] = tau[i], n[i]
        head = np.zeros((3, 3))
        head[:, 0] = hx[i]
        ref = np.zeros(NOUT)
        hydro.fin_forces_core(fin.ravel(), head.ravel(), vc[i], vt[i], ref, bool(fixed[i]), *prm[i])
        # forces, thrust and F_J to float32 round-off of the inputs' force scale (N): the lift
        # 2 pi rho L C |w|^2 and the reactive m_v |v_te|^2 (float32 dot products lose ~1e-7 |w|)
        U_m, rho, span, half_chord, lift, reactive = prm[i][:6]
        w2 = (np.linalg.norm(vc[i]) + U_m) ** 2
        scale = 2 * np.pi * rho * span * half_chord * lift * w2 + reactive * np.pi / 4 * rho * span**2 * vt[i] @ vt[i]
        np.testing.assert_allclose(got[i, :8], ref[:8], rtol=0, atol=1e-5 * scale, err_msg=f"row {i}")
        assert got[i, 8] == pytest.approx(ref[8], rel=2e-5, abs=1e-9)
        assert abs(np.angle(np.exp(1j * (got[i, 9] - ref[9])))) < 1e-4 or ref[8] < 1e-6
        assert got[i, 10] == pytest.approx(ref[10], rel=2e-5, abs=1e-9)
        unlimited = np.zeros(NOUT)
        hydro.fin_forces_core(fin.ravel(), head.ravel(), vc[i], vt[i], unlimited, bool(fixed[i]), *prm[i][:6], 0.0)
        limited += not np.allclose(unlimited[:6], ref[:6])
    assert limited > k // 10  # the limiter is exercised, not only the plain law


@needs_warp
def test_ellipsoid_fluid_law_matches_hydro():
    """ellipsoid_fluid (Warp, float32) = hydro.ellipsoid_fluid_core on the same inputs: every term on, geoms
    from the fish's helpers (0.1 mm) to its head, speeds from rest to 1 m/s."""
    from robofish_mj.warp.hydro_kernel import evaluate_ellipsoid_fluid

    rng = np.random.default_rng(3)
    k = 256
    f32 = lambda a: np.asarray(a, dtype=np.float32).astype(np.float64)  # noqa: E731 - identical inputs both sides
    lvel = f32(rng.normal(size=(k, 6)) * rng.choice([0.0, 1e-4, 0.05, 1.0], size=(k, 1)))
    semi = f32(10 ** rng.uniform(-4, -1.3, size=(k, 3)))
    coef = np.zeros((k, 12))
    coef[:, 0] = 1.0
    coef[:, 1:6] = rng.uniform(0, 2, size=(k, 5))
    coef[:, 6:12] = rng.uniform(0, 1, size=(k, 6)) * np.prod(semi, axis=1, keepdims=True) * semi[:, [0, 1, 2, 0, 1, 2]] ** [0, 0, 0, 2, 2, 2]
    coef = f32(coef)
    rho, beta = f32(np.full(k, 1000.0)), f32(np.full(k, 0.0009))
    got = evaluate_ellipsoid_fluid(lvel, semi, coef, rho, beta, device="cpu")
    for i in range(k):
        ref = np.zeros(6)
        hydro.ellipsoid_fluid_core(lvel[i], semi[i], coef[i], rho[i], beta[i], ref)
        np.testing.assert_allclose(got[i], ref, rtol=0, atol=1e-5 * np.abs(ref).max() + 1e-30, err_msg=f"row {i}")


def _random_states(m, rng, nworld):
    """float32-representable (qpos, qvel) per world, each a moved, spinning fish."""
    d = mujoco.MjData(m)
    qpos, qvel = [], []
    for _ in range(nworld):
        mujoco.mj_resetDataKeyframe(m, d, 0)
        q = d.qpos.copy()
        q[:3] += rng.normal(size=3) * 0.05
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
        q[7:] += rng.uniform(-0.5, 0.5, size=m.nq - 7)
        qpos.append(q)
        qvel.append(rng.normal(size=m.nv) * rng.choice([0.1, 0.5, 2.0]))
    as32 = lambda a: np.asarray(a, dtype=np.float32).astype(np.float64)  # noqa: E731
    return as32(qpos), as32(qvel)


def _c_forward(m, p, qpos, qvel, *, with_hydro):
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, qvel, 0.0
    if not with_hydro:
        mujoco.mj_forward(m, d)
        return d.qfrc_passive.copy(), d.M.copy(), None
    with hydro.installed(m, p, native=False) as h:
        mujoco.mj_forward(m, d)
        h.check()
        return d.qfrc_passive.copy(), d.M.copy(), h.last.copy()


def _c_fluid(m, qpos, qvel):
    """MuJoCo's fluid forces (qfrc_fluid) at a state, C MuJoCo."""
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    return d.qfrc_fluid.copy()


@needs_warp
def test_passive_forces_and_mass_matrix_match_hydro_per_world():
    """At identical states, per world: the whole qfrc_passive with the callback (the hull's fluid forces,
    added mass, buoyancy, fin), that without it, and the mass matrix with the added mass equal the Python
    callback's to float32 round-off."""
    import mujoco_warp as mjw
    import warp as wp

    from robofish_mj.warp.batch import put_fish

    mjmodels, world_of, wm, hyd = put_fish(list(WORLDS), device="cpu")
    assert mujoco.get_mjcb_passive() is None  # per model: C MuJoCo's global callback untouched
    assert len(mjmodels) == len(WORLDS) and hyd.added_mass == DEFAULT.fluid.added_mass
    qpos, qvel = _random_states(mjmodels[0], np.random.default_rng(3), len(WORLDS))
    with wp.ScopedDevice("cpu"):
        wd = mjw.make_data(mjmodels[0], nworld=len(WORLDS))
        wd.qpos.assign(qpos.astype(np.float32))
        wd.qvel.assign(qvel.astype(np.float32))
        wm.callback.passive = None
        mjw.forward(wm, wd)
        bare = wd.qfrc_passive.numpy().astype(np.float64)
        wm.callback.passive = hyd
        mjw.forward(wm, wd)
        full, M, readout = (a.numpy().astype(np.float64) for a in (wd.qfrc_passive, wd.M, hyd.readout))
    for w, p in enumerate(WORLDS):
        m = mjmodels[world_of[w]]
        c_bare, _, _ = _c_forward(m, p, qpos[w], qvel[w], with_hydro=False)
        c_full, c_M, c_last = _c_forward(m, p, qpos[w], qvel[w], with_hydro=True)
        # the whole passive force: with the callback's hull forces MuJoCo's (and MuJoCo Warp's) fluid step is off,
        # so each side's bare forward holds springs and dampers plus (C only) MuJoCo's fluid forces
        np.testing.assert_allclose(full[w], c_full, rtol=0, atol=1e-5 * np.abs(c_full).max(), err_msg=f"world {w}")
        np.testing.assert_allclose(bare[w], c_bare - _c_fluid(m, qpos[w], qvel[w]), rtol=0,
                                   atol=1e-5 * np.abs(c_bare).max(), err_msg=f"world {w}")
        np.testing.assert_allclose(M[w], c_M, rtol=0, atol=1e-5 * np.abs(c_M).max(), err_msg=f"world {w}")
        assert readout.shape[1] == c_last.shape[0]  # the read-out layout of hydro's callback
        np.testing.assert_allclose(readout[w, :9], c_last[:9], rtol=0, atol=1e-5 * np.abs(c_last[:9]).max())
        assert readout[w, 10] == pytest.approx(c_last[10], rel=1e-5)
        # limiter counters: one evaluation each (the bare forward ran without the callback)
        assert (readout[w, 11], readout[w, 12]) == (c_last[11], c_last[12])


@needs_warp
def test_fish_that_cannot_share_a_model_are_split():
    """Another hull shape changes MuJoCo Warp's unbatched geom_fluid: its own batch, and put_fish says why."""
    from robofish_mj.warp.batch import partition, put_fish

    longer = DEFAULT.replace(geometry__link_lengths=tuple(1.1 * x for x in DEFAULT.geometry.link_lengths))
    fish = [DEFAULT, longer, WORLDS[2], longer]
    assert partition(fish, device="cpu") == [[0, 2], [1, 3]]
    with pytest.raises(ValueError, match="geom_fluid"):
        put_fish([DEFAULT, longer], device="cpu")


@needs_warp
def test_divergence_is_reported_with_its_time():
    from robofish_mj.warp.batch import NREC, _check

    rec = np.zeros((4, NREC), dtype=np.float32)
    t = np.array([0.0, 0.1, 0.2, 0.3])
    _check(rec, t)
    rec[2, 29] = 5e3
    with pytest.raises(DivergenceError, match=r"t = 0\.200 s: \|qvel\|"):
        _check(rec, t)
    rec[1, 5] = np.nan
    with pytest.raises(DivergenceError, match=r"t = 0\.100 s: state is NaN"):
        _check(rec, t)


# Measured on Warp's CPU device against C MuJoCo (native callback), forward and CCW, 1 ms steps:
# over the first second, position 3e-7 m, Euler angles 1.4e-6 rad, joint angles 2e-7 rad, body velocities
# 5e-6 (m/s, rad/s), thrust 8e-7 N; over 5 s mean speed and yaw rate within 2e-6 relative.
# Bounds below leave ~20x of headroom for other CPUs; float32 round-off grows with time.
TRACK_1S = {"position_ned": 1e-5, "euler_ned": 3e-5, "joint_angles": 1e-5, "tail_tip_ned": 1e-5, "velocity_body": 1e-4}


@needs_warp
@pytest.mark.slow
def test_swims_track_c_mujoco():
    """Forward swim and CCW turn, one Warp batch against the C batch: 1 s trajectories within TRACK_1S,
    mean speed and yaw rate over 5 s within 1 %, thrust and power per sample to 1e-4 of their range."""
    gaits = ["forward", "ccw"]
    warp_runs = fishwarp.simulate(DEFAULT, gaits=gaits, duration=5.0, record_every=10, device="cpu")
    c_runs = openloop.simulate_batch(DEFAULT, gaits=gaits, duration=5.0, record_every=10)
    for g, w, c in zip(gaits, warp_runs, c_runs):
        tw, tc = w.trajectory, c.trajectory
        np.testing.assert_allclose(tw.t, tc.t, rtol=0, atol=1e-9)
        first = tc.t <= 1.0 + 1e-9
        for field, tol in TRACK_1S.items():
            err = np.abs(getattr(tw, field)[first] - getattr(tc, field)[first]).max()
            assert err < tol, f"{g}: {field} off by {err:.3g} in the first second (bound {tol:g})"
        for key in ("surge_speed_mps", "mean_speed_mps"):
            assert w.summary[key] == pytest.approx(c.summary[key], rel=0.01), (g, key)
        yaw_scale = abs(c_runs[1].summary["yaw_rate_dps"])  # the turn's rate; the forward swim's is ~0
        assert abs(w.summary["yaw_rate_dps"] - c.summary["yaw_rate_dps"]) < 0.01 * yaw_scale, g
        assert np.abs(tw.fin_thrust[first] - tc.fin_thrust[first]).max() < 1e-4 * np.ptp(tc.fin_thrust)
        assert np.abs(w.power[first] - c.power[first]).max() < 1e-4 * np.ptp(c.power)
    assert c_runs[1].summary["yaw_rate_dps"] > 10 * abs(c_runs[0].summary["yaw_rate_dps"])  # it does turn


@needs_warp
def test_each_run_swims_from_rest():
    """FishBatch.run starts from the rest keyframe every time: two runs give the same samples."""
    from robofish_mj.warp.batch import FishBatch

    m = fishmodel.load(DEFAULT)
    ctrl = np.stack([openloop.control_rows(m, DEFAULT, g, 20) for g in ("forward", "ccw")])
    fb = FishBatch([DEFAULT, DEFAULT], ctrl, [0, 1], record_every=5, device="cpu")
    first, second = fb.run(), fb.run()
    assert first.shape == (5, 2, second.shape[2])
    np.testing.assert_array_equal(first, second)
    assert np.abs(first[-1, 0, 18:22] - first[-1, 1, 18:22]).max() > 1e-4  # the two gaits differ


@needs_warp
def test_sweep_on_warp_gives_the_local_numbers(tmp_path, capsys):
    """The same command on --backend warp and --backend local: the same CSV to float32 accuracy."""
    import csv

    grid = ["sweep", "--frequencies", "2,2.5", "--amplitudes", "1", "--duration", "0.3", "--no-plot"]
    tables = {}
    for backend in ("warp", "local"):
        out = tmp_path / f"{backend}.csv"
        assert cli.main([*grid, "--csv", str(out), "--backend", backend]) == 0
        with open(out, newline="") as f:
            tables[backend] = list(csv.DictReader(f))
    capsys.readouterr()
    assert len(tables["warp"]) == len(tables["local"]) == 2
    for w, c in zip(tables["warp"], tables["local"]):
        assert w.keys() == c.keys() and w["error"] == c["error"] == ""
        for key in c:
            if key != "error":
                # measured: <= 3e-4 relative (max pitch, a small angle); speeds and thrust ~1e-6
                assert float(w[key]) == pytest.approx(float(c[key]), rel=2e-3, abs=1e-6), key
