"""Fin force law (Eqs. 2-3), buoyancy and the passive callback."""

import ctypes
import math

import mujoco
import numpy as np
import pytest

from robofish_mj import hydro, model
from robofish_mj.params import DEFAULT

RHO, L, C = 1000.0, 0.06, 0.025


@pytest.mark.parametrize("alpha_deg", [0.0, 20.0, -35.0, 90.0, 120.0, -150.0, 180.0])
def test_fin_normal_force_hand_values(alpha_deg):
    U, U_dot, a_dot = 0.15, 0.4, 2.0
    a = math.radians(alpha_deg)
    F_V, F_J = hydro.fin_normal_force(U, U_dot, a, a_dot, rho=RHO, span=L, half_chord=C)
    m_a = math.pi * RHO * L * C * C  # 0.1178 kg
    assert m_a == pytest.approx(0.11781, rel=1e-4)
    assert F_V == pytest.approx(m_a * (U_dot * math.sin(a) + U * a_dot * math.cos(a)), abs=1e-15)
    # Eq. (3) with sin a |cos a| (D4): odd in the inflow, right sign past 90 deg
    assert F_J == pytest.approx(2 * math.pi * RHO * L * C * U * U * math.sin(a) * abs(math.cos(a)), abs=1e-15)
    if 90 < abs(alpha_deg) < 180:
        literal = 2 * math.pi * RHO * L * C * U * U * math.sin(a) * math.cos(a)
        assert np.sign(F_J) == -np.sign(literal)


def test_fin_normal_force_numbers_and_arrays():
    # alpha = 30 deg, U = 0.1: F_J = 2 pi 1000 0.06 0.025 0.01 * 0.5 * 0.8660 = 0.0408105 N
    _, F_J = hydro.fin_normal_force(0.1, 0.0, math.radians(30), 0.0, rho=RHO, span=L, half_chord=C)
    assert F_J == pytest.approx(0.0408105, rel=1e-6)
    U = np.linspace(0, 0.3, 7)
    F_V, F_J = hydro.fin_normal_force(U, 0.0, 0.5, 1.0, rho=RHO, span=L, half_chord=C)
    assert F_V.shape == F_J.shape == (7,)
    assert np.all(np.diff(F_J) > 0)
    # odd in the inflow: reversing w flips alpha by pi and the force sign
    w = np.array([0.12, -0.05])
    n, t = np.array([0.0, 1.0]), np.array([1.0, 0.0])
    Ua, aa = hydro.fin_inflow(w, n, t)
    Ub, ab = hydro.fin_inflow(-w, n, t)
    _, Fa = hydro.fin_normal_force(Ua, 0, aa, 0, rho=RHO, span=L, half_chord=C)
    _, Fb = hydro.fin_normal_force(Ub, 0, ab, 0, rho=RHO, span=L, half_chord=C)
    assert Fa == pytest.approx(-Fb)


def test_lighthill_small_amplitude_thrust_positive():
    """Travelling head-to-tail wave: mean Lighthill thrust 1/2 m_v <h_t^2 - U^2 h_x^2> > 0
    (docs/model.md, "Caudal-fin force in MuJoCo")."""
    U, f, A, lam = 0.2, 2.857, 0.015, 0.2
    w_, k = 2 * math.pi * f, 2 * math.pi / lam
    t = np.linspace(0, 1 / f, 400, endpoint=False)
    h_t = -A * w_ * np.cos(-w_ * t)  # h = A sin(k x - w t) at the trailing edge x = 0
    h_x = A * k * np.cos(-w_ * t)
    slope = np.arctan(h_x)
    tau_h = np.stack([np.cos(slope), -np.sin(slope), 0 * t], -1)  # headward chord
    n = np.stack([np.sin(slope), np.cos(slope), 0 * t], -1)
    v_te = np.stack([U + 0 * t, h_t, 0 * t], -1)  # plate moving forward at U
    F = hydro.lighthill_reactive_force(v_te, n, tau_h, rho=RHO, span=L)
    m_v = hydro.lighthill_virtual_mass(rho=RHO, span=L)
    assert m_v == pytest.approx(2.827, rel=1e-3)
    expected = 0.5 * m_v * np.mean(h_t**2 - U**2 * h_x**2)
    assert expected > 0
    assert np.mean(F[:, 0]) == pytest.approx(expected, rel=0.05)


@pytest.fixture(scope="module")
def fish():
    m = model.load()
    return m, model.ids(m)


def _random_state(m, d, rng, speed=0.2):
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[3:7] = mujoco.mju_euler2Quat(np.zeros(4), rng.normal(0, 0.1, 3), "xyz") if False else d.qpos[3:7]
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, rng.normal(size=3) / 1.7, rng.uniform(0, 0.3))
    d.qpos[3:7] = quat
    d.qpos[9:13] = rng.uniform(-0.4, 0.4, 4)
    d.qvel[:3] = [speed, 0.02, -0.01]
    d.qvel[3:6] = rng.normal(0, 0.3, 3)
    d.qvel[8:12] = rng.normal(0, 2.0, 4)


def test_callback_generalized_force_equals_virtual_work(fish):
    """qfrc the callback adds = sum_k F_k . dp_k/dq (central differences of the points).

    On a fish without added mass: its explicit terms are qfrc too, checked in test_added_mass.py."""
    _, ids = fish
    dry = DEFAULT.replace(fluid__added_mass=False)
    m = model.load(dry)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    for trial in range(3):
        _random_state(m, d, rng)
        mujoco.mj_forward(m, d)
        base = d.qfrc_passive.copy()
        with hydro.installed(m, dry, native=False) as h:
            mujoco.mj_forward(m, d)
            q_cb = d.qfrc_passive - base
            out = h.last.copy()
        buoy = [(g, DEFAULT.fluid.density * v * DEFAULT.fluid.gravity) for g, v in zip(ids.buoyant_geoms, model.derive().volumes)]
        qpos0 = d.qpos.copy()
        eps = 1e-6
        Q = np.zeros(m.nv)
        for i in range(m.nv):
            pts = []
            for sgn in (1, -1):
                dq = np.zeros(m.nv)
                dq[i] = sgn * eps
                d.qpos[:] = qpos0
                mujoco.mj_integratePos(m, d.qpos, dq, 1.0)
                mujoco.mj_kinematics(m, d)
                pts.append((d.site_xpos[ids.fin_centre].copy(), d.site_xpos[ids.fin_te].copy(),
                            [d.geom_xpos[g].copy() for g, _ in buoy]))
            (c1, t1, g1), (c2, t2, g2) = pts
            Q[i] = out[0:3] @ (c1 - c2) / (2 * eps) + out[3:6] @ (t1 - t2) / (2 * eps)
            Q[i] += sum(np.array([0, 0, f]) @ (a - b) / (2 * eps) for (_, f), a, b in zip(buoy, g1, g2))
        d.qpos[:] = qpos0
        np.testing.assert_allclose(q_cb, Q, rtol=1e-6, atol=1e-9)


def test_callback_lift_is_the_force_law_at_the_fin_centre(fish):
    m, ids = fish
    d = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    _random_state(m, d, rng)
    with hydro.installed(m, native=False) as h:
        mujoco.mj_forward(m, d)
        out = h.last.copy()
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, ids.fin_centre, vel, 0)
    R = d.site_xmat[ids.fin_centre].reshape(3, 3)
    U, alpha = hydro.fin_inflow(-vel[3:], R[:, 1], R[:, 0])
    _, F_J = hydro.fin_normal_force(U, 0, alpha, 0, rho=RHO, span=DEFAULT.fin.span, half_chord=DEFAULT.fin.half_chord)
    np.testing.assert_allclose(out[0:3], F_J * R[:, 1], rtol=1e-12, atol=1e-15)
    vte = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, ids.fin_te, vte, 0)
    F_L = hydro.lighthill_reactive_force(vte[3:], R[:, 1], R[:, 0], rho=RHO, span=DEFAULT.fin.span)
    np.testing.assert_allclose(out[3:6], F_L, rtol=1e-12, atol=1e-15)


def test_buoyancy_balances_weight_at_rest(fish):
    m, _ = fish
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    with hydro.installed(m, native=False):
        mujoco.mj_forward(m, d)
    # net vertical generalized force on the free joint: buoyancy - weight = 0
    weight = m.body_mass.sum() * DEFAULT.fluid.gravity
    assert d.qfrc_passive[2] == pytest.approx(weight, rel=1e-9)
    assert d.qfrc_passive[2] - d.qfrc_bias[2] == pytest.approx(0.0, abs=1e-9)


def test_isolation_and_compile_while_installed(fish):
    m, _ = fish
    other = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>')
    od = mujoco.MjData(other)
    with hydro.installed(m, native=False):
        compiled = model.load()  # compiling any model works while installed
        assert compiled.nbody == m.nbody
        for _ in range(100):
            mujoco.mj_step(other, od)
        assert np.all(od.qfrc_passive == 0)
        assert od.qpos[2] == pytest.approx(-0.5 * 9.81 * (100 * other.opt.timestep) ** 2, rel=0.02)
    assert mujoco.get_mjcb_passive() is None


def test_previous_native_callback_is_chained_and_restored(fish):
    m, _ = fish
    calls = []
    cb = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(lambda mp, dp: calls.append(mp))
    mujoco.set_mjcb_passive(cb)
    try:
        other = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>')
        od = mujoco.MjData(other)
        with hydro.installed(m, native=False):
            mujoco.mj_step(other, od)
            assert other._address in calls
            calls.clear()
            d = mujoco.MjData(m)
            mujoco.mj_step(m, d)
            assert m._address not in calls
        assert mujoco.get_mjcb_passive() is cb
    finally:
        mujoco.set_mjcb_passive(None)


def test_installed_rejects_non_robofish_models():
    other = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>')
    with pytest.raises(ValueError, match="robofish"):
        with hydro.installed(other):
            pass
    assert mujoco.get_mjcb_passive() is None


# --- the hull's ellipsoid fluid forces in the callback (fluid.hull_forces = "callback") ----------

def _core_qfrc(m, d, geoms, rho, beta, wind):
    """Generalised force of hydro.ellipsoid_fluid_core on ``geoms`` at d's state (as the callback applies it)."""
    out = np.zeros(m.nv)
    for g in geoms:
        lvel = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, g, lvel, 1)
        R = d.geom_xmat[g].reshape(3, 3)
        lvel[3:] -= R.T @ wind
        lf = np.zeros(6)
        hydro.ellipsoid_fluid_core(lvel, hydro.fluid_semi_axes(m.geom_size[g], m.geom_type[g]), m.geom_fluid[g],
                                   rho, beta, lf)
        mujoco.mj_applyFT(m, d, R @ lf[3:], R @ lf[:3], d.geom_xpos[g], m.geom_bodyid[g], out)
    return out


_SHAPES = """<mujoco><option density="1000" viscosity="0.0009" wind="0.1 -0.05 0.02"/><worldbody>
  <body><freejoint/>
    <geom type="ellipsoid" size="0.05 0.02 0.01" fluidshape="ellipsoid" fluidcoef="0.5 0.25 1.5 1.0 1.0"/>
    <body pos="0.1 0 0"><joint type="hinge" axis="0 0 1"/>
      <geom type="capsule" size="0.01 0.03" fluidshape="ellipsoid" fluidcoef="0.4 0.3 1.2 0.8 0.6"/></body>
    <body pos="-0.1 0 0"><joint type="ball"/>
      <geom type="cylinder" size="0.015 0.02" fluidshape="ellipsoid"/>
      <geom type="sphere" size="0.01" pos="0 0.03 0" fluidshape="ellipsoid" fluidcoef="0.1 0.2 0.3 0.4 0.5"/></body>
    <body pos="0 0.1 0"><joint type="slide" axis="0 1 0"/>
      <geom type="box" size="0.02 0.01 0.005" fluidshape="ellipsoid"/></body>
  </body></worldbody></mujoco>"""


def test_ellipsoid_core_is_mujocos_fluid_model():
    """hydro.ellipsoid_fluid_core on every geom = MuJoCo's qfrc_fluid, to 1e-9 of its size, with every term of
    the law on (drag, angular drag, viscous, Kutta and Magnus lift, added-mass velocity terms), five geom
    types (their semi-axes) and wind, at random states."""
    m = mujoco.MjModel.from_xml_string(_SHAPES)
    d = mujoco.MjData(m)
    geoms = hydro._fluid_geoms(m)
    assert list(geoms) == list(range(m.ngeom))
    rng = np.random.default_rng(11)
    for _ in range(20):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = rng.normal(size=m.nq)
        for adr in (3, 8):  # the free and the ball joint's quaternions
            d.qpos[adr:adr + 4] /= np.linalg.norm(d.qpos[adr:adr + 4])
        d.qvel[:] = rng.normal(0, 0.5, m.nv)
        mujoco.mj_forward(m, d)
        ref = d.qfrc_fluid.copy()
        assert np.max(np.abs(ref)) > 1e-4  # the state exercises the law
        got = _core_qfrc(m, d, geoms, m.opt.density, m.opt.viscosity, np.array(m.opt.wind))
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))


def test_fluid_geoms_refuses_a_body_mujoco_gives_its_inertia_box_model():
    """A body with mass and no ellipsoid-model geom gets MuJoCo's inertia-box model, which the callback
    does not reproduce: _fluid_geoms says None, and a Hydro then leaves the hull to MuJoCo."""
    m = mujoco.MjModel.from_xml_string(
        '<mujoco><option density="1000"/><worldbody><body><freejoint/><geom size="0.1" fluidshape="ellipsoid"/>'
        '<body><joint/><geom size="0.05" pos="0 0 0.2"/></body></body></worldbody></mujoco>')
    assert hydro._fluid_geoms(m) is None
    fishm = model.load()
    geoms = hydro._fluid_geoms(fishm)
    names = [mujoco.mj_id2name(fishm, mujoco.mjtObj.mjOBJ_GEOM, g) for g in geoms]
    assert {n for n in names if n.startswith("hull_")} == {"hull_head", "hull_link2", "hull_link3", "hull_link4"}


@pytest.mark.parametrize("native", [False, True])
@pytest.mark.parametrize("coef,wind", [(DEFAULT.fluid.hull_fluidcoef, (0.0, 0.0, 0.0)),
                                       ((0.5, 0.3, 1.2, 1.0, 1.0), (0.15, -0.1, 0.05))])
def test_callback_hull_forces_equal_mujocos(native, coef, wind):
    """The whole passive force and qacc with the hull's fluid forces in the callback (Python and native) =
    with MuJoCo's fluid model, to 1e-9 of their size, with lift and wind too; MuJoCo's fluid is off only
    inside the block."""
    if native:
        pytest.importorskip("numba")
    rng = np.random.default_rng(7)
    states, results = [], {}
    for src in ("mujoco", "callback"):
        p = DEFAULT.replace(fluid__hull_forces=src, fluid__hull_fluidcoef=coef)
        m = model.load(p)
        m.opt.wind = wind
        d = mujoco.MjData(m)
        if not states:
            for _ in range(6):
                _random_state(m, d, rng, speed=rng.uniform(0.05, 0.4))
                states.append((d.qpos.copy(), d.qvel.copy()))
        rows = []
        with hydro.installed(m, p, native=native) as h:
            assert h.hull_forces == src and h.native == native
            assert (m.opt.density, m.opt.viscosity) == ((0.0, 0.0) if src == "callback" else (1000.0, 0.0009))
            for qpos, qvel in states:
                d.qpos[:], d.qvel[:] = qpos, qvel
                mujoco.mj_forward(m, d)
                assert src == "mujoco" or not np.any(d.qfrc_fluid)
                rows.append(np.r_[d.qfrc_passive, d.qacc])
        assert (m.opt.density, m.opt.viscosity) == (1000.0, 0.0009)
        results[src] = np.array(rows)
    ref = results["mujoco"]
    np.testing.assert_allclose(results["callback"], ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))


def test_a_copy_made_while_installed_gets_the_hull_forces_when_installed():
    """A model copied inside installed() carries opt.density = 0 (dm_control's Physics.copy does this);
    installed with its params it gets the same hull forces, and on exit the water's density back."""
    import copy

    p = DEFAULT
    m = model.load(p)
    d = mujoco.MjData(m)
    _random_state(m, d, np.random.default_rng(2))
    with hydro.installed(m, p, native=False):
        mujoco.mj_forward(m, d)
        ref = d.qfrc_passive.copy()
        twin = copy.copy(m)
    assert twin.opt.density == 0.0
    d2 = mujoco.MjData(twin)
    d2.qpos[:], d2.qvel[:] = d.qpos, d.qvel
    with hydro.installed(twin, p, native=False) as h:
        assert h.hull_forces == "callback" and h.fluid_rho == p.fluid.density
        mujoco.mj_forward(twin, d2)
    np.testing.assert_array_equal(d2.qfrc_passive, ref)
    assert (twin.opt.density, twin.opt.viscosity) == (0.0, 0.0)  # as found


def test_installed_puts_back_the_water_it_found():
    """Nested installs keep MuJoCo's fluid step off until the outer one ends, an exception inside the block
    still puts the values back, and a model whose opt differs from its params keeps (and is computed with)
    its own water."""
    p = DEFAULT
    m = model.load(p)
    m.opt.density, m.opt.viscosity = 1020.0, 0.0011
    with hydro.installed(m, p, native=False) as h:
        assert (h.fluid_rho, h.fluid_beta) == (1020.0, 0.0011)
        with hydro.installed(m, p, native=False):
            assert m.opt.density == 0.0
        assert (m.opt.density, m.opt.viscosity) == (0.0, 0.0)
    assert (m.opt.density, m.opt.viscosity) == (1020.0, 0.0011)
    with pytest.raises(ZeroDivisionError):
        with hydro.installed(m, p, native=False):
            1 / 0
    assert (m.opt.density, m.opt.viscosity) == (1020.0, 0.0011)
    # computed with the model's water: equal to MuJoCo's fluid step on the same model
    d = mujoco.MjData(m)
    _random_state(m, d, np.random.default_rng(4))
    mujoco.mj_forward(m, d)
    ref = d.qfrc_fluid.copy()
    with hydro.installed(m, p, native=False) as h:
        got = _core_qfrc(m, d, h.fluid_geoms, h.fluid_rho, h.fluid_beta, h.wind)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))


def test_body_wrenches_map_to_qfrc_as_mj_applyFT(bent_fish):
    """add_wrench_core + wrench_to_qfrc_core (the callback's one pass over the tree) give mj_applyFT's generalised
    force for forces and torques at arbitrary points on every body, the fish bent and tilted."""
    m, d, rng = bent_fish(3, quat=[0.8, -0.3, 0.4, 0.2], spread=0.6)
    W, ours, ref = np.zeros((m.nbody, 6)), np.zeros(m.nv), np.zeros(m.nv)
    for b in list(range(1, m.nbody)) * 2:
        point, force, torque = d.xpos[b] + rng.normal(0, 0.05, 3), rng.normal(0, 1, 3), rng.normal(0, 0.01, 3)
        hydro.add_wrench_core(W, b, point, *force, *torque, d.subtree_com, m.body_rootid)
        mujoco.mj_applyFT(m, d, force, torque, point, b, ref)
    hydro.wrench_to_qfrc_core(W, d.cdof, m.body_parentid, m.dof_bodyid, ours)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    assert np.abs(ref).max() > 0.1


def test_normal_jacobian_equals_mj_jacsite(bent_fish):
    """normal_jacobian_core (the fin limiter's n . J_p from MuJoCo's cdof) equals n . mj_jacSite's Jacobian at both
    fin sites, the fish bent and tilted."""
    m, d, rng = bent_fish(8, quat=[0.7, 0.1, -0.5, 0.3], spread=0.6)
    ids = model.ids(m)
    for site in (ids.fin_centre, ids.fin_te):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        jac, a = np.zeros((3, m.nv)), np.zeros(m.nv)
        mujoco.mj_jacSite(m, d, jac, None, site)
        hydro.normal_jacobian_core(d.cdof, d.subtree_com, m.body_rootid, m.body_parentid, m.body_dofadr,
                                   m.body_dofnum, m.dof_parentid, m.site_bodyid[site], d.site_xpos[site], *n, a)
        np.testing.assert_allclose(a, n @ jac, rtol=0, atol=1e-14)
        assert np.count_nonzero(n @ jac) >= 7


@pytest.mark.parametrize("native", [False, True])
def test_release_all_at_exit_releases_and_later_exits_do_nothing(native, monkeypatch):
    """The exit handler releases every open installation (callback and water put back, native table
    emptied); a block closed afterwards (an environment collected after interpreter exit) does nothing."""
    from robofish_mj import native as nat

    if native and not nat.available():
        pytest.skip("numba missing")
    monkeypatch.setitem(hydro._STATE, "at_exit", False)
    m = model.load(DEFAULT)
    water = (m.opt.density, m.opt.viscosity)
    ctx = hydro.installed(m, DEFAULT, native=native)
    ctx.__enter__()
    assert mujoco.get_mjcb_passive() is not None and m.opt.density == 0.0
    hydro._release_all()
    assert mujoco.get_mjcb_passive() is None and not hydro._REGISTRY
    assert (m.opt.density, m.opt.viscosity) == water
    ctx.__exit__(None, None, None)  # after exit: nothing left to release, no error
    assert mujoco.get_mjcb_passive() is None and not hydro._REGISTRY


def test_an_environment_left_open_at_exit_ends_quietly(tmp_path):
    """A script that never closes its environment exits with no "Exception ignored" report. The
    collector closes the installation after the module is torn down (here: a numba function defined
    in the script keeps it alive that long)."""
    import os
    import subprocess
    import sys
    import textwrap

    pytest.importorskip("numba")
    script = tmp_path / "left_open.py"
    script.write_text(textwrap.dedent("""
        import numba
        import numpy as np
        from robofish_mj import tasks

        env = tasks.load("swim", environment_kwargs={"time_limit": 1.0})
        env.reset()
        env.step(np.array([1.0, 0.0, 0.0, 0.0]))

        @numba.njit
        def f(a):
            return 0.0

        f(np.zeros(1))
    """))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "MUJOCO_GL": "egl"})
    assert out.returncode == 0, out.stderr
    assert "Exception ignored" not in out.stderr and "Traceback" not in out.stderr, out.stderr
