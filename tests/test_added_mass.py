"""Added mass in the equations of motion: Lamb's coefficients, closed-form pushes, the whole fish.

The fluid's inertia enters MuJoCo's mass matrix inside the passive callback
(robofish_mj.hydro.added_mass_core; docs/model.md, "Added mass"). These tests check the
coefficients against closed forms and MuJoCo's own compiler, a lone body pushed from rest
against F / (m + m_a) for every integrator, and the fish as a whole.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from robofish_mj import hydro, model, openloop
from robofish_mj.params import DEFAULT

RHO = DEFAULT.fluid.density


def _prolate(a: float, b: float) -> tuple[float, float, float]:
    """Lamb's k1 (axial), k2 (transverse), k' (rotation about a transverse axis) of a prolate spheroid."""
    e = math.sqrt(1.0 - b * b / (a * a))
    L = math.log((1 + e) / (1 - e))
    a0 = 2 * (1 - e * e) / e**3 * (0.5 * L - e)
    b0 = 1 / e**2 - (1 - e * e) / (2 * e**3) * L
    kr = e**4 * (b0 - a0) / ((2 - e * e) * (2 * e * e - (2 - e * e) * (b0 - a0)))
    return a0 / (2 - a0), b0 / (2 - b0), kr


def test_sphere_added_mass_is_half_the_displaced_mass():
    mass, inertia = hydro.ellipsoid_added_mass((0.03, 0.03, 0.03), rho=RHO)
    np.testing.assert_allclose(mass, 0.5 * RHO * 4 / 3 * math.pi * 0.03**3, rtol=1e-9)
    np.testing.assert_allclose(inertia, 0.0, atol=1e-15)


@pytest.mark.parametrize("ratio", [2.0, 5.0, 10.0])
def test_prolate_spheroid_matches_lambs_closed_form(ratio):
    a, b = 0.05, 0.05 / ratio
    mass, inertia = hydro.ellipsoid_added_mass((a, b, b), rho=RHO)
    k1, k2, kr = _prolate(a, b)
    V = 4 / 3 * math.pi * a * b * b
    np.testing.assert_allclose(mass, RHO * V * np.array([k1, k2, k2]), rtol=1e-8)
    # rotation about a transverse axis: k' times the displaced fluid's moment of inertia
    np.testing.assert_allclose(inertia[1:], kr * RHO * V * (a * a + b * b) / 5, rtol=1e-8)
    assert inertia[0] == pytest.approx(0.0, abs=1e-15)  # about the axis of symmetry
    if ratio == 5.0:  # Lamb's table at L/D = 5
        assert (k1, k2) == pytest.approx((0.059, 0.894), abs=2e-3)


def test_hull_added_mass_equals_mujocos_virtual_mass():
    """The same Lamb integrals MuJoCo's compiler evaluates for its ellipsoid model's velocity terms."""
    m = model.load()
    mass, inertia = hydro.added_mass_table()
    for i, name in enumerate(("hull_head", "hull_link2", "hull_link3", "hull_link4")):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        np.testing.assert_allclose(mass[i], RHO * m.geom_fluid[g, 6:9], rtol=1e-5)
        np.testing.assert_allclose(inertia[i], RHO * m.geom_fluid[g, 9:12], rtol=1e-5)


def test_fin_added_mass_is_eq2():
    mass, inertia = hydro.plate_added_mass(rho=RHO, span=DEFAULT.fin.span, half_chord=DEFAULT.fin.half_chord)
    assert mass[1] == pytest.approx(math.pi * RHO * 0.06 * 0.025**2, rel=1e-12)  # 0.118 kg
    assert mass[0] == mass[2] == 0.0
    assert inertia[2] == pytest.approx(math.pi * RHO * 0.06 * 0.025**4 / 8, rel=1e-12)


def test_added_mass_off_is_all_zero():
    mass, inertia = hydro.added_mass_table(DEFAULT.replace(fluid__added_mass=False))
    assert not mass.any() and not inertia.any()


# --- a lone body pushed from rest -------------------------------------------------------------

def _lone_body(geom: str, mass: float, inertia, integrator: str):
    spec = mujoco.MjSpec.from_string(f"""
    <mujoco><option timestep="0.001" integrator="{integrator}" gravity="0 0 0" density="0"/>
      <worldbody><body name="b"><freejoint/>
        <inertial pos="0 0 0" mass="{mass}" diaginertia="{inertia[0]} {inertia[1]} {inertia[2]}"/>
        {geom}
        <body name="tag"><joint type="hinge"/><inertial pos="0 0 0" mass="1e-7" diaginertia="1e-12 1e-12 1e-12"/></body>
        </body></worldbody></mujoco>""")
    return spec.compile()


class _PythonAddedMass:
    """The callback's added-mass step (hydro.added_mass_core + add_lower_csr + mj_factorM) on one body."""

    def __init__(self, m, mass, inertia, kirchhoff=True):
        self.mass, self.inertia = np.atleast_2d(np.asarray(mass, float)), np.atleast_2d(np.asarray(inertia, float))
        self.kirchhoff = np.array([int(kirchhoff)])
        self.tree = [np.array(a, dtype=np.int64) for a in (m.body_parentid, m.body_rootid, m.body_dofadr,
                                                            m.body_dofnum, m.dof_bodyid, m.dof_parentid)]
        self.scratch = np.zeros(hydro.added_mass_scratch_size(m.nbody))
        self.rowadr, self.rownnz, self.colind = m.M_rowadr.copy(), m.M_rownnz.copy(), m.M_colind.copy()
        assert not m.dof_simplenum.any()  # the sparsity of M must hold M + M_A's off-diagonal terms

    def __call__(self, m, d):
        A, W = np.zeros((m.nv, m.nv)), np.zeros((m.nbody, 6))
        one = np.array([1])  # body 1, at its origin (the point row of d.xpos)
        hydro.added_mass_core(d.cdof, d.cdof_dot, d.cvel, d.subtree_com, d.xmat, d.xpos, d.qvel, *self.tree, one, one,
                              self.mass, self.inertia, self.kirchhoff, 1, self.scratch, W, A)
        hydro.add_lower_csr(d.M, A, self.rowadr, self.rownnz, self.colind)
        mujoco.mj_factorM(m, d)
        hydro.wrench_to_qfrc_core(W, d.cdof, self.tree[0], self.tree[4], d.qfrc_passive)


def _jacobian_added_mass(m, d, geoms, bodies, mass, inertia, kirchhoff):
    """Reference for added_mass_core: the same Kirchhoff reaction per geom from mj_jac / mj_jacDot at its centre,
    A = sum J_p^T R M_A R^T J_p + J_r^T R I_A R^T J_r and f = sum J^T (F, T), in plain NumPy."""
    A, f = np.zeros((m.nv, m.nv)), np.zeros(m.nv)
    for k, (g, b) in enumerate(zip(geoms, bodies)):
        jp, jr, jpd, jrd = (np.zeros((3, m.nv)) for _ in range(4))
        point = d.geom_xpos[g].copy()
        mujoco.mj_jac(m, d, jp, jr, point, b)
        mujoco.mj_jacDot(m, d, jpd, jrd, point, b)
        R = d.xmat[b].reshape(3, 3)
        Ma, Ia = np.diag(mass[k]), np.diag(inertia[k])
        Bp, Br = R.T @ jp, R.T @ jr
        A += Bp.T @ Ma @ Bp + Br.T @ Ia @ Br
        v, w, ab, alb = Bp @ d.qvel, Br @ d.qvel, R.T @ jpd @ d.qvel, R.T @ jrd @ d.qvel
        F = -Ma @ (ab - np.cross(w, v))
        T = -Ia @ alb
        if kirchhoff[k]:
            F -= np.cross(w, Ma @ v)
            T -= np.cross(v, Ma @ v) + np.cross(w, Ia @ w)
        f += Bp.T @ F + Br.T @ T
    return np.tril(A), f


def _tree_added_mass(m, d, geoms, bodies, mass, inertia, kirchhoff):
    """added_mass_core + wrench_to_qfrc_core: the callback's (A, f)."""
    tree = [np.asarray(x, dtype=np.int64) for x in (m.body_parentid, m.body_rootid, m.body_dofadr, m.body_dofnum,
                                                      m.dof_bodyid, m.dof_parentid)]
    A, W, f = np.zeros((m.nv, m.nv)), np.zeros((m.nbody, 6)), np.zeros(m.nv)
    hydro.added_mass_core(d.cdof, d.cdof_dot, d.cvel, d.subtree_com, d.xmat, d.geom_xpos, d.qvel, *tree,
                          np.asarray(geoms), np.asarray(bodies), mass, inertia, np.asarray(kirchhoff), len(geoms),
                          np.zeros(hydro.added_mass_scratch_size(m.nbody)), W, A)
    hydro.wrench_to_qfrc_core(W, d.cdof, tree[0], tree[4], f)
    return A, f


_GENERAL_TREE = """
<mujoco><option gravity="0 0 0" density="0"/>
  <worldbody>
    <geom name="on_world" type="sphere" size="0.02" pos="0.3 0 0"/>
    <body name="static" pos="0 0.2 0"><geom type="sphere" size="0.02"/></body>
    <body name="swing" pos="0 0 0.1"><joint type="hinge" axis="0 1 0"/><geom type="capsule" size="0.01 0.05"/>
      <body name="welded" pos="0.1 0 0" euler="10 20 30"><geom type="box" size="0.02 0.01 0.03"/>
        <body name="balled" pos="0.05 0 0"><joint type="ball"/><geom type="ellipsoid" size="0.03 0.01 0.02"/></body>
      </body>
    </body>
    <body name="slider" pos="0 -0.2 0"><joint type="slide" axis="1 0 0"/><joint type="hinge" axis="0 0 1"/>
      <geom type="box" size="0.03 0.02 0.01" pos="0.02 0 0"/></body>
    <body name="free_a" pos="0.5 0 0"><freejoint/><geom type="ellipsoid" size="0.04 0.02 0.01"/>
      <body name="tail_a" pos="0.06 0 0"><joint type="hinge" axis="0 0 1"/><geom type="box" size="0.03 0.005 0.02"/></body>
    </body>
    <body name="free_b" pos="-0.5 0 0"><freejoint/><geom type="sphere" size="0.03"/>
      <body name="stuck_b" pos="0 0.05 0"><geom type="sphere" size="0.01" pos="0.01 0 0"/></body>
    </body>
  </worldbody>
</mujoco>"""


def test_tree_cores_on_a_general_tree():
    """The tree cores against MuJoCo's own Jacobians on a model the fish is not: several trees (two free bodies,
    a hinge and a slide+hinge on the world), bodies with no dofs (static, and welded mid-chain), a ball joint
    and a geom on the world itself, every geom with added mass, velocity products on and off."""
    m = mujoco.MjModel.from_xml_string(_GENERAL_TREE)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(21)
    d.qpos[:] = rng.uniform(-0.8, 0.8, m.nq)
    mujoco.mj_normalizeQuat(m, d.qpos)
    d.qvel[:] = rng.normal(0, 1.0, m.nv)
    mujoco.mj_forward(m, d)
    assert len(set(m.body_rootid[1:])) >= 5 and (m.body_dofnum[1:] == 0).sum() >= 3
    assert np.ptp(d.subtree_com[np.unique(m.body_rootid[1:])], axis=0).max() > 0.5  # the trees' origins differ
    geoms = np.arange(m.ngeom)
    bodies = m.geom_bodyid.astype(np.int64)
    mass, inertia = rng.uniform(0.01, 0.1, (m.ngeom, 3)), rng.uniform(1e-5, 1e-4, (m.ngeom, 3))
    kirchhoff = rng.integers(0, 2, m.ngeom)
    A, f = _tree_added_mass(m, d, geoms, bodies, mass, inertia, kirchhoff)
    A_ref, f_ref = _jacobian_added_mass(m, d, geoms, bodies, mass, inertia, kirchhoff)
    np.testing.assert_allclose(A, A_ref, rtol=0, atol=1e-12 * np.abs(A_ref).max())
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-12 * np.abs(f_ref).max())
    # forces on every body, world included, against mj_applyFT; n . J_p against mj_jac at a point of every body
    W, ours, ref = np.zeros((m.nbody, 6)), np.zeros(m.nv), np.zeros(m.nv)
    for b in range(m.nbody):
        point, force, torque = d.xpos[b] + rng.normal(0, 0.05, 3), rng.normal(0, 1, 3), rng.normal(0, 0.1, 3)
        hydro.add_wrench_core(W, b, point, *force, *torque, d.subtree_com, m.body_rootid)
        mujoco.mj_applyFT(m, d, force, torque, point, b, ref)
        n = rng.normal(size=3)
        jac, a = np.zeros((3, m.nv)), np.zeros(m.nv)
        mujoco.mj_jac(m, d, jac, None, point, b)
        hydro.normal_jacobian_core(d.cdof, d.subtree_com, m.body_rootid, m.body_parentid, m.body_dofadr,
                                   m.body_dofnum, m.dof_parentid, b, point, *n, a)
        np.testing.assert_allclose(a, n @ jac, rtol=0, atol=1e-14, err_msg=f"body {b}")
    hydro.wrench_to_qfrc_core(W, d.cdof, m.body_parentid, m.dof_bodyid, ours)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_tree_added_mass_equals_the_jacobian_form(bent_fish):
    """added_mass_core's composite-inertia sums on MuJoCo's tree give the per-geom Jacobian form's A and f to
    round-off, on the fish bent, tilted and moving in every dof (the fin's velocity products on, the hull's off)."""
    m, d, _ = bent_fish(5, quat=[0.9, 0.2, -0.3, 0.25], spread=0.5, qvel_sd=0.7)
    h = hydro.Hydro(m)
    assert set(h.am_kirchhoff) == {0, 1}
    args = (h.geoms, h.bodies, h.am_mass, h.am_inertia, h.am_kirchhoff)
    A_ref, f_ref = _jacobian_added_mass(m, d, *args)
    A, f = _tree_added_mass(m, d, *args)
    np.testing.assert_allclose(A, A_ref, rtol=0, atol=1e-12 * np.abs(A_ref).max())
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-12 * np.abs(f_ref).max())
    assert np.abs(f_ref).max() > 1e-3 and not np.triu(A, 1).any()


def _push(m, cb, wrench_body, duration=0.05):
    """Constant body-frame wrench from rest; returns the mean body-frame (linear, angular) acceleration.

    The body carries a massless jointed tag: a childless free body's dofs are "simple" to MuJoCo
    (M stored diagonal), which the fish's head, with its tail, never is."""
    d = mujoco.MjData(m)
    d.qpos[3:7] = [math.cos(0.35), 0.3 * math.sin(0.35), -0.5 * math.sin(0.35), 0.81 * math.sin(0.35)]  # tilted
    mujoco.mj_normalizeQuat(m, d.qpos)
    mujoco.mj_forward(m, d)
    R = d.xmat[1].reshape(3, 3)
    mujoco.set_mjcb_passive(cb)
    try:
        n = int(round(duration / m.opt.timestep))
        for _ in range(n):
            Rn = d.xmat[1].reshape(3, 3)
            d.xfrc_applied[1, :3] = Rn @ wrench_body[:3]
            d.xfrc_applied[1, 3:] = Rn @ wrench_body[3:]
            mujoco.mj_step(m, d)
    finally:
        mujoco.set_mjcb_passive(None)
    return R.T @ d.qvel[:3] / duration, d.qvel[3:6] / duration  # free joint: world linear, local angular


@pytest.mark.parametrize("integrator", ["implicitfast", "implicit", "Euler", "RK4"])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_lone_hull_ellipsoid_accelerates_at_F_over_m_plus_ma(integrator, axis):
    semi = (0.02, 0.009, 0.0199)  # link 3's hull ellipsoid (m)
    m_dry = RHO * 4 / 3 * math.pi * np.prod(semi)
    i_dry = m_dry / 5 * np.array([semi[1] ** 2 + semi[2] ** 2, semi[0] ** 2 + semi[2] ** 2, semi[0] ** 2 + semi[1] ** 2])
    ma, ia = hydro.ellipsoid_added_mass(semi, rho=RHO)
    m = _lone_body(f'<geom type="ellipsoid" size="{semi[0]} {semi[1]} {semi[2]}" mass="0"/>', m_dry, i_dry, integrator)
    cb = _PythonAddedMass(m, ma, ia)
    w = np.zeros(6)
    w[axis] = 1e-3  # N
    lin, _ = _push(m, cb, w)
    assert lin[axis] == pytest.approx(1e-3 / (m_dry + ma[axis]), rel=0.03)
    w = np.zeros(6)
    w[3 + axis] = 1e-7  # N m
    _, ang = _push(m, cb, w)
    assert ang[axis] == pytest.approx(1e-7 / (i_dry[axis] + ia[axis]), rel=0.03)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_fin_plate_accelerates_at_F_over_m_plus_ma(axis):
    """Normal to the plate (y) the fin carries Eq. (2)'s m_a (40x its own 3 g); along chord and span, nothing."""
    p = DEFAULT
    d = model.derive(p)
    m_dry, i_dry = d.masses[4], np.array(d.inertias[4])
    ma, ia = hydro.plate_added_mass(rho=RHO, span=p.fin.span, half_chord=p.fin.half_chord)
    size = (p.geometry.link_lengths[4] / 2, p.geometry.fin_thickness / 2, p.fin.span / 2)
    m = _lone_body(f'<geom type="box" size="{size[0]} {size[1]} {size[2]}" mass="0"/>', m_dry, i_dry, "implicitfast")
    cb = _PythonAddedMass(m, ma, ia)
    w = np.zeros(6)
    w[axis] = 1e-3
    lin, _ = _push(m, cb, w)
    assert lin[axis] == pytest.approx(1e-3 / (m_dry + ma[axis]), rel=0.03)
    w = np.zeros(6)
    w[3 + axis] = 1e-7
    _, ang = _push(m, cb, w, duration=0.02)
    assert ang[axis] == pytest.approx(1e-7 / (i_dry[axis] + ia[axis]), rel=0.03)
    if axis == 1:
        assert ma[1] / m_dry > 30


# --- the whole fish ----------------------------------------------------------------------------

def _effective_mass_ratio(native: bool, axis: int, params=DEFAULT) -> float:
    """The straight fish at rest, rigid (joints and ballasts locked), pushed on every body with m_b a0
    along a world axis: the field that would accelerate the dry fish uniformly at a0. Effective mass over
    dry mass = a0 / (its centre of mass's acceleration), from the root block of M + M_A."""
    m = model.load(params)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    a0 = 0.5  # m/s^2
    for b in range(1, m.nbody):
        d.xfrc_applied[b, axis] = m.body_mass[b] * a0
    with hydro.installed(m, params, native=native) as h:
        mujoco.mj_forward(m, d)
        h.check()
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)  # M + M_A as the callback left it
        f = M @ d.qacc  # every generalised force of this instant (buoyancy balances weight)
        jac = np.zeros((3, m.nv))
        mujoco.mj_jacSubtreeCom(m, d, jac, 1)
    a_root = np.linalg.solve(M[:6, :6], f[:6])  # rigid fish: the free joint's six dofs only
    return a0 / (jac[:, :6] @ a_root)[axis]


@pytest.mark.parametrize("native", [False, True])
def test_whole_fish_effective_mass(native):
    """Laterally the water more than doubles the fish's inertia (hull 76 g and fin 118 g against 87 g dry);
    axially it adds only the hull's 34 g."""
    if native:
        pytest.importorskip("numba")
    assert _effective_mass_ratio(native, 1) >= 2.0
    assert 1.0 <= _effective_mass_ratio(native, 0) <= 1.6
    assert _effective_mass_ratio(native, 1, DEFAULT.replace(fluid__added_mass=False)) == pytest.approx(1.0, rel=1e-9)


def test_without_added_mass_the_fish_is_its_dry_mass():
    m = model.load(DEFAULT.replace(fluid__added_mass=False))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    for b in range(1, m.nbody):
        d.xfrc_applied[b, 1] = m.body_mass[b] * 0.5
    with hydro.installed(m, DEFAULT.replace(fluid__added_mass=False)):
        mujoco.mj_forward(m, d)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSubtreeCom(m, d, jac, 1)
    assert (jac @ d.qacc)[1] == pytest.approx(0.5, rel=1e-9)


def test_native_equals_python_with_added_mass():
    pytest.importorskip("numba")
    m = model.load()
    out = {}
    for native in (False, True):
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        rng = np.random.default_rng(11)
        d.qpos[8:12] = rng.uniform(-0.5, 0.5, 4)
        d.qvel[:] = rng.normal(0, 0.5, m.nv)
        with hydro.installed(m, native=native) as h:
            mujoco.mj_forward(m, d)
            h.check()
        out[native] = (d.qacc.copy(), d.qfrc_passive.copy(), d.M.copy())
    for a, b in zip(out[False], out[True]):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)


def test_added_mass_adds_no_weight_hover_unchanged():
    """Tail still, 10 s: depth drift < 1 mm and attitude < 0.1 deg, as without added mass."""
    traj = openloop.simulate(gait="none", duration=10.0, record_every=10)
    assert np.max(np.abs(traj.position_ned[:, 2] - traj.position_ned[0, 2])) < 1e-3
    assert np.max(np.abs(np.degrees(traj.euler_ned[:, :2]))) < 0.1
    assert traj.summary()["limiter_active_fraction"] == 0.0


# --- what the added mass does to swimming (slow: seconds of simulation each) -------------------

def _open_loop(dt: float, scales):
    return openloop.simulate_batch(DEFAULT.replace(timestep=dt), amplitude_scales=list(scales), duration=12.0,
                          record_every=max(1, int(round(0.005 / dt))))


@pytest.mark.slow
def test_forward_swim_converged_in_time_step():
    """dt = 1 ms against 0.25 ms, default and fast gait: speed within 2 %, head yaw amplitude within 10 %."""
    coarse, fine = _open_loop(0.001, (1.0, 2.0)), _open_loop(0.00025, (1.0, 2.0))
    for c, f in zip(coarse, fine):
        assert c.summary["surge_speed_mps"] == pytest.approx(f.summary["surge_speed_mps"], rel=0.02)
        assert c.summary["head_yaw_amplitude_deg"] == pytest.approx(f.summary["head_yaw_amplitude_deg"], rel=0.10)


@pytest.mark.slow
def test_default_gait_is_calibrated_and_steady_headed():
    """From rest: 0.184 m/s +- 5 % (calibrated) at St 0.2-0.4 with driven joints <= 35 deg, and the
    recoil targets: head yaw <= 8 deg, snout <= 0.03 BL, surge ripple <= 10 %, no limiter."""
    traj = openloop.simulate(duration=20.0, record_every=5)
    s = traj.summary()
    assert s["surge_speed_mps"] == pytest.approx(0.184, rel=0.05)
    assert 0.2 <= s["strouhal"] <= 0.4
    assert np.degrees(np.max(np.abs(traj.joint_angles[:, :3]))) <= 35.0
    assert s["head_yaw_amplitude_deg"] <= 8.0
    assert s["snout_amplitude_bl"] <= 0.03
    assert s["surge_ripple"] <= 0.10
    assert s["limiter_active_fraction"] == 0.0


@pytest.fixture(scope="module")
def p2_20s():
    """20 s of P2 in closed loop at the default 1 ms (one run shared by the tests below)."""
    from robofish_mj import experiments

    return experiments.run_track("p2", duration=20.0).summary()


@pytest.mark.slow
def test_limiter_inactive_in_the_closed_loop(p2_20s):
    """The fin-force stability limiter shapes nothing: inactive in >= 99 % of the callback's evaluations."""
    from robofish_mj import experiments

    assert p2_20s["limiter_active_fraction"] <= 0.01
    assert experiments.run_track("p1", duration=20.0).summary()["limiter_active_fraction"] <= 0.01
    assert experiments.run_step_test("speed", 0.4, duration=20.0).summary()["limiter_active_fraction"] <= 0.01


@pytest.mark.slow
def test_p2_converged_in_time_step(p2_20s):
    """P2 closed loop, 20 s, dt = 1 ms against 0.25 ms: speed within 2 %, head yaw amplitude within 10 %."""
    from robofish_mj import experiments

    fine = experiments.run_track("p2", duration=20.0, params=DEFAULT.replace(timestep=0.00025)).summary()
    assert p2_20s["mean_speed_mps"] == pytest.approx(fine["mean_speed_mps"], rel=0.02)
    assert p2_20s["head_yaw_amplitude_deg"] == pytest.approx(fine["head_yaw_amplitude_deg"], rel=0.10)


@pytest.mark.slow
def test_p2_recoil_targets(p2_20s):
    """20 s of P2 (0.40 m/s, speed by amplitude at 2.857 Hz): head yaw <= 8 deg and snout <= 0.03 BL."""
    assert p2_20s["head_yaw_amplitude_deg"] <= 8.0
    assert p2_20s["snout_amplitude_bl"] <= 0.03


@pytest.mark.slow
def test_p2_surge_ripple_target(p2_20s):
    # measured 0.017 with speed by tail-beat frequency (0.101 when amplitude alone made the speed)
    assert p2_20s["surge_ripple"] <= 0.10
