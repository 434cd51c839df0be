"""The scalar cores of the hydrodynamic force laws, the libmujoco handle the callbacks call, mjData's offsets.

Shared by the two passive callbacks: the Python one (:class:`robofish_mj.hydro.Hydro`) runs these
functions as they are, the native one (:mod:`robofish_mj.native.hydro_kernel`) compiles the same source with
numba, so each force law has one implementation (ARCHITECTURE rule 12). Plain float arithmetic
(math + indexing only); the array-level laws and the frames are in :mod:`robofish_mj.hydro`.
No mujoco import at module level.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np

__all__ = [
    "LAST_SIZE",
    "fin_forces_core",
    "added_mass_core",
    "added_mass_scratch_size",
    "add_lower_csr",
    "add_wrench_core",
    "add_local_wrench_core",
    "wrench_to_qfrc_core",
    "normal_jacobian_core",
    "ellipsoid_fluid_core",
    "fin_normal_force_core",
    "lighthill_coefficients",
    "mujoco_library",
    "DATA_FIELDS",
    "data_field_offsets",
]

LAST_SIZE = 13  # length of Hydro.last: fin_forces_core's 11-entry read-out, evaluations, evaluations the limiter capped
_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def fin_forces_core(
    fin_xmat,
    head_xmat,
    v_centre,
    v_te,
    out,
    fixed_inflow,
    inflow_speed,
    rho,
    span,
    half_chord,
    lift_scale,
    reactive_scale,
    dt=0.0,
    m_eff_centre=1.0,
    m_eff_te=1.0,
):
    """The caudal-fin forces the MuJoCo callback applies, in world axes.

    Lift F_J (Eq. 3, sin a |cos a|) acts at the fin centre along the plate
    normal n, from the relative water velocity w there: w = -v_centre
    (``fixed_inflow`` False, mode "relative") or w = -U_m x_head - (v_centre.n) n
    (mode "fixed", the paper's constant U_m, docs/decisions.md, "Fin inflow"). The fin's inertial
    (added-mass) force of Eq. (2) is applied in Lighthill's elongated-body form
    at the trailing edge (docs/model.md, "Caudal-fin force in MuJoCo"): an explicit lagged d/dt(U sin a) with
    m_a ~ 40x the fin mass is unstable (docs/decisions.md, "Fin force models tried"), and the
    implicit mass-matrix form gives no mean thrust by itself; the reactive force is the same
    added-mass physics, explicit in velocities, and stable.

    Args:
        fin_xmat: fin site orientation, row-major 3x3 (9,): column 0 = chord
            direction pointing headward (tau_h), column 1 = plate normal n.
        head_xmat: head orientation (9,), column 0 forward, column 1 port.
        v_centre: fin-centre velocity, world (m/s), (3,).
        v_te: trailing-edge velocity, world (m/s), (3,).
        dt: time step (s); 0 turns the stability limiter off.
        m_eff_centre, m_eff_te: effective mass of the model at the fin centre and
            trailing edge along n (kg), 1 / (a^T M^-1 a) with a = J^T n.
        out: (11,) written in place: [0:3] force at the fin centre (lift),
            [3:6] force at the trailing edge (reactive), [6] thrust along the
            head's x (N), [7] lift F_J (N), [8] U (m/s), [9] alpha (rad),
            [10] the limiter's ratio c dt / m_eff (> 1: a force was capped).
    """
    tx, ty, tz = fin_xmat[0], fin_xmat[3], fin_xmat[6]
    nx, ny, nz = fin_xmat[1], fin_xmat[4], fin_xmat[7]
    hx, hy, hz = head_xmat[0], head_xmat[3], head_xmat[6]
    if fixed_inflow:
        # The paper's w = [U_m, -u_f] in the head's axes (docs/model.md, "Fin hydrodynamics"), with
        # the fin's sideways velocity u_f taken along the plate normal n (= the head's y axis to
        # first order in the fin angle): along y_head literally, the lift feeds energy in once the
        # tail bends far from the head axis (it diverged under the raw-torque drive with a turning
        # bias).
        lat = v_centre[0] * nx + v_centre[1] * ny + v_centre[2] * nz
        wx = -inflow_speed * hx - lat * nx
        wy = -inflow_speed * hy - lat * ny
        wz = -inflow_speed * hz - lat * nz
    else:
        wx, wy, wz = -v_centre[0], -v_centre[1], -v_centre[2]
    wn = wx * nx + wy * ny + wz * nz
    wt = wx * tx + wy * ty + wz * tz
    U = math.hypot(wn, wt)
    alpha = math.atan2(wn, wt)
    _, F_J = fin_normal_force_core(U, 0.0, alpha, 0.0, rho, span, half_chord)
    # Stability limiter. Both fin forces damp the plate's normal velocity
    # (F_J = -c v_n with c = 2 pi rho L C |w.t|; the reactive normal term is
    # -m_v u_h w). On the fin's small inertia an explicit step diverges once
    # c dt / m_eff > 2 (violent servo motion, ~1 m/s at the fin). The damping
    # force is capped at what stops v_n within one step: factor 1 / max(1, c dt / m_eff).
    # It is exactly 1 in swimming (c dt / m_eff ~ 0.1-0.5), so the force law is unchanged there.
    c_lift = lift_scale * 2.0 * math.pi * rho * span * half_chord * abs(wt)
    ratio_lift = c_lift * dt / m_eff_centre
    F_J *= lift_scale / max(1.0, ratio_lift)
    out[0] = F_J * nx
    out[1] = F_J * ny
    out[2] = F_J * nz
    # Lighthill reactive force at the trailing edge (water at rest).
    m_v = reactive_scale * 0.25 * math.pi * rho * span * span
    w = v_te[0] * nx + v_te[1] * ny + v_te[2] * nz
    u_h = v_te[0] * tx + v_te[1] * ty + v_te[2] * tz
    c_t, c_n = lighthill_coefficients(w, u_h, m_v)
    ratio_te = m_v * u_h * dt / m_eff_te
    c_n /= max(1.0, ratio_te)  # stability limiter, as for F_J
    out[3] = c_t * tx + c_n * nx
    out[4] = c_t * ty + c_n * ny
    out[5] = c_t * tz + c_n * nz
    out[6] = (out[0] + out[3]) * hx + (out[1] + out[4]) * hy + (out[2] + out[5]) * hz
    out[7] = F_J
    out[8] = U
    out[9] = alpha
    out[10] = max(ratio_lift, ratio_te)


def added_mass_scratch_size(nbody):
    """Length of :func:`added_mass_core`'s ``scratch`` for a model of ``nbody`` bodies (the world included)."""
    return 42 * nbody + 72


def added_mass_core(cdof, cdof_dot, cvel, subtree_com, xmat, points, qvel, body_parentid, body_rootid, body_dofadr,
                    body_dofnum, dof_bodyid, dof_parentid, point_rows, bodies, mass, inertia, kirchhoff, ngeom, scratch,
                    W, A):
    """The added mass of ``ngeom`` geoms in the equations of motion: adds to the mass matrix A and to the bodies'
    spatial forces W (:func:`wrench_to_qfrc_core` maps those to generalised forces).

    The fluid's reaction on a body with added mass M_A and inertia I_A (body axes, at a point p) is
    Kirchhoff's (Lamb 1932, §124; Fossen's Eq. 17 form):

        F = -M_A dv/dt - w x (M_A v),   T = -I_A dw/dt - v x (M_A v) - w x (I_A w),

    with v, w the body-frame velocity of p through still water and d/dt taken in the body frame:
    dv/dt = R^T (J_p qacc + dJ_p qvel) - w x v, dw/dt = R^T (J_r qacc + dJ_r qvel). The qacc terms are
    implicit: sum_k J_p^T R M_A R^T J_p + J_r^T R I_A R^T J_r is added to A, so the solver gets
    (M + A) qacc and no step lags. Everything else is explicit in velocities and goes into W.
    ``kirchhoff[k]`` 0 leaves out the velocity-product terms w x (M_A v), v x (M_A v), w x (I_A w),
    for geoms whose velocity products MuJoCo's ellipsoid model already gives.

    Computed on MuJoCo's kinematic tree instead of with one Jacobian per geom (Featherstone 2008,
    §6.2, the composite-rigid-body algorithm that builds M itself): each geom's added mass becomes a
    6x6 spatial inertia S_k about its tree's centre of mass o (MuJoCo's com-based frame: world axes,
    [angular; linear]), and its explicit force a spatial force there (:func:`add_local_wrench_core`); the
    inertias are summed over subtrees (C), then A[i, j] = cdof_j . (C_body(i) cdof_i) for j = i and its
    ancestor dofs.
    The point's velocity and its acceleration at qacc = 0 come from MuJoCo's cvel and cdof_dot:
    v_p = v_o + w x r and a_p = a_o + dw x r + w x v_p, r = p - o, with (dw, a_o) = sum of
    cdof_dot qvel over the body's ancestor dofs (the same as mj_jac / mj_jacDot, to round-off).

    Args:
        cdof, cdof_dot: mjData's (nv, 6); cvel: (nbody, 6); subtree_com: (nbody, 3); xmat: (nbody, 9) row-major
            body orientations (columns = body axes in world); points: (n, 3) positions (m), e.g. mjData.geom_xpos.
        qvel: generalised velocities (nv,).
        body_parentid, body_rootid, body_dofadr, body_dofnum, dof_bodyid, dof_parentid: mjModel's tree.
        point_rows, bodies: per added-mass geom, the row of ``points`` that is its p (its centre) and the body
            it moves with, whose axes hold M_A, I_A.
        mass, inertia: (>= ngeom, 3) M_A (kg) and I_A (kg m^2) diagonals in body axes.
        kirchhoff: (>= ngeom,) 1 = add the velocity-product terms too.
        ngeom: how many of the rows above to use.
        scratch: (>= added_mass_scratch_size(nbody),) float64 work space, overwritten.
        W: (nbody, 6) spatial forces (N m, N) about each body's tree's centre of mass, added to in place.
        A: (nv, nv) dense mass-matrix increment, added to in place (lower triangle only).
    """
    nbody = cvel.shape[0]
    nv = qvel.shape[0]
    acc = scratch[0:6 * nbody].reshape(nbody, 6)  # bias spatial acceleration of each body (qacc = 0)
    C = scratch[6 * nbody:42 * nbody].reshape(nbody, 6, 6)  # spatial inertia about o, summed over the subtree
    Mw = scratch[42 * nbody:42 * nbody + 9].reshape(3, 3)  # M_w, I_w, [r]x, Q = [r]x M_w of one geom; C cdof_i
    Iw = scratch[42 * nbody + 9:42 * nbody + 18].reshape(3, 3)
    X = scratch[42 * nbody + 18:42 * nbody + 27].reshape(3, 3)
    Q = scratch[42 * nbody + 27:42 * nbody + 36].reshape(3, 3)
    Ci = scratch[42 * nbody + 36:42 * nbody + 42]
    V = scratch[42 * nbody + 42:42 * nbody + 66].reshape(8, 3)  # one geom's velocities, world then body axes
    TF = scratch[42 * nbody + 66:42 * nbody + 72]  # one geom's explicit torque and force, body axes
    for i in range(42 * nbody):
        scratch[i] = 0.0
    for b in range(1, nbody):  # bodies come after their parents
        pb = body_parentid[b]
        for c in range(6):
            acc[b, c] = acc[pb, c]
        for j in range(body_dofadr[b], body_dofadr[b] + body_dofnum[b]):
            q = qvel[j]
            for c in range(6):
                acc[b, c] += cdof_dot[j, c] * q
    for k in range(ngeom):
        b = bodies[k]
        g = point_rows[k]
        o = body_rootid[b]
        r0 = points[g, 0] - subtree_com[o, 0]
        r1 = points[g, 1] - subtree_com[o, 1]
        r2 = points[g, 2] - subtree_com[o, 2]
        w0, w1, w2 = cvel[b, 0], cvel[b, 1], cvel[b, 2]
        e0, e1, e2 = acc[b, 0], acc[b, 1], acc[b, 2]
        # world axes, rows of V: v_p = v_o + w x r, w, a_p = a_o + dw x r + w x v_p, dw
        V[0, 0] = cvel[b, 3] + w1 * r2 - w2 * r1
        V[0, 1] = cvel[b, 4] + w2 * r0 - w0 * r2
        V[0, 2] = cvel[b, 5] + w0 * r1 - w1 * r0
        V[2, 0] = acc[b, 3] + e1 * r2 - e2 * r1 + w1 * V[0, 2] - w2 * V[0, 1]
        V[2, 1] = acc[b, 4] + e2 * r0 - e0 * r2 + w2 * V[0, 0] - w0 * V[0, 2]
        V[2, 2] = acc[b, 5] + e0 * r1 - e1 * r0 + w0 * V[0, 1] - w1 * V[0, 0]
        for c in range(3):
            V[1, c] = cvel[b, c]
            V[3, c] = acc[b, c]
        R = xmat[b]  # R[r, c] = R[3 r + c]
        # body axes (R^T), rows 4-7: v, w (m/s, rad/s), ab = R^T dJ_p qvel (m/s^2), alb = R^T dJ_r qvel (rad/s^2)
        for c in range(3):
            for row in range(4):
                V[4 + row, c] = R[c] * V[row, 0] + R[3 + c] * V[row, 1] + R[6 + c] * V[row, 2]
        v0, v1, v2 = V[4, 0], V[4, 1], V[4, 2]
        wb0, wb1, wb2 = V[5, 0], V[5, 1], V[5, 2]
        ab0, ab1, ab2 = V[6, 0], V[6, 1], V[6, 2]
        al0, al1, al2 = V[7, 0], V[7, 1], V[7, 2]
        ma0, ma1, ma2 = mass[k, 0], mass[k, 1], mass[k, 2]
        ia0, ia1, ia2 = inertia[k, 0], inertia[k, 1], inertia[k, 2]
        # explicit part of -M_A dv/dt with dv/dt = R^T(J_p qacc + dJ_p qvel) - w x v, and of -I_A dw/dt
        TF[3] = -ma0 * (ab0 - (wb1 * v2 - wb2 * v1))
        TF[4] = -ma1 * (ab1 - (wb2 * v0 - wb0 * v2))
        TF[5] = -ma2 * (ab2 - (wb0 * v1 - wb1 * v0))
        TF[0] = -ia0 * al0
        TF[1] = -ia1 * al1
        TF[2] = -ia2 * al2
        if kirchhoff[k] != 0:
            p0, p1, p2 = ma0 * v0, ma1 * v1, ma2 * v2
            L0, L1, L2 = ia0 * wb0, ia1 * wb1, ia2 * wb2
            TF[3] -= wb1 * p2 - wb2 * p1
            TF[4] -= wb2 * p0 - wb0 * p2
            TF[5] -= wb0 * p1 - wb1 * p0
            TF[0] -= v1 * p2 - v2 * p1 + wb1 * L2 - wb2 * L1
            TF[1] -= v2 * p0 - v0 * p2 + wb2 * L0 - wb0 * L2
            TF[2] -= v0 * p1 - v1 * p0 + wb0 * L1 - wb1 * L0
        add_local_wrench_core(W, b, points[g], R, TF, subtree_com, body_rootid)
        # S_k about o: [[I_w - [r]x M_w [r]x, [r]x M_w], [-M_w [r]x, M_w]], M_w = R M_A R^T, I_w = R I_A R^T
        X[0, 0], X[0, 1], X[0, 2] = 0.0, -r2, r1  # [r]x
        X[1, 0], X[1, 1], X[1, 2] = r2, 0.0, -r0
        X[2, 0], X[2, 1], X[2, 2] = -r1, r0, 0.0
        for i in range(3):
            for j in range(3):
                Mw[i, j] = R[3 * i] * ma0 * R[3 * j] + R[3 * i + 1] * ma1 * R[3 * j + 1] + R[3 * i + 2] * ma2 * R[3 * j + 2]
                Iw[i, j] = R[3 * i] * ia0 * R[3 * j] + R[3 * i + 1] * ia1 * R[3 * j + 1] + R[3 * i + 2] * ia2 * R[3 * j + 2]
        for i in range(3):
            for j in range(3):
                Q[i, j] = X[i, 0] * Mw[0, j] + X[i, 1] * Mw[1, j] + X[i, 2] * Mw[2, j]
        for i in range(3):
            for j in range(3):
                C[b, i, j] += Iw[i, j] - (Q[i, 0] * X[0, j] + Q[i, 1] * X[1, j] + Q[i, 2] * X[2, j])
                C[b, i, 3 + j] += Q[i, j]
                C[b, 3 + i, j] += Q[j, i]
                C[b, 3 + i, 3 + j] += Mw[i, j]
    # sum over subtrees (children after parents: backwards), then CRBA's M[i, j] over i's ancestor dofs
    for b in range(nbody - 1, 0, -1):
        pb = body_parentid[b]
        for c in range(6):
            for e in range(6):
                C[pb, c, e] += C[b, c, e]
    for i in range(nv):
        b = dof_bodyid[i]
        for c in range(6):
            s = 0.0
            for e in range(6):
                s += C[b, c, e] * cdof[i, e]
            Ci[c] = s
        j = i
        while j >= 0:
            A[i, j] += (cdof[j, 0] * Ci[0] + cdof[j, 1] * Ci[1] + cdof[j, 2] * Ci[2] + cdof[j, 3] * Ci[3]
                        + cdof[j, 4] * Ci[4] + cdof[j, 5] * Ci[5])
            j = dof_parentid[j]


def add_wrench_core(W, body, point, f0, f1, f2, t0, t1, t2, subtree_com, body_rootid):
    """Add a force (f0, f1, f2) (N) applied at ``point`` (m) and a torque (t0, t1, t2) (N m), world axes, on
    ``body`` to W[body]: the spatial force [t + r x f; f] about the body's tree's centre of mass o, r = point - o
    (MuJoCo's com-based frame). :func:`wrench_to_qfrc_core` then gives what mj_applyFT would, J_p^T f + J_r^T t."""
    o = body_rootid[body]
    r0 = point[0] - subtree_com[o, 0]
    r1 = point[1] - subtree_com[o, 1]
    r2 = point[2] - subtree_com[o, 2]
    W[body, 0] += t0 + r1 * f2 - r2 * f1
    W[body, 1] += t1 + r2 * f0 - r0 * f2
    W[body, 2] += t2 + r0 * f1 - r1 * f0
    W[body, 3] += f0
    W[body, 4] += f1
    W[body, 5] += f2


def add_local_wrench_core(W, body, point, R, local, subtree_com, body_rootid):
    """:func:`add_wrench_core` of a torque and force given in a frame's axes: ``local`` (6,) = [torque; force]
    (N m, N), ``R`` (9,) row-major with the frame's axes as columns (mjData.xmat / geom_xmat rows), rotated to
    world axes (R local) and applied at ``point`` (m)."""
    add_wrench_core(W, body, point,
                    R[0] * local[3] + R[1] * local[4] + R[2] * local[5],
                    R[3] * local[3] + R[4] * local[4] + R[5] * local[5],
                    R[6] * local[3] + R[7] * local[4] + R[8] * local[5],
                    R[0] * local[0] + R[1] * local[1] + R[2] * local[2],
                    R[3] * local[0] + R[4] * local[1] + R[5] * local[2],
                    R[6] * local[0] + R[7] * local[1] + R[8] * local[2], subtree_com, body_rootid)


def normal_jacobian_core(cdof, subtree_com, body_rootid, body_parentid, body_dofadr, body_dofnum, dof_parentid, body,
                         point, n0, n1, n2, a):
    """a (nv,) = J_p^T n: how each dof moves ``point`` (m, world, fixed to ``body``) along the direction n, what
    mj_jac's translational Jacobian gives as n . J_p. From MuJoCo's cdof ([angular; linear] about the tree's centre
    of mass o): column j is n . (v_j + w_j x r) = n . v_j + w_j . (r x n), r = point - o, over the body's dof chain."""
    for j in range(a.shape[0]):
        a[j] = 0.0
    o = body_rootid[body]
    r0 = point[0] - subtree_com[o, 0]
    r1 = point[1] - subtree_com[o, 1]
    r2 = point[2] - subtree_com[o, 2]
    c0 = r1 * n2 - r2 * n1  # r x n
    c1 = r2 * n0 - r0 * n2
    c2 = r0 * n1 - r1 * n0
    b = body
    while b > 0 and body_dofnum[b] == 0:  # the nearest body of the chain with dofs
        b = body_parentid[b]
    j = body_dofadr[b] + body_dofnum[b] - 1 if b > 0 else -1
    while j >= 0:
        a[j] = (cdof[j, 3] * n0 + cdof[j, 4] * n1 + cdof[j, 5] * n2
                + cdof[j, 0] * c0 + cdof[j, 1] * c1 + cdof[j, 2] * c2)
        j = dof_parentid[j]


def wrench_to_qfrc_core(W, cdof, body_parentid, dof_bodyid, qfrc):
    """Add the generalised force of the bodies' spatial forces W (nbody, 6) to qfrc (nv,): W is summed over
    subtrees in place (children after parents, so backwards), then qfrc[i] += cdof_i . W[body of dof i]
    (Featherstone 2008, §5.3: a joint carries the force of everything outboard of it)."""
    for b in range(W.shape[0] - 1, 0, -1):
        pb = body_parentid[b]
        for c in range(6):
            W[pb, c] += W[b, c]
    for i in range(qfrc.shape[0]):
        b = dof_bodyid[i]
        qfrc[i] += (cdof[i, 0] * W[b, 0] + cdof[i, 1] * W[b, 1] + cdof[i, 2] * W[b, 2] + cdof[i, 3] * W[b, 3]
                    + cdof[i, 4] * W[b, 4] + cdof[i, 5] * W[b, 5])


MINVAL = 1e-15  # MuJoCo's mjMINVAL (kg): bodies lighter than this get no fluid forces


def ellipsoid_fluid_core(lvel, semi, coef, rho, beta, out):
    """MuJoCo's ellipsoid fluid model on one geom: its local force and torque, added to ``out``.

    The law of MuJoCo's ``fluidshape="ellipsoid"`` (MuJoCo documentation, Computation, "Fluid
    forces", Ellipsoid model; docs/model.md, "Hull fluid forces in the callback"), term for term, so
    the native passive kernel can compute the hull's fluid forces explicitly instead of MuJoCo
    (whose implicit integrators then also differentiate them). With v the linear and w the angular
    velocity of the geom centre through the water, in the geom's axes, and s its semi-axes:

    * added-mass velocity terms (the qacc part is in :func:`added_mass_core`): with p = rho m_V v and
      L = rho I_V w, force p x w, torque p x v + L x w;
    * Magnus lift C_M rho V (w x v), V = 4/3 pi s0 s1 s2;
    * Kutta lift (Gamma x v), Gamma = C_K rho cos(alpha) A_proj (n x v), n_i = (s_j s_k)^2 v_i;
    * drag -(beta 3 pi D + rho |v| (C_b A_proj + C_s (A_max - A_proj))) v, D = 2/3 (s0 + s1 + s2),
      A_proj the ellipsoid's area projected along v, A_max = pi d_max d_mid;
    * angular drag -(beta pi D^3 + rho |m|) w, m_i = w_i (C_a I_i + C_s (I_max - I_i)),
      I_i = 8/15 pi s_i max(s_j, s_k)^4, I_max = 8/15 pi d_mid d_max^4.

    Args:
        lvel: (6,) [w; v] of the geom centre relative to the water, geom axes (rad/s, m/s).
        semi: (3,) semi-axes s (m).
        coef: (12,) the geom's ``mjModel.geom_fluid`` row: interaction flag, C_b, C_s, C_a, C_K,
            C_M (-), m_V (3, m^3), I_V (3, m^5).
        rho: fluid density (kg/m^3).
        beta: dynamic viscosity (Pa s).
        out: (6,) [torque; force] in geom axes (N m, N), added to in place.
    """
    w0, w1, w2 = lvel[0], lvel[1], lvel[2]
    v0, v1, v2 = lvel[3], lvel[4], lvel[5]
    s0, s1, s2 = semi[0], semi[1], semi[2]
    scale = coef[0]
    c_blunt, c_slender, c_ang, c_kutta, c_magnus = coef[1], coef[2], coef[3], coef[4], coef[5]
    # added-mass velocity products
    p0, p1, p2 = rho * coef[6] * v0, rho * coef[7] * v1, rho * coef[8] * v2
    L0, L1, L2 = rho * coef[9] * w0, rho * coef[10] * w1, rho * coef[11] * w2
    t0 = (p1 * v2 - p2 * v1) + (L1 * w2 - L2 * w1)
    t1 = (p2 * v0 - p0 * v2) + (L2 * w0 - L0 * w2)
    t2 = (p0 * v1 - p1 * v0) + (L0 * w1 - L1 * w0)
    f0 = p1 * w2 - p2 * w1
    f1 = p2 * w0 - p0 * w2
    f2 = p0 * w1 - p1 * w0
    # geometry
    volume = 4.0 / 3.0 * math.pi * s0 * s1 * s2
    d_max = max(max(s0, s1), s2)
    d_min = min(min(s0, s1), s2)
    d_mid = s0 + s1 + s2 - d_max - d_min
    a_max = math.pi * d_max * d_mid
    q0, q1, q2 = s1 * s2, s2 * s0, s0 * s1  # (s_j s_k) per axis
    denom = q0 ** 4 * v0 * v0 + q1 ** 4 * v1 * v1 + q2 ** 4 * v2 * v2
    num = (q0 * v0) ** 2 + (q1 * v1) ** 2 + (q2 * v2) ** 2
    speed = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    # at rest both ratios are 0/0; every term they enter is then zero whatever they are
    a_proj = math.pi * math.sqrt(denom / num) if num > 0.0 else 0.0
    # Magnus lift
    cm = c_magnus * rho * volume
    fm0 = cm * (w1 * v2 - w2 * v1)
    fm1 = cm * (w2 * v0 - w0 * v2)
    fm2 = cm * (w0 * v1 - w1 * v0)
    # Kutta lift
    fk0 = fk1 = fk2 = 0.0
    if c_kutta != 0.0 and speed * denom > 0.0:
        n0, n1, n2 = q0 * q0 * v0, q1 * q1 * v1, q2 * q2 * v2
        ck = c_kutta * rho * num / (speed * denom) * a_proj  # num / (|v| denom) = cos(alpha)
        g0 = ck * (n1 * v2 - n2 * v1)
        g1 = ck * (n2 * v0 - n0 * v2)
        g2 = ck * (n0 * v1 - n1 * v0)
        fk0 = g1 * v2 - g2 * v1
        fk1 = g2 * v0 - g0 * v2
        fk2 = g0 * v1 - g1 * v0
    # drag: linear (Stokes, equivalent sphere) plus quadratic
    d_eq = 2.0 / 3.0 * (s0 + s1 + s2)
    i_max = 8.0 / 15.0 * math.pi * d_mid * d_max ** 4
    i0 = 8.0 / 15.0 * math.pi * s0 * max(s1, s2) ** 4
    i1 = 8.0 / 15.0 * math.pi * s1 * max(s2, s0) ** 4
    i2 = 8.0 / 15.0 * math.pi * s2 * max(s0, s1) ** 4
    m0 = w0 * (c_ang * i0 + c_slender * (i_max - i0))
    m1 = w1 * (c_ang * i1 + c_slender * (i_max - i1))
    m2 = w2 * (c_ang * i2 + c_slender * (i_max - i2))
    drag_lin = beta * 3.0 * math.pi * d_eq + rho * speed * (a_proj * c_blunt + c_slender * (a_max - a_proj))
    drag_ang = beta * math.pi * d_eq ** 3 + rho * math.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
    out[0] += scale * (t0 - drag_ang * w0)
    out[1] += scale * (t1 - drag_ang * w1)
    out[2] += scale * (t2 - drag_ang * w2)
    out[3] += scale * (f0 + fm0 + fk0 - drag_lin * v0)
    out[4] += scale * (f1 + fm1 + fk1 - drag_lin * v1)
    out[5] += scale * (f2 + fm2 + fk2 - drag_lin * v2)


def add_lower_csr(M, A, rowadr, rownnz, colind):
    """Add the lower triangle of dense A (nv, nv) to MuJoCo's CSR mass matrix ``M`` (``mjData.M``)."""
    for i in range(A.shape[0]):
        for k in range(rowadr[i], rowadr[i] + rownnz[i]):
            M[k] += A[i, colind[k]]


def fin_normal_force_core(U, U_dot, alpha, alpha_dot, rho, span, half_chord):
    """Eqs. (2)-(3) (see :func:`fin_normal_force`) on floats or arrays. Returns (F_V, F_J), N."""
    sa = np.sin(alpha)
    ca = np.cos(alpha)
    m_a = math.pi * rho * span * half_chord * half_chord
    F_V = m_a * (U_dot * sa + U * alpha_dot * ca)  # Eq. (2)
    F_J = 2.0 * math.pi * rho * span * half_chord * U * U * sa * np.abs(ca)  # Eq. (3), D4
    return F_V, F_J


def lighthill_coefficients(w, u_h, m_v):
    """Lighthill's reactive force as F = c_t tau_h + c_n n: (c_t, c_n) in N.

    c_t = m_v w^2 / 2 (thrust along the headward chord), c_n = -m_v u_h w
    (Lighthill 1971, docs/model.md, "Caudal-fin force in MuJoCo"). Floats or arrays.

    Lighthill's result presumes the trailing edge trails: u_h > 0, the plate
    moving head-first through the water. The force's power on the plate is
    F . V_te = -m_v u_h w^2 / 2, so with u_h < 0 (the plate backing through the
    water, e.g. the fish kicked backwards) the normal term would feed energy in
    and the model diverges. There u_h is taken as 0 in c_n: the force is then
    dissipative (power m_v u_h w^2 / 2 <= 0), and it is continuous at u_h = 0.
    """
    return 0.5 * m_v * w * w, -m_v * np.maximum(u_h, 0.0) * w


_lib = None


def mujoco_library():
    """ctypes handle of the libmujoco the bindings loaded (mj_objectVelocity, mj_solveM, mj_factorM)."""
    global _lib
    if _lib is None:
        import mujoco

        here = Path(mujoco.__file__).resolve().parent
        cands = sorted(here.glob("libmujoco.so*")) + sorted(here.glob("libmujoco*.dylib")) + sorted(here.glob("mujoco.dll"))
        if not cands:
            raise RuntimeError(f"libmujoco not found beside {mujoco.__file__}; reinstall mujoco==4.0.1")
        lib = ctypes.CDLL(str(cands[0]))
        lib.mj_objectVelocity.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_int, _DOUBLE_P, ctypes.c_int]
        lib.mj_objectVelocity.restype = None
        lib.mj_solveM.argtypes = [ctypes.c_void_p, ctypes.c_void_p, _DOUBLE_P, _DOUBLE_P, ctypes.c_int]
        lib.mj_solveM.restype = None
        lib.mj_factorM.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.mj_factorM.restype = None
        _lib = lib
    return _lib


# mjData fields the callback reads or writes, with their row width.
DATA_FIELDS = (
    ("qfrc_passive", 1), ("site_xpos", 3), ("site_xmat", 9), ("geom_xpos", 3), ("xmat", 9), ("qvel", 1), ("M", 1),
    ("geom_xmat", 9), ("cdof", 6), ("cdof_dot", 6), ("cvel", 6), ("subtree_com", 3),
)


def data_field_offsets(model) -> dict[str, int]:
    """Byte offsets inside mjData of the pointer fields in DATA_FIELDS, ``qpos`` and ``ctrl``, of ``time``,
    and of ``warning_number`` (the int32 ``warning[0].number``; the mjWarningStat entries are 8 bytes apart).

    Found by scanning a template MjData for each array's address (and for a
    marker value written into ``time``); the struct layout is the same for every
    mjData of this MuJoCo build. The warning counts are a view into the struct itself.
    """
    import struct

    import mujoco

    key = bool(model.nu)  # the layout is the build's; only ``ctrl`` depends on the model (absent when nu = 0)
    if key in _OFFSETS:
        return dict(_OFFSETS[key])
    d = mujoco.MjData(model)
    base = d._address
    wanted = {name: getattr(d, name).ctypes.data for name, _ in DATA_FIELDS}
    wanted["qpos"] = d.qpos.ctypes.data
    if model.nu:
        wanted["ctrl"] = d.ctrl.ctypes.data
    d.time = 7.0e11 + 0.123456789  # a marker no other header word holds
    wanted["time"] = struct.unpack("<Q", struct.pack("<d", d.time))[0]
    found: dict[str, int] = {}
    off, chunk = 0, 64
    limit = 1 << 22  # 4 MiB: far beyond mjData's header
    while len(found) < len(wanted) and off < limit:
        words = (ctypes.c_uint64 * chunk).from_address(base + off)
        for i, value in enumerate(words):
            for name, addr in wanted.items():
                if value == addr and name not in found:
                    found[name] = off + 8 * i
        off += 8 * chunk
    missing = set(wanted) - set(found)
    if missing:
        raise RuntimeError(f"could not locate mjData fields {sorted(missing)}; unsupported MuJoCo build")
    warn = d.warning.number  # a strided view of the struct's own mjWarningStat array
    found["warning_number"] = warn.ctypes.data - base
    if warn.strides != (8,) or not 0 < found["warning_number"] < limit:
        raise RuntimeError("unexpected mjData warning layout; unsupported MuJoCo build")
    # ``buffer`` is the pointer stored just before ``arena`` before ``qpos``; we
    # validate cached views with the qpos pointer itself.
    del d
    _OFFSETS[key] = dict(found)
    return found


_OFFSETS: dict[bool, dict[str, int]] = {}
