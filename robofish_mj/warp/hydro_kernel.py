"""Added mass, buoyancy and the caudal-fin forces as Warp kernels: MuJoCo Warp's passive callback.

The same laws as :mod:`robofish_mj.hydro` (the reference) and its numba twin
:mod:`robofish_mj.native.hydro_kernel`, evaluated for every world of a batch at once:

* added mass (``hydro.added_mass_table``'s coefficients, ``hydro.added_mass_core``'s
  equations): J^T M_A J into the mass matrix ``M`` (which MuJoCo Warp factors after the
  passive stage, so the smooth acceleration and the implicit integrator see M + M_A),
  Kirchhoff's explicit terms into ``qfrc_passive``;
* the hull's ellipsoid fluid forces (``fluid.hull_forces = "callback"``; :func:`ellipsoid_fluid`, a port of
  ``hydro.ellipsoid_fluid_core``), with MuJoCo Warp's own fluid step off (``put_fish``);
* buoyancy: +rho V g (world z up) at each buoyant geom's centre (``hydro.Hydro.apply``);
* fin lift F_J of Eq. (3) (sin a |cos a|, D4 in docs/model.md) at the fin centre along
  the plate normal, with the inflow from the fin's own velocity (or the paper's fixed U_m);
* Lighthill's reactive force at the trailing edge (Lighthill 1971), dissipative when the
  plate backs through the water;
* the stability limiter of ``hydro.fin_forces_core``, with the effective masses
  1 / (a^T M^-1 a), a = J_site^T n, from MuJoCo Warp's own factor of M.

:func:`fin_forces` is a line-by-line port of ``hydro.fin_forces_core`` (its
callees ``fin_normal_force_core``'s F_J and ``lighthill_coefficients`` as
:func:`fin_lift` and :func:`lighthill_coefficients`); ``tests/test_warp.py``
evaluates both on the same inputs and on the same MuJoCo states (ARCHITECTURE rule 12).

:class:`WarpHydro` is installed as ``mujoco_warp.Model.callback.passive``: a
per-model callback that MuJoCo Warp calls inside its passive-force stage, after
its own ``qfrc_passive`` (springs, dampers, the ellipsoid fluid model) is
summed. It only launches kernels (no per-world Python), so on CUDA it is
captured into the step's graph like the rest of the step. Frames: world, z up
(MuJoCo's); fin site axes as in ``hydro.fin_forces_core`` (x = headward chord,
y = plate normal). Arithmetic is float32, MuJoCo Warp's ``float``.
"""

from __future__ import annotations

from typing import Tuple

import numpy as np
import warp as wp
from mujoco_warp._src import smooth
from mujoco_warp._src.support import jac_dof, jac_dot_dof

__all__ = ["NOUT", "NREADOUT", "WarpHydro", "ellipsoid_fluid", "evaluate_ellipsoid_fluid", "fin_forces", "fin_lift", "lighthill_coefficients", "evaluate_fin_forces", "added_mass_wrench"]

MAX_BUOY = 16  # buoyant geoms per fish, as robofish_mj.native.hydro_kernel
NOUT = 11  # fin read-out of one evaluation: the layout of hydro.fin_forces_core's ``out``
NREADOUT = NOUT + 2  # per world: that, then the limiter counters of hydro.Hydro.last (evaluations, capped ones)
vec5 = wp.types.vector(length=5, dtype=float)


@wp.func
def fin_lift(wn: float, wt: float, rho: float, span: float, half_chord: float) -> float:
    """F_J = 2 pi rho L C U^2 sin(alpha) |cos(alpha)| (N), Eq. (3) with D4 (``hydro.fin_normal_force_core``).

    Evaluated as 2 pi rho L C wn |wt| from the inflow's components wn = U sin(alpha),
    wt = U cos(alpha): the same value, without the float32 round-off that atan2, sin and
    cos add (up to ~1e-4 relative near alpha = 90 deg).
    """
    return 2.0 * wp.pi * rho * span * half_chord * wn * wp.abs(wt)


@wp.func
def lighthill_coefficients(w: float, u_h: float, m_v: float) -> wp.vec2:
    """(c_t, c_n) = (m_v w^2 / 2, -m_v max(u_h, 0) w) (N): ``hydro.lighthill_coefficients``."""
    return wp.vec2(0.5 * m_v * w * w, -m_v * wp.max(u_h, 0.0) * w)


@wp.func
def fin_forces(
    tau: wp.vec3,
    n: wp.vec3,
    head_x: wp.vec3,
    v_centre: wp.vec3,
    v_te: wp.vec3,
    fixed_inflow: int,
    inflow_speed: float,
    rho: float,
    span: float,
    half_chord: float,
    lift_scale: float,
    reactive_scale: float,
    dt: float,
    m_eff_centre: float,
    m_eff_te: float,
) -> Tuple[wp.vec3, wp.vec3, vec5]:
    """``hydro.fin_forces_core`` for one fin, world axes.

    Args:
        tau: unit chord direction pointing headward (fin site x axis).
        n: unit plate normal (fin site y axis).
        head_x: the head's forward axis.
        v_centre, v_te: fin-centre and trailing-edge velocities (m/s).
        fixed_inflow: 1 = the paper's constant U_m (``inflow_speed``), 0 = relative inflow.
        dt: time step (s), 0 = no stability limiter; m_eff_*: effective masses along n (kg).

    Returns:
        (force at the fin centre (lift, N), force at the trailing edge (reactive, N),
        (thrust along head_x (N), F_J (N), U (m/s), alpha (rad), the limiter's ratio c dt / m_eff)).
    """
    if fixed_inflow != 0:
        lat = wp.dot(v_centre, n)
        w_rel = -inflow_speed * head_x - lat * n
    else:
        w_rel = -v_centre
    wn = wp.dot(w_rel, n)
    wt = wp.dot(w_rel, tau)
    U = wp.sqrt(wn * wn + wt * wt)
    alpha = wp.atan2(wn, wt)
    F_J = fin_lift(wn, wt, rho, span, half_chord)
    # stability limiter (hydro.fin_forces_core): damping capped at what stops v_n within one step
    c_lift = lift_scale * 2.0 * wp.pi * rho * span * half_chord * wp.abs(wt)
    ratio_lift = c_lift * dt / m_eff_centre
    F_J = F_J * lift_scale / wp.max(1.0, ratio_lift)
    f_centre = F_J * n
    m_v = reactive_scale * 0.25 * wp.pi * rho * span * span
    w = wp.dot(v_te, n)
    u_h = wp.dot(v_te, tau)
    c = lighthill_coefficients(w, u_h, m_v)
    ratio_te = m_v * u_h * dt / m_eff_te
    c_n = c[1] / wp.max(1.0, ratio_te)
    f_te = c[0] * tau + c_n * n
    thrust = wp.dot(f_centre + f_te, head_x)
    return f_centre, f_te, vec5(thrust, F_J, U, alpha, wp.max(ratio_lift, ratio_te))


@wp.func
def added_mass_wrench(
    R: wp.mat33, mass: wp.vec3, inertia: wp.vec3, v: wp.vec3, w: wp.vec3, ab: wp.vec3, alb: wp.vec3, kirchhoff: int
) -> Tuple[wp.vec3, wp.vec3]:
    """The explicit part of Kirchhoff's added-mass reaction, world axes: ``hydro.added_mass_core``'s F, T.

    F = -M_A (dv/dt|bias - w x v) [- w x (M_A v)],  T = -I_A dw/dt|bias [- v x (M_A v) - w x (I_A w)]
    (Lamb 1932, §124), body axes, with v, w the body-frame velocity of the point and ab, alb
    its bias accelerations R^T dJ qvel; the bracketed velocity products only with ``kirchhoff``.

    Returns:
        (force, torque) in world axes (N, N m), = R (F, T).
    """
    F = -wp.cw_mul(mass, ab - wp.cross(w, v))
    T = -wp.cw_mul(inertia, alb)
    if kirchhoff != 0:
        pm = wp.cw_mul(mass, v)
        F = F - wp.cross(w, pm)
        T = T - wp.cross(v, pm) - wp.cross(w, wp.cw_mul(inertia, w))
    return R * F, R * T


@wp.kernel
def _added_mass(
    nv: int,
    nbuoy: int,
    body_parentid: wp.array[int],
    body_rootid: wp.array[int],
    jnt_type: wp.array[int],
    jnt_dofadr: wp.array[int],
    dof_bodyid: wp.array[int],
    dof_jntid: wp.array[int],
    body_isdofancestor: wp.array2d[int],
    M_colind: wp.array[int],
    M_row: wp.array[int],
    subtree_com: wp.array2d[wp.vec3],
    cdof: wp.array2d[wp.spatial_vector],
    cvel: wp.array2d[wp.spatial_vector],
    cdof_dot: wp.array2d[wp.spatial_vector],
    geom_xpos: wp.array2d[wp.vec3],
    xmat: wp.array2d[wp.mat33],
    qvel: wp.array2d[float],
    buoy_geom: wp.array[int],
    buoy_body: wp.array[int],
    kirchhoff: wp.array[int],
    am_mass: wp.array2d[wp.vec3],
    am_inertia: wp.array2d[wp.vec3],
    M: wp.array2d[float],
    qfrc_passive: wp.array2d[float],
):
    """Added mass of every buoyant geom of one world: into M (lower CSR) and its explicit terms into qfrc_passive.

    As ``hydro.Hydro.add_added_mass``: J_p^T R M_A R^T J_p + J_r^T R I_A R^T J_r at the geom centre
    added to M (the callback refactors M afterwards), F, T of :func:`added_mass_wrench` as J^T (F, T).
    """
    worldid = wp.tid()
    for k in range(nbuoy):
        b = buoy_body[k]
        point = geom_xpos[worldid, buoy_geom[k]]
        R = xmat[worldid, b]
        Rt = wp.transpose(R)
        mass = am_mass[worldid, k]
        inertia = am_inertia[worldid, k]
        vw = wp.vec3(0.0)
        ww = wp.vec3(0.0)
        aw = wp.vec3(0.0)
        alw = wp.vec3(0.0)
        for j in range(nv):
            jp, jr = jac_dof(body_parentid, body_rootid, dof_bodyid, body_isdofancestor, subtree_com, cdof, point, b,
                             j, worldid)
            jpd, jrd = jac_dot_dof(body_parentid, body_rootid, jnt_type, jnt_dofadr, dof_bodyid, dof_jntid,
                                   body_isdofancestor, subtree_com, cdof, cvel, cdof_dot, point, b, j, worldid)
            q = qvel[worldid, j]
            vw += jp * q
            ww += jr * q
            aw += jpd * q
            alw += jrd * q
        Fw, Tw = added_mass_wrench(R, mass, inertia, Rt * vw, Rt * ww, Rt * aw, Rt * alw, kirchhoff[k])
        for j in range(nv):
            jp, jr = jac_dof(body_parentid, body_rootid, dof_bodyid, body_isdofancestor, subtree_com, cdof, point, b,
                             j, worldid)
            qfrc_passive[worldid, j] += wp.dot(jp, Fw) + wp.dot(jr, Tw)
        for e in range(M_colind.shape[0]):
            i = M_row[e]
            c = M_colind[e]
            pi, ri = jac_dof(body_parentid, body_rootid, dof_bodyid, body_isdofancestor, subtree_com, cdof, point, b,
                             i, worldid)
            pc, rc = jac_dof(body_parentid, body_rootid, dof_bodyid, body_isdofancestor, subtree_com, cdof, point, b,
                             c, worldid)
            M[worldid, e] += wp.dot(wp.cw_mul(mass, Rt * pi), Rt * pc) + wp.dot(wp.cw_mul(inertia, Rt * ri), Rt * rc)


@wp.func
def ellipsoid_fluid(w: wp.vec3, v: wp.vec3, s: wp.vec3, coef: wp.array[float], rho: float, beta: float) -> wp.spatial_vector:
    """MuJoCo's ellipsoid fluid law on one geom, geom axes: (torque, force) = ``hydro.ellipsoid_fluid_core``.

    A line-by-line port of that function (its docstring states the law): ``w``, ``v`` the angular
    (rad/s) and linear (m/s) velocity of the geom centre relative to the water, ``s`` its semi-axes
    (m), ``coef`` its ``geom_fluid`` row (12), ``rho`` (kg/m^3), ``beta`` (Pa s).
    """
    scale = coef[0]
    c_blunt = coef[1]
    c_slender = coef[2]
    c_ang = coef[3]
    c_kutta = coef[4]
    c_magnus = coef[5]
    pm = wp.vec3(rho * coef[6] * v[0], rho * coef[7] * v[1], rho * coef[8] * v[2])
    L = wp.vec3(rho * coef[9] * w[0], rho * coef[10] * w[1], rho * coef[11] * w[2])
    t = wp.cross(pm, v) + wp.cross(L, w)
    f = wp.cross(pm, w)
    volume = 4.0 / 3.0 * wp.pi * s[0] * s[1] * s[2]
    d_max = wp.max(wp.max(s[0], s[1]), s[2])
    d_min = wp.min(wp.min(s[0], s[1]), s[2])
    d_mid = s[0] + s[1] + s[2] - d_max - d_min
    a_max = wp.pi * d_max * d_mid
    q = wp.vec3(s[1] * s[2], s[2] * s[0], s[0] * s[1])
    denom = float(0.0)
    num = float(0.0)
    for i in range(3):
        q2 = q[i] * q[i]
        denom += q2 * q2 * v[i] * v[i]
        num += q2 * v[i] * v[i]
    speed = wp.length(v)
    a_proj = float(0.0)
    if num > 0.0:
        a_proj = wp.pi * wp.sqrt(denom / num)
    f_magnus = wp.cross(w, v) * (c_magnus * rho * volume)
    f_kutta = wp.vec3(0.0)
    if c_kutta != 0.0 and speed * denom > 0.0:
        n = wp.vec3(q[0] * q[0] * v[0], q[1] * q[1] * v[1], q[2] * q[2] * v[2])
        circ = wp.cross(n, v) * (c_kutta * rho * num / (speed * denom) * a_proj)
        f_kutta = wp.cross(circ, v)
    d_eq = 2.0 / 3.0 * (s[0] + s[1] + s[2])
    i_max = 8.0 / 15.0 * wp.pi * d_mid * wp.pow(d_max, 4.0)
    i0 = 8.0 / 15.0 * wp.pi * s[0] * wp.pow(wp.max(s[1], s[2]), 4.0)
    i1 = 8.0 / 15.0 * wp.pi * s[1] * wp.pow(wp.max(s[2], s[0]), 4.0)
    i2 = 8.0 / 15.0 * wp.pi * s[2] * wp.pow(wp.max(s[0], s[1]), 4.0)
    mom = wp.vec3(w[0] * (c_ang * i0 + c_slender * (i_max - i0)), w[1] * (c_ang * i1 + c_slender * (i_max - i1)),
                  w[2] * (c_ang * i2 + c_slender * (i_max - i2)))
    drag_lin = beta * 3.0 * wp.pi * d_eq + rho * speed * (a_proj * c_blunt + c_slender * (a_max - a_proj))
    drag_ang = beta * wp.pi * d_eq * d_eq * d_eq + rho * wp.length(mom)
    return wp.spatial_vector((t - drag_ang * w) * scale, (f + f_magnus + f_kutta - drag_lin * v) * scale)


@wp.func
def _site_velocity(cvel: wp.spatial_vector, com: wp.vec3, point: wp.vec3) -> wp.vec3:
    """Linear velocity (m/s, world) of a point moving with a body: mj_objectVelocity's shift of cvel."""
    return wp.spatial_bottom(cvel) + wp.cross(wp.spatial_top(cvel), point - com)


@wp.kernel
def _fin_jacobian(
    body_parentid: wp.array[int],
    body_rootid: wp.array[int],
    dof_bodyid: wp.array[int],
    body_isdofancestor: wp.array2d[int],
    subtree_com: wp.array2d[wp.vec3],
    cdof: wp.array2d[wp.spatial_vector],
    site_xpos: wp.array2d[wp.vec3],
    site_xmat: wp.array2d[wp.mat33],
    fin_body: int,
    fin_centre: int,
    fin_te: int,
    a_centre: wp.array2d[float],
    a_te: wp.array2d[float],
):
    """a = J_site^T n for the fin centre and trailing edge (rows of the effective-mass quadratic form)."""
    worldid, dofid = wp.tid()
    R = site_xmat[worldid, fin_centre]
    n = wp.vec3(R[0, 1], R[1, 1], R[2, 1])
    jc, _ = jac_dof(body_parentid, body_rootid, dof_bodyid, body_isdofancestor, subtree_com, cdof,
                    site_xpos[worldid, fin_centre], fin_body, dofid, worldid)
    jt, _ = jac_dof(body_parentid, body_rootid, dof_bodyid, body_isdofancestor, subtree_com, cdof,
                    site_xpos[worldid, fin_te], fin_body, dofid, worldid)
    a_centre[worldid, dofid] = wp.dot(n, jc)
    a_te[worldid, dofid] = wp.dot(n, jt)


@wp.kernel
def _apply_forces(
    nv: int,
    nbuoy: int,
    body_rootid: wp.array[int],
    body_isdofancestor: wp.array2d[int],
    subtree_com: wp.array2d[wp.vec3],
    cdof: wp.array2d[wp.spatial_vector],
    cvel: wp.array2d[wp.spatial_vector],
    site_xpos: wp.array2d[wp.vec3],
    site_xmat: wp.array2d[wp.mat33],
    geom_xpos: wp.array2d[wp.vec3],
    xmat: wp.array2d[wp.mat33],
    geom_xmat: wp.array2d[wp.mat33],
    fin_body: int,
    fin_centre: int,
    fin_te: int,
    head: int,
    nfluid: int,
    fluid_geom: wp.array[int],
    fluid_body: wp.array[int],
    fluid_semi: wp.array[wp.vec3],
    fluid_coef: wp.array2d[float],
    fluid_rho: wp.array[float],
    fluid_beta: wp.array[float],
    wind: wp.array[wp.vec3],
    buoy_geom: wp.array[int],
    buoy_body: wp.array[int],
    buoyancy: wp.array2d[float],
    fixed_inflow: wp.array[int],
    fprm: wp.array2d[float],
    a_centre: wp.array2d[float],
    a_te: wp.array2d[float],
    x_centre: wp.array2d[float],
    x_te: wp.array2d[float],
    qfrc_passive: wp.array2d[float],
    readout: wp.array2d[float],
):
    """The hull's fluid forces, buoyancy and fin forces of one world added to its qfrc_passive (J^T F, as
    mj_applyFT). The fluid loop is ``hydro.Hydro.apply``'s (``nfluid`` = 0 with MuJoCo Warp's fluid step)."""
    worldid = wp.tid()
    for k in range(nfluid):
        g = fluid_geom[k]
        b = fluid_body[k]
        Rg = geom_xmat[worldid, g]
        gp = geom_xpos[worldid, g]
        gcom = subtree_com[worldid, body_rootid[b]]
        cv = cvel[worldid, b]
        RT = wp.transpose(Rg)
        tf = ellipsoid_fluid(RT @ wp.spatial_top(cv), RT @ (_site_velocity(cv, gcom, gp) - wind[worldid]), fluid_semi[k],
                             fluid_coef[k], fluid_rho[worldid], fluid_beta[worldid])
        torque = Rg @ wp.spatial_top(tf)
        force = Rg @ wp.spatial_bottom(tf)
        for j in range(nv):
            if body_isdofancestor[b, j] != 0:
                cd = cdof[worldid, j]
                ang = wp.spatial_top(cd)
                qfrc_passive[worldid, j] += wp.dot(wp.spatial_bottom(cd) + wp.cross(ang, gp - gcom), force) + wp.dot(ang, torque)
    # effective masses 1 / (a^T M^-1 a) (kg)
    qc = float(0.0)
    qt = float(0.0)
    for j in range(nv):
        qc += a_centre[worldid, j] * x_centre[worldid, j]
        qt += a_te[worldid, j] * x_te[worldid, j]
    m_c = 1.0 / wp.max(qc, 1.0e-12)
    m_te = 1.0 / wp.max(qt, 1.0e-12)
    R = site_xmat[worldid, fin_centre]
    tau = wp.vec3(R[0, 0], R[1, 0], R[2, 0])
    n = wp.vec3(R[0, 1], R[1, 1], R[2, 1])
    H = xmat[worldid, head]
    head_x = wp.vec3(H[0, 0], H[1, 0], H[2, 0])
    pc = site_xpos[worldid, fin_centre]
    pt = site_xpos[worldid, fin_te]
    com = subtree_com[worldid, body_rootid[fin_body]]
    fin_cvel = cvel[worldid, fin_body]
    v_c = _site_velocity(fin_cvel, com, pc)
    v_t = _site_velocity(fin_cvel, com, pt)
    p = fprm[worldid]
    f_c, f_t, info = fin_forces(tau, n, head_x, v_c, v_t, fixed_inflow[worldid], p[0], p[1], p[2], p[3], p[4], p[5],
                                p[6], m_c, m_te)
    # read-out, layout of hydro.fin_forces_core's ``out``
    for i in range(3):
        readout[worldid, i] = f_c[i]
        readout[worldid, 3 + i] = f_t[i]
    for i in range(5):
        readout[worldid, 6 + i] = info[i]
    readout[worldid, NOUT] += 1.0
    if info[4] > 1.0:
        readout[worldid, NOUT + 1] += 1.0
    # one wrench at the fin centre: lift + reactive, plus the reactive force's moment arm
    f_fin = f_c + f_t
    t_fin = wp.cross(pt - pc, f_t)
    for j in range(nv):
        acc = float(0.0)
        cd = cdof[worldid, j]
        ang = wp.spatial_top(cd)
        lin = wp.spatial_bottom(cd)
        for k in range(nbuoy):
            b = buoy_body[k]
            if body_isdofancestor[b, j] != 0:
                off = geom_xpos[worldid, buoy_geom[k]] - subtree_com[worldid, body_rootid[b]]
                acc += (lin[2] + wp.cross(ang, off)[2]) * buoyancy[worldid, k]
        if body_isdofancestor[fin_body, j] != 0:
            jacp = lin + wp.cross(ang, pc - com)
            acc += wp.dot(jacp, f_fin) + wp.dot(ang, t_fin)
        qfrc_passive[worldid, j] += acc


# fprm columns (float32): U_m, rho, span, half-chord, lift scale, reactive scale, dt
_FPRM = ("inflow_speed", "rho", "span", "half_chord", "lift_scale", "reactive_scale", "dt")


class WarpHydro:
    """The passive callback of a MuJoCo Warp batch: added mass, buoyancy and fin forces for ``nworld`` fish.

    Install with ``mjw_model.callback.passive = WarpHydro(...)`` (done by
    :func:`robofish_mj.warp.batch.put_fish`). It adds to ``qfrc_passive``
    (never overwrites) and acts only on the model it was built for: a
    per-model callback, unlike C MuJoCo's process-global ``mjcb_passive``.

    Args:
        mjmodels: the distinct compiled robofish MjModels of the batch (same structure; ids by name).
        params: their FishParams (per-world fluid, fin and added-mass parameters).
        world_of: for each world, the index of its model in ``mjmodels`` (length nworld).
        device: Warp device of the batch.

    Raises:
        ValueError: as ``hydro.Hydro`` (e.g. added mass on a model with 'simple' dofs).

    Attributes:
        readout: (nworld, NREADOUT) float32 Warp array, the layout of ``hydro.Hydro.last``:
            the fin read-out of the latest evaluation per world (``hydro.fin_forces_core``'s
            ``out``), then the number of evaluations and of those in which the stability
            limiter capped a force (zeroed by :meth:`reset_limiter_count`).
    """

    def __init__(self, mjmodels, params, world_of, *, device=None):
        from .. import hydro

        # hydro's own set-up per distinct fish (buoyancy rho V g, fin parameters, added-mass
        # tables and Kirchhoff flags, its checks), so both paths start from the same numbers
        hs = [hydro.Hydro(m, p) for m, p in zip(mjmodels, params)]
        per_world = [hs[k] for k in world_of]
        h0, mjmodel = hs[0], mjmodels[0]
        ids = h0.ids
        nworld = self.nworld = len(world_of)
        self.nv = mjmodel.nv
        self.fin_body, self.fin_centre, self.fin_te, self.head = ids.fin_body, ids.fin_centre, ids.fin_te, ids.head
        nb = len(h0.geoms)
        if nb > MAX_BUOY:
            raise ValueError(f"model has {nb} buoyant geoms; at most {MAX_BUOY} supported")
        self.nbuoy = nb
        self.added_mass = any(h.am_on for h in hs)
        # the hull's fluid forces (fluid.hull_forces): from this callback, or MuJoCo Warp's fluid step
        sources = {h.hull_forces for h in hs}
        if len(sources) > 1:
            raise ValueError("all fish of a Warp batch need the same fluid.hull_forces ('callback' or 'mujoco')")
        self.hull_forces = sources.pop()
        self.nfluid = len(h0.fluid_geoms)
        m_row = np.zeros(mjmodel.nC, dtype=np.int32)  # row of each nonzero of the CSR mass matrix
        for i in range(mjmodel.nv):
            m_row[mjmodel.M_rowadr[i]:mjmodel.M_rowadr[i] + mjmodel.M_rownnz[i]] = i
        buoy = np.array([h.buoyancy for h in per_world], dtype=np.float32)
        fprm = np.array([list(h.fin_args[1:]) + [h.dt] for h in per_world], dtype=np.float32)
        fixed = np.array([int(h.fin_args[0]) for h in per_world], dtype=np.int32)
        kirchhoff = np.asarray(h0.am_kirchhoff, dtype=np.int32)
        am_mass = np.array([h.am_mass for h in per_world], dtype=np.float32)
        am_inertia = np.array([h.am_inertia for h in per_world], dtype=np.float32)
        with wp.ScopedDevice(device):
            self.buoy_geom = wp.array(np.asarray(h0.geoms, dtype=np.int32), dtype=int)
            self.buoy_body = wp.array(np.asarray(h0.bodies, dtype=np.int32), dtype=int)
            self.buoyancy = wp.array(buoy, dtype=float)
            self.fprm = wp.array(fprm, dtype=float)
            self.fixed = wp.array(fixed, dtype=int)
            self.readout = wp.zeros((nworld, NREADOUT), dtype=float)
            self.kirchhoff = wp.array(kirchhoff, dtype=int)
            self.m_row = wp.array(m_row, dtype=int)
            self.am_mass = wp.array(am_mass, dtype=wp.vec3)
            self.am_inertia = wp.array(am_inertia, dtype=wp.vec3)
            self._a_c = wp.zeros((nworld, self.nv), dtype=float)
            self._a_t = wp.zeros((nworld, self.nv), dtype=float)
            self._x_c = wp.zeros((nworld, self.nv), dtype=float)
            self._x_t = wp.zeros((nworld, self.nv), dtype=float)
            self.fluid_geom = wp.array(np.asarray(h0.fluid_geoms, dtype=np.int32), dtype=int)
            self.fluid_body = wp.array(np.asarray(h0.fluid_bodies, dtype=np.int32), dtype=int)
            self.fluid_semi = wp.array(np.asarray(h0.fluid_semi, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3)
            self.fluid_coef = wp.array(np.asarray(h0.fluid_coef, dtype=np.float32).reshape(-1, 12), dtype=float)
            self.fluid_rho = wp.array(np.array([h.fluid_rho for h in per_world], dtype=np.float32), dtype=float)
            self.fluid_beta = wp.array(np.array([h.fluid_beta for h in per_world], dtype=np.float32), dtype=float)
            self.wind = wp.array(np.array([h.wind for h in per_world], dtype=np.float32).reshape(-1, 3), dtype=wp.vec3)

    def reset_limiter_count(self) -> None:
        """Start counting the limiter's activity afresh (``hydro.Hydro.reset_limiter_count``)."""
        self.readout.zero_()

    def limiter_active_fraction(self) -> np.ndarray:
        """Per world, the fraction of evaluations since :meth:`reset_limiter_count` in which the
        fin-force limiter capped a force (``hydro.Hydro.limiter_active_fraction``; NaN before any), (nworld,)."""
        r = self.readout.numpy().astype(np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(r[:, NOUT] > 0, r[:, NOUT + 1] / r[:, NOUT], np.nan)

    def __call__(self, m, d) -> None:
        """Add the forces to ``d.qfrc_passive`` (MuJoCo Warp's ``callback.passive(m, d)``)."""
        if d.nworld != self.nworld:
            raise ValueError(f"this WarpHydro was built for {self.nworld} worlds; the Data has {d.nworld}")
        if self.added_mass:
            wp.launch(
                _added_mass,
                dim=d.nworld,
                inputs=[m.nv, self.nbuoy, m.body_parentid, m.body_rootid, m.jnt_type, m.jnt_dofadr, m.dof_bodyid,
                        m.dof_jntid, m.body_isdofancestor, m.M_colind, self.m_row, d.subtree_com, d.cdof, d.cvel,
                        d.cdof_dot, d.geom_xpos, d.xmat, d.qvel, self.buoy_geom, self.buoy_body, self.kirchhoff,
                        self.am_mass, self.am_inertia],
                outputs=[d.M, d.qfrc_passive],
            )
        wp.launch(
            _fin_jacobian,
            dim=(d.nworld, m.nv),
            inputs=[m.body_parentid, m.body_rootid, m.dof_bodyid, m.body_isdofancestor, d.subtree_com, d.cdof,
                    d.site_xpos, d.site_xmat, self.fin_body, self.fin_centre, self.fin_te],
            outputs=[self._a_c, self._a_t],
        )
        # MuJoCo Warp factors M inside its acceleration stage (where M + M_A then enters the
        # smooth acceleration and the implicit integrator): factor it here too, so that M^-1
        # is the current one's (as mj_factorM + mj_solveM in hydro's callback).
        smooth.factor_m(m, d)
        smooth.solve_m(m, d, self._x_c, self._a_c)
        smooth.solve_m(m, d, self._x_t, self._a_t)
        wp.launch(
            _apply_forces,
            dim=d.nworld,
            inputs=[m.nv, self.nbuoy, m.body_rootid, m.body_isdofancestor, d.subtree_com, d.cdof, d.cvel, d.site_xpos,
                    d.site_xmat, d.geom_xpos, d.xmat, d.geom_xmat, self.fin_body, self.fin_centre, self.fin_te,
                    self.head, self.nfluid, self.fluid_geom, self.fluid_body,
                    self.fluid_semi, self.fluid_coef, self.fluid_rho, self.fluid_beta, self.wind, self.buoy_geom, self.buoy_body, self.buoyancy, self.fixed, self.fprm, self._a_c, self._a_t,
                    self._x_c, self._x_t],
            outputs=[d.qfrc_passive, self.readout],
        )


@wp.kernel
def _eval_fin_forces(
    vecs: wp.array2d[wp.vec3],
    fixed: wp.array[int],
    prm: wp.array2d[float],
    out: wp.array2d[float],
):
    i = wp.tid()
    p = prm[i]
    f_c, f_t, info = fin_forces(vecs[i, 0], vecs[i, 1], vecs[i, 2], vecs[i, 3], vecs[i, 4], fixed[i],
                                p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8])
    for k in range(3):
        out[i, k] = f_c[k]
        out[i, 3 + k] = f_t[k]
    for k in range(5):
        out[i, 6 + k] = info[k]


def evaluate_fin_forces(tau, n, head_x, v_centre, v_te, fixed_inflow, prm, *, device=None) -> np.ndarray:
    """:func:`fin_forces` on arrays (one thread per row), for checks against ``hydro.fin_forces_core``.

    Args:
        tau, n, head_x, v_centre, v_te: (k, 3) arrays, world axes (see :func:`fin_forces`).
        fixed_inflow: (k,) bools.
        prm: (k, 9): inflow_speed (m/s), rho (kg/m^3), span (m), half_chord (m), lift_scale,
            reactive_scale, dt (s), m_eff_centre (kg), m_eff_te (kg).

    Returns:
        (k, NOUT) float64, the layout of ``hydro.fin_forces_core``'s ``out``: [0:3] fin-centre
        force (N), [3:6] trailing-edge force (N), [6] thrust (N), [7] F_J (N), [8] U (m/s), [9] alpha
        (rad), [10] the limiter's ratio c dt / m_eff (> 1: a force was capped).
    """
    k = len(prm)
    vecs = np.stack([np.asarray(v, dtype=np.float32) for v in (tau, n, head_x, v_centre, v_te)], axis=1)
    with wp.ScopedDevice(device):
        out = wp.zeros((k, NOUT), dtype=float)
        wp.launch(
            _eval_fin_forces,
            dim=k,
            inputs=[wp.array(vecs, dtype=wp.vec3), wp.array(np.asarray(fixed_inflow, dtype=np.int32), dtype=int),
                    wp.array(np.asarray(prm, dtype=np.float32), dtype=float)],
            outputs=[out],
        )
        return out.numpy().astype(np.float64)


@wp.kernel
def _eval_ellipsoid_fluid(
    lvel: wp.array2d[wp.vec3],
    semi: wp.array[wp.vec3],
    coef: wp.array2d[float],
    prm: wp.array2d[float],
    out: wp.array[wp.spatial_vector],
):
    i = wp.tid()
    out[i] = ellipsoid_fluid(lvel[i, 0], lvel[i, 1], semi[i], coef[i], prm[i, 0], prm[i, 1])


def evaluate_ellipsoid_fluid(lvel, semi, coef, rho, beta, *, device=None) -> np.ndarray:
    """:func:`ellipsoid_fluid` on arrays (one thread per row), for checks against ``hydro.ellipsoid_fluid_core``.

    Args:
        lvel: (k, 6) [w; v] in geom axes (rad/s, m/s); semi: (k, 3) semi-axes (m); coef: (k, 12)
            ``geom_fluid`` rows; rho, beta: (k,) density (kg/m^3) and viscosity (Pa s).

    Returns:
        (k, 6) float64 [torque; force] in geom axes (N m, N).
    """
    lvel = np.asarray(lvel, dtype=np.float32).reshape(-1, 2, 3)
    k = len(lvel)
    with wp.ScopedDevice(device):
        out = wp.zeros(k, dtype=wp.spatial_vector)
        wp.launch(
            _eval_ellipsoid_fluid,
            dim=k,
            inputs=[wp.array(lvel, dtype=wp.vec3), wp.array(np.asarray(semi, dtype=np.float32), dtype=wp.vec3),
                    wp.array(np.asarray(coef, dtype=np.float32), dtype=float),
                    wp.array(np.stack([rho, beta], axis=1).astype(np.float32), dtype=float)],
            outputs=[out],
        )
        return out.numpy().astype(np.float64)
