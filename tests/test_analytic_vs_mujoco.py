"""Cross-model agreement: the MuJoCo model against the paper's analytic model (same params).

Tolerances (stated): forward surge speed within 10 %, the ccw and cw turning
rates within 20 %, each turning its own way in both models. Both models run as
``robofish compare --hull-added-mass`` (the default) runs them: MuJoCo with the
added mass of each hull link and the fin in its mass matrix; the analytic model
with tail and body coupled (recoil), MuJoCo's ellipsoid fluid law on the head
and each tail link, the same per-link added mass (hydro.added_mass_table) and the
straight-line tow drag measured on the MuJoCo model. The pieces are checked
against MuJoCo one by one: the cached tow drag, the hull fluid forces and the
added mass's kinetic energy in a bent, moving pose.
"""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.slow

DURATION = {"forward": 6.0, "ccw": 4.0, "cw": 4.0}  # s: surge settles within ~3 s, the turn rate within ~2 s


def test_cached_tow_drag_is_the_measured_one():
    from robofish_mj.analytic import MUJOCO_TOW_DRAG, ellipsoid_tow_drag
    from robofish_mj.commands.compare import measure_tow_drag
    from robofish_mj.params import DEFAULT

    tow = measure_tow_drag()
    assert tow["c"] == pytest.approx(MUJOCO_TOW_DRAG, rel=0.01), f"re-measured {tow['c']:.4f} kg/m: update MUJOCO_TOW_DRAG"
    # the analytic ellipsoid hull has the same tow curve as MuJoCo's, speed by speed
    for u, d in zip(tow["speeds"], tow["drag"]):
        assert ellipsoid_tow_drag(DEFAULT, float(u)) == pytest.approx(float(d), rel=1e-3)


def _bent_moving_poses(m, d, ids, seed: int, n: int = 3):
    """Set the MuJoCo fish to n random bent, moving states (mj_forward done); yield each as
    the analytic model's (theta (4,), theta_dot (4,), nu (6,)) and CO in the head frame (MuJoCo axes)."""
    import mujoco

    from robofish_mj.model import NED_FLIP

    rng = np.random.default_rng(seed)
    r_cb = m.site_pos[ids.cb_site].copy()
    for _ in range(n):
        th, thd = rng.normal(size=4) * 0.3, rng.normal(size=4) * 3.0
        nu = np.concatenate([rng.normal(size=3) * [0.2, 0.05, 0.03], rng.normal(size=3) * [0.5, 0.5, 2.0]])
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.qpos[list(ids.chain_qpos)] = th
        d.qvel[list(ids.chain_dof)] = thd
        w_mj = NED_FLIP @ nu[3:]
        d.qvel[ids.root_dof + 3 : ids.root_dof + 6] = w_mj
        d.qvel[ids.root_dof : ids.root_dof + 3] = NED_FLIP @ nu[:3] - np.cross(w_mj, r_cb)  # head origin
        mujoco.mj_forward(m, d)
        yield th, thd, nu, r_cb


def test_hull_fluid_forces_match_mujoco_in_a_bent_moving_pose():
    """The analytic model's hull forces = MuJoCo's fluid step (qfrc_fluid; the callback's equal it to 1e-9,
    tests/test_hydro.py)."""
    import mujoco

    from robofish_mj import hydro
    from robofish_mj import model as fishmodel
    from robofish_mj.analytic import AnalyticFish
    from robofish_mj.model import NED_FLIP
    from robofish_mj.params import DEFAULT

    p = DEFAULT.replace(fluid__hull_forces="mujoco")
    m = fishmodel.load(p)
    d = mujoco.MjData(m)
    ids = fishmodel.ids(m)
    fish = AnalyticFish(DEFAULT, recoil=True, hull_model="ellipsoid")
    with hydro.installed(m, p):
        for th, thd, nu, r_cb in _bent_moving_poses(m, d, ids, seed=11):
            f = d.qfrc_fluid[ids.root_dof : ids.root_dof + 6]
            F_ned = NED_FLIP @ f[:3]
            T_ned = NED_FLIP @ (f[3:] - np.cross(r_cb, f[:3]))  # about CO
            q_nu, q_th = fish.hull_fluid_forces(fish.tail_links(th, thd, nu), nu)
            np.testing.assert_allclose(q_nu, np.concatenate([F_ned, T_ned]), rtol=0, atol=1e-4 * np.abs(f).max())
            np.testing.assert_allclose(q_th, d.qfrc_fluid[list(ids.chain_dof)], rtol=0, atol=1e-4 * np.abs(f).max())


def test_link_added_mass_is_mujocos_in_a_bent_moving_pose():
    """The analytic per-link added mass carries the fluid kinetic energy MuJoCo's mass matrix does.

    1/2 qdot^T A qdot of :meth:`AnalyticFish.link_added_mass` against
    sum_k 1/2 (v_k M_A,k v_k + w_k I_A,k w_k) from MuJoCo's own velocities of each buoyant
    geom's centre in its body's axes (the frame hydro.added_mass_table is written in).
    A frame-free scalar: it checks the link centres, their rotations and Jacobians.
    """
    import mujoco

    from robofish_mj import hydro
    from robofish_mj import model as fishmodel
    from robofish_mj.analytic import AnalyticFish
    from robofish_mj.params import DEFAULT

    m = fishmodel.load(DEFAULT)
    d = mujoco.MjData(m)
    ids = fishmodel.ids(m)
    fish = AnalyticFish(DEFAULT, recoil=True, hull_model="ellipsoid", hull_added_mass="links")
    mass, inertia = hydro.added_mass_table(DEFAULT)
    vel = np.zeros(6)
    for th, thd, nu, _ in _bent_moving_poses(m, d, ids, seed=13):
        t_mj = 0.0
        for k, (g, b) in enumerate(zip(ids.buoyant_geoms, ids.buoyant_bodies)):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, g, vel, 1)  # [rot, lin], geom axes
            rot = d.xmat[b].reshape(3, 3).T @ d.geom_xmat[g].reshape(3, 3)  # geom -> body axes
            w_b, v_b = rot @ vel[:3], rot @ vel[3:]
            t_mj += 0.5 * (mass[k] @ v_b**2 + inertia[k] @ w_b**2)
        A, _ = fish.link_added_mass(fish.tail_links(th, thd, nu), nu)
        qd = np.concatenate([nu, thd])
        assert 0.5 * qd @ A @ qd == pytest.approx(t_mj, rel=1e-9)


@pytest.fixture(scope="module")
def runs():
    from robofish_mj.analytic import MUJOCO_TOW_DRAG
    from robofish_mj.commands.compare import compare

    out = {}
    for gait, dur in DURATION.items():
        res, _ = compare(duration=dur, tow_drag=MUJOCO_TOW_DRAG, hull_added_mass=True, gaits=(gait,))
        out.update(res)
    return out


def test_forward_surge_agrees_within_10_percent(runs):
    mj = runs["forward"]["mujoco"]["surge_speed_mps"]
    an = runs["forward"]["analytic"]["surge_speed_mps"]
    assert mj > 0 and an > 0
    assert abs(an - mj) <= 0.10 * mj, f"surge: mujoco {mj:.3f} m/s, analytic {an:.3f} m/s"


@pytest.mark.parametrize("gait,sign", [("ccw", 1.0), ("cw", -1.0)])
def test_turn_rates_agree_within_20_percent(runs, gait, sign):
    mj, an = (runs[gait][model]["yaw_rate_dps"] for model in ("mujoco", "analytic"))
    assert sign * mj > 0 and sign * an > 0, f"{gait}: mujoco {mj:.2f} deg/s, analytic {an:.2f} deg/s"
    assert abs(an - mj) <= 0.20 * abs(mj), f"{gait}: mujoco {mj:.2f} deg/s, analytic {an:.2f} deg/s"
