"""Hydrodynamics MuJoCo lacks: buoyancy, the caudal-fin forces and the added mass.

Pure force laws (floats or numpy arrays, no simulator) first, then the passive
callback that applies them to a MuJoCo model (see ``installed``). By default the callback
also evaluates the hull's ellipsoid fluid forces, MuJoCo's own law (``fluid.hull_forces``;
docs/model.md, "Hull fluid forces in the callback").

Frames. The force laws are written in the fin's own 2-D frame: n is the plate
normal, t the chord direction; alpha is defined by w.n = U sin(alpha) and
w.t = U cos(alpha), with w the water velocity relative to the fin (docs/model.md, "Fin hydrodynamics").
"""

from __future__ import annotations

import math

import numpy as np

# The scalar cores, the libmujoco handle and mjData's field offsets are shared with the numba callback
# (robofish_mj.native), so they live one level down, in hydro_core; re-exported here as part of this
# module's interface.
from .hydro_core import (  # noqa: F401
    DATA_FIELDS,
    LAST_SIZE,
    add_local_wrench_core,
    add_lower_csr,
    add_wrench_core,
    added_mass_core,
    added_mass_scratch_size,
    MINVAL,
    data_field_offsets,
    ellipsoid_fluid_core,
    fin_forces_core,
    fin_normal_force_core,
    lighthill_coefficients,
    mujoco_library,
    normal_jacobian_core,
    wrench_to_qfrc_core,
)

__all__ = [
    "added_mass_core",
    "add_wrench_core",
    "wrench_to_qfrc_core",
    "normal_jacobian_core",
    "ellipsoid_fluid_core",
    "fluid_semi_axes",
    "added_mass_table",
    "ellipsoid_added_mass",
    "plate_added_mass",
    "fin_normal_force",
    "fin_inflow",
    "fin_added_mass",
    "lighthill_reactive_force",
    "lighthill_virtual_mass",
]


def ellipsoid_added_mass(semi_axes, *, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """Potential-flow added mass and added inertia of a triaxial ellipsoid (Lamb 1932, §114-115).

    With semi-axes (a1, a2, a3) along the ellipsoid's own x, y, z and Lamb's integrals

        alpha_i = a1 a2 a3 Int_0^inf dl / ((a_i^2 + l) D(l)),  D = sqrt((a1^2+l)(a2^2+l)(a3^2+l)),

    the added mass along axis i is m_i = alpha_i / (2 - alpha_i) rho V, and the added
    inertia about x is

        I_1 = rho V / 5 (a2^2 - a3^2)^2 (alpha_3 - alpha_2) / (2 (a2^2 - a3^2) + (a2^2 + a3^2)(alpha_2 - alpha_3)),

    and cyclically for y, z (zero about an axis of symmetry). A sphere has m = rho V / 2.
    These are the numbers MuJoCo's compiler puts in ``geom_fluid`` for its ellipsoid model's
    velocity (Kirchhoff) terms; here they enter the mass matrix as well (docs/model.md).

    Args:
        semi_axes: (a1, a2, a3), m.
        rho: fluid density (kg/m^3).

    Returns:
        (mass, inertia): (3,) in kg and (3,) in kg m^2, along / about the ellipsoid's axes.
    """
    from scipy.special import elliprd

    a = np.asarray(semi_axes, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"semi_axes must be three positive lengths in m, got {semi_axes!r}")
    sq = a * a
    prod = float(np.prod(a))

    def alpha(i: int) -> float:
        # the integral is (2/3) R_D(a_j^2, a_k^2, a_i^2), Carlson's symmetric elliptic integral
        j, k = (i + 1) % 3, (i + 2) % 3
        return prod * 2.0 / 3.0 * float(elliprd(sq[j], sq[k], sq[i]))

    al = np.array([alpha(i) for i in range(3)])
    volume = 4.0 / 3.0 * math.pi * prod
    mass = rho * volume * al / (2.0 - al)
    inertia = np.zeros(3)
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        d2 = sq[j] - sq[k]
        den = 2.0 * d2 + (sq[j] + sq[k]) * (al[j] - al[k])
        if abs(d2) > 1e-12 * max(sq[j], sq[k]) and den != 0.0:
            inertia[i] = rho * volume / 5.0 * d2 * d2 * (al[k] - al[j]) / den
    return mass, inertia


def plate_added_mass(*, rho: float, span: float, half_chord: float) -> tuple[np.ndarray, np.ndarray]:
    """Added mass and inertia of the caudal-fin plate in its own axes (x chord, y normal, z span).

    Normal translation: Eq. (2)'s m_a = pi rho L C^2 (the 2-D flat plate of chord 2C, times the
    span L). Pitching about the mid-chord (the span axis): pi rho L C^4 / 8 (2-D flat plate,
    Newman, *Marine Hydrodynamics* 1977, §4.13). A thin plate has none along its chord or span;
    rolling about the chord is left out (it does not occur in planar swimming).

    Returns:
        (mass, inertia): (3,) kg and (3,) kg m^2.
    """
    m_a = fin_added_mass(rho=rho, span=span, half_chord=half_chord)
    return np.array([0.0, m_a, 0.0]), np.array([0.0, 0.0, math.pi * rho * span * half_chord**4 / 8.0])


def added_mass_table(params=None) -> tuple[np.ndarray, np.ndarray]:
    """Added mass (kg) and inertia (kg m^2) of head, links 2-4 and fin, (5, 3) each, in body axes.

    Hull links: :func:`ellipsoid_added_mass` of each hull ellipsoid (semi-axes l_i / 2, the
    half-width and the half-height); the fin: :func:`plate_added_mass`. Body axes are MuJoCo's
    (x forward, y port, z up), the same as each geom's, so the diagonal holds either way.
    All zero when ``params.fluid.added_mass`` is False.
    """
    from .params import DEFAULT

    p = params or DEFAULT
    g, rho = p.geometry, p.fluid.density
    mass, inertia = np.zeros((5, 3)), np.zeros((5, 3))
    if not p.fluid.added_mass:
        return mass, inertia
    for i in range(4):
        mass[i], inertia[i] = ellipsoid_added_mass(
            (g.link_lengths[i] / 2, g.hull_half_widths[i], g.hull_half_heights[i]), rho=rho)
    mass[4], inertia[4] = plate_added_mass(rho=rho, span=p.fin.span, half_chord=p.fin.half_chord)
    return mass, inertia


def fin_added_mass(*, rho: float, span: float, half_chord: float) -> float:
    """m_a = pi rho L C^2 (kg), the fin's added mass in Eq. (2)."""
    return math.pi * rho * span * half_chord**2


def fin_normal_force(U, U_dot, alpha, alpha_dot, *, rho: float, span: float, half_chord: float):
    """Caudal-fin normal forces of the paper's Eqs. (2)-(3).

    F_V = pi rho L C^2 d/dt(U sin alpha) = pi rho L C^2 (U_dot sin a + U a_dot cos a)   (Eq. 2)
    F_J = 2 pi rho L C U^2 sin(alpha) |cos(alpha)|                                    (Eq. 3)

    Eq. (3) is printed with sin a cos a, which is even in the inflow and points
    the wrong way for |alpha| > 90 deg; sin a |cos a| is the same below 90 deg
    and odd in w (docs/model.md, "Correction: lift sign past 90 degrees (Eq. 3)"). Both act
    along +n: F_n = F_V + F_J (D4, docs/model.md, "Correction: fin normal force"; the paper's
    F_V - F_J implies an opposite alpha sign in one term).

    Args:
        U: inflow speed |w| (m/s).
        U_dot: its rate (m/s^2).
        alpha: angle of attack (rad).
        alpha_dot: its rate (rad/s).
        rho: water density (kg/m^3).
        span: fin span L (m).
        half_chord: fin half-chord C (m).

    Returns:
        (F_V, F_J) in N, broadcast shapes of the inputs.
    """
    F_V, F_J = fin_normal_force_core(
        np.asarray(U, dtype=float),
        np.asarray(U_dot, dtype=float),
        np.asarray(alpha, dtype=float),
        np.asarray(alpha_dot, dtype=float),
        rho,
        span,
        half_chord,
    )
    if F_V.ndim == 0 and F_J.ndim == 0:
        return float(F_V), float(F_J)
    return F_V, F_J


def fin_inflow(w, n, t):
    """(U, alpha) of a relative water velocity w in the fin frame (n, t).

    U = |w projected on span-normal plane| (m/s); alpha = atan2(w.n, w.t) (rad).
    Vectors have a last axis of length 2 or 3.
    """
    w = np.asarray(w, dtype=float)
    wn = np.sum(w * n, axis=-1)
    wt = np.sum(w * t, axis=-1)
    return np.hypot(wn, wt), np.arctan2(wn, wt)


def lighthill_virtual_mass(*, rho: float, span: float) -> float:
    """m_v = (pi/4) rho s^2 (kg/m), the added mass per unit length at the trailing edge."""
    return 0.25 * math.pi * rho * span**2


def lighthill_reactive_force(v_te, n, tau_h, *, rho: float, span: float):
    """Lighthill's large-amplitude elongated-body reactive force at the trailing edge.

    F_L = m_v [ (1/2) w^2 tau_h - u_h w n ],  w = V_te . n,  u_h = V_te . tau_h

    (Lighthill 1971; docs/model.md, "Caudal-fin force in MuJoCo"). This is the momentum the fin's added mass
    sheds into the wake each instant: the same added-mass physics as Eq. (2)'s
    F_V, written in a form that is explicit in velocities only, so it cannot
    destabilise the integrator as a lagged d/dt(U sin alpha) does
    (docs/decisions.md, "Fin force models tried").

    Args:
        v_te: trailing-edge velocity through still water (m/s), shape (..., 3).
        n: unit plate normal, shape (..., 3).
        tau_h: unit chord direction pointing headward, shape (..., 3). With a
            tailward chord the force flips sign and the fish swims tail-first.
        rho: water density (kg/m^3).
        span: trailing-edge span s (m).

    Returns:
        Force (N), shape (..., 3), world frame of the inputs.
    """
    v_te = np.asarray(v_te, dtype=float)
    n = np.asarray(n, dtype=float)
    tau_h = np.asarray(tau_h, dtype=float)
    w = np.sum(v_te * n, axis=-1)[..., None]
    u_h = np.sum(v_te * tau_h, axis=-1)[..., None]
    c_t, c_n = lighthill_coefficients(w, u_h, lighthill_virtual_mass(rho=rho, span=span))
    return c_t * tau_h + c_n * n


# ---------------------------------------------------------------------------
# The MuJoCo side: raw-pointer access and the passive-force callback.
# ---------------------------------------------------------------------------
#
# Why raw pointers: mujoco.set_mjcb_passive is process-global. A Python callable
# makes every model compile fail while it is installed ("Python exception
# raised": the bindings cannot wrap the compiler's temporary model). A ctypes
# CFUNCTYPE(None, c_void_p, c_void_p) receives plain addresses, so compiling
# works; it dispatches on the model's address, calls the previous callback for
# every other model, and reaches mjData's arrays through the field offsets
# found once by scanning a template mjData (robust to header changes).

import atexit
import ctypes
import threading
from contextlib import contextmanager

_CALLBACK_T = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def fluid_semi_axes(size, geom_type) -> np.ndarray:
    """Semi-axes (m) MuJoCo's ellipsoid fluid model gives a geom of ``size`` and type ``geom_type``.

    Sphere: (r, r, r); capsule: (r, r, h + r); cylinder: (r, r, h); every other type: ``size``
    (MuJoCo documentation, Computation, "Fluid forces", Ellipsoid model).
    """
    import mujoco

    r, h = float(size[0]), float(size[1])
    t = int(geom_type)
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.array([r, r, r])
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return np.array([r, r, h + r])
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return np.array([r, r, h])
    return np.array(size, dtype=float)


def _fluid_geoms(model) -> np.ndarray | None:
    """The geoms MuJoCo's fluid step gives the ellipsoid model, or None where it would use another.

    MuJoCo applies the ellipsoid model to the geoms with ``geom_fluid[:, 0] > 0`` of every body of
    mass >= mjMINVAL that has one, and its inertia-box model to the other bodies with mass; the
    callback reproduces only the first, so a model with such a body keeps MuJoCo's fluid step.
    """
    geoms = []
    for b in range(model.nbody):
        if model.body_mass[b] < MINVAL:
            continue
        own = [g for g in range(model.body_geomadr[b], model.body_geomadr[b] + model.body_geomnum[b])
               if model.geom_fluid[g, 0] > 0.0]
        if not own:
            return None
        geoms += own
    return np.array(geoms, dtype=np.int64)


class Hydro:
    """Buoyancy, fin forces, added mass and (``hull_forces == "callback"``) the hull's fluid forces
    for one compiled robofish model.

    Use through :func:`installed`. ``last`` holds the fin-force read-out of the
    latest evaluation (see :func:`fin_forces_core` for its layout; when rollout threads step the
    model at once, whichever thread wrote last), then the limiter's two counters.

    Args:
        model: mujoco.MjModel from ``robofish_mj.model.load``.
        params: the parameters it was built with (default: DEFAULT).
    """

    def __init__(self, model, params=None):
        import mujoco

        from . import model as fishmodel
        from .params import DEFAULT

        self.model = model
        self.params = p = params or DEFAULT
        self.ids = ids = fishmodel.ids(model)
        self.address = model._address
        d = fishmodel.derive(p)
        g = p.fluid.gravity
        self.buoyancy = np.array([p.fluid.density * v * g for v in d.volumes])  # N, rho V g (upward)
        self.geoms = np.array(ids.buoyant_geoms)
        self.bodies = np.array(ids.buoyant_bodies)
        self.offsets = data_field_offsets(model)
        self.nv, self.nsite, self.ngeom, self.nbody = model.nv, model.nsite, model.ngeom, model.nbody
        self.nC = int(model.nC)
        # Added mass (added_mass_core): per buoyant geom, at its centre, in its body's axes. The
        # hull geoms' velocity-product terms come from MuJoCo's ellipsoid model; the fin's from here.
        self.am_mass, self.am_inertia = added_mass_table(p)
        self.am_on = bool(np.any(self.am_mass) or np.any(self.am_inertia))
        self.am_kirchhoff = np.array([int(model.geom_fluid[g, 0] == 0.0) for g in ids.buoyant_geoms])
        if self.am_on and np.any(model.dof_simplenum):
            # MuJoCo stores and factorises "simple" dofs (e.g. a childless free body) as a diagonal
            # block of M; M + M_A has off-diagonal terms there that M's sparsity cannot hold
            raise ValueError("added mass needs a model without 'simple' dofs (every robofish model has "
                             "none); set fluid.added_mass=False for this model")
        # Hull fluid forces (fluid.hull_forces): computed here, MuJoCo's fluid step off while installed
        fluid_geoms = _fluid_geoms(model) if p.fluid.hull_forces == "callback" else None
        self.hull_forces = "callback" if fluid_geoms is not None else "mujoco"
        self.fluid_geoms = fluid_geoms if fluid_geoms is not None else np.zeros(0, dtype=np.int64)
        self.fluid_bodies = np.array([model.geom_bodyid[g] for g in self.fluid_geoms], dtype=np.int64)
        self.fluid_semi = np.array([fluid_semi_axes(model.geom_size[g], model.geom_type[g]) for g in self.fluid_geoms]
                                   ).reshape(-1, 3)
        self.fluid_coef = np.array([model.geom_fluid[g] for g in self.fluid_geoms]).reshape(-1, 12)
        # kg/m^3, Pa s: the model's, as MuJoCo's fluid step would use; the params' (what model.load wrote
        # into opt) where opt reads 0 -- a copy made while its model was installed
        self.opt_water = (float(model.opt.density), float(model.opt.viscosity))  # put back by installed()
        if self.opt_water == (0.0, 0.0):
            self.fluid_rho, self.fluid_beta = float(p.fluid.density), float(p.fluid.viscosity)
        else:
            self.fluid_rho, self.fluid_beta = self.opt_water
        self.wind = np.array(model.opt.wind, dtype=float)  # m/s, world
        self.geom_objtype = int(mujoco.mjtObj.mjOBJ_GEOM)
        self.m_rowadr = np.array(model.M_rowadr, dtype=np.int64)
        self.m_rownnz = np.array(model.M_rownnz, dtype=np.int64)
        self.m_colind = np.array(model.M_colind, dtype=np.int64)
        self.site_objtype = int(mujoco.mjtObj.mjOBJ_SITE)
        # fin read-out (fin_forces_core's 11 entries), then [11] evaluations and [12] evaluations
        # in which the stability limiter capped a force, counted since reset_limiter_count()
        self.last = np.zeros(LAST_SIZE)
        self.native = False  # set by installed(): True when robofish_mj.native runs this model
        self.error: BaseException | None = None
        self._views: dict[int, tuple] = {}
        self._lock = threading.Lock()
        self._apply_lock = threading.Lock()  # apply's scratch (_W, _am_A, ...) is per Hydro: one evaluation at a time
        fin = p.fin
        self.fin_args = (
            p.fluid.inflow == "fixed",
            p.fluid.inflow_speed,
            p.fluid.density,
            fin.span,
            fin.half_chord,
            fin.lift_scale,
            fin.reactive_scale,
        )
        # scratch buffers and their ctypes pointers
        self._vel_c = np.zeros(6)
        self._vel_te = np.zeros(6)
        self._lvel = np.zeros(6)
        self._lfrc = np.zeros(6)
        self.site_bodyid = np.array(model.site_bodyid, dtype=np.int64)
        self._a = np.zeros(model.nv)
        self._x = np.zeros(model.nv)
        self._am_A = np.zeros((model.nv, model.nv))
        self._am_scratch = np.zeros(added_mass_scratch_size(model.nbody))
        self._W = np.zeros((model.nbody, 6))  # spatial force per body (add_wrench_core)
        # the kinematic tree added_mass_core walks
        self.tree = tuple(np.array(a, dtype=np.int64) for a in (
            model.body_parentid, model.body_rootid, model.body_dofadr, model.body_dofnum, model.dof_bodyid,
            model.dof_parentid))
        self.dt = float(model.opt.timestep)
        self._ptr = {
            k: getattr(self, k).ctypes.data_as(_DOUBLE_P)
            for k in ("_vel_c", "_vel_te", "_lvel", "_a", "_x")
        }

    def _field(self, d_ptr: int, name: str, rows: int, width: int) -> np.ndarray:
        addr = ctypes.c_void_p.from_address(d_ptr + self.offsets[name]).value
        return np.ctypeslib.as_array((ctypes.c_double * (rows * width)).from_address(addr)).reshape(rows, width)

    def views(self, d_ptr: int) -> tuple:
        """numpy views of the mjData at d_ptr's DATA_FIELDS, in their order."""
        qpos_ptr = ctypes.c_void_p.from_address(d_ptr + self.offsets["qpos"]).value
        cached = self._views.get(d_ptr)
        if cached is not None and cached[0] == qpos_ptr:
            return cached[1]
        rows = {"qfrc_passive": self.nv, "site_xpos": self.nsite, "site_xmat": self.nsite, "geom_xpos": self.ngeom,
                "xmat": self.nbody, "qvel": self.nv, "M": self.nC, "geom_xmat": self.ngeom, "cdof": self.nv,
                "cdof_dot": self.nv, "cvel": self.nbody, "subtree_com": self.nbody}
        v = tuple(self._field(d_ptr, name, rows[name], w) for name, w in DATA_FIELDS)
        with self._lock:
            if len(self._views) > 64:
                self._views.clear()
            self._views[d_ptr] = (qpos_ptr, v)
        return v

    def apply(self, m_ptr: int, d_ptr: int) -> None:
        """Add the added mass to the mass matrix, then the hull's fluid forces (if the callback's), buoyancy and
        fin forces to qfrc_passive, of the mjData at d_ptr.

        Every force goes into one spatial force per body (:func:`add_wrench_core`), mapped to generalised
        forces once at the end (:func:`wrench_to_qfrc_core`): what one mj_applyFT per force gives, in one
        pass over the tree. Evaluations from several threads (mujoco.rollout) take turns."""
        with self._apply_lock:
            self._apply(m_ptr, d_ptr)

    def _apply(self, m_ptr: int, d_ptr: int) -> None:
        lib = mujoco_library()
        views = self.views(d_ptr)
        qfrc, site_xpos, site_xmat, geom_xpos, xmat, qvel, M, geom_xmat, cdof, cdof_dot, cvel, subtree_com = views
        parent, root, _, _, dof_body, _ = self.tree
        W = self._W
        W[:] = 0.0
        P = self._ptr
        if self.am_on:
            self.add_added_mass(lib, m_ptr, d_ptr, views, W)
        # Hull fluid forces (fluid.hull_forces = "callback"): MuJoCo's ellipsoid model per geom, its
        # local velocity relative to the wind, the local force and torque rotated to world axes.
        for k in range(len(self.fluid_geoms)):
            g = int(self.fluid_geoms[k])
            lib.mj_objectVelocity(m_ptr, d_ptr, self.geom_objtype, g, P["_lvel"], 1)
            R = geom_xmat[g].reshape(3, 3)
            self._lvel[3:] -= R.T @ self.wind
            lf = self._lfrc
            lf[:] = 0.0
            ellipsoid_fluid_core(self._lvel, self.fluid_semi[k], self.fluid_coef[k], self.fluid_rho, self.fluid_beta, lf)
            add_local_wrench_core(W, int(self.fluid_bodies[k]), geom_xpos[g], geom_xmat[g], lf, subtree_com, root)
        # Buoyancy: -rho V g at each hull geom's centre of volume (world z up).
        for k in range(len(self.geoms)):
            add_wrench_core(W, int(self.bodies[k]), geom_xpos[self.geoms[k]], 0.0, 0.0, self.buoyancy[k], 0.0, 0.0, 0.0,
                            subtree_com, root)
        ids = self.ids
        lib.mj_objectVelocity(m_ptr, d_ptr, self.site_objtype, ids.fin_centre, P["_vel_c"], 0)
        lib.mj_objectVelocity(m_ptr, d_ptr, self.site_objtype, ids.fin_te, P["_vel_te"], 0)
        out = self.last
        fxmat = site_xmat[ids.fin_centre]
        normal = fxmat[[1, 4, 7]]
        m_c = self.effective_mass(lib, m_ptr, d_ptr, views, ids.fin_centre, normal)
        m_te = self.effective_mass(lib, m_ptr, d_ptr, views, ids.fin_te, normal)
        fin_forces_core(fxmat, xmat[ids.head], self._vel_c[3:], self._vel_te[3:], out, *self.fin_args, self.dt, m_c, m_te)
        out[11] += 1.0
        out[12] += out[10] > 1.0
        # Lift + reactive at the fin centre, plus the reactive force's moment arm.
        pc = site_xpos[ids.fin_centre]
        arm = site_xpos[ids.fin_te] - pc
        add_wrench_core(W, ids.fin_body, pc, *(out[0:3] + out[3:6]), *np.cross(arm, out[3:6]), subtree_com, root)
        wrench_to_qfrc_core(W, cdof, parent, dof_body, qfrc[:, 0])

    def add_added_mass(self, lib, m_ptr, d_ptr, views, W) -> None:
        """Added mass of every buoyant geom into mjData.M (refactored) and its explicit terms into the bodies'
        spatial forces W.

        The passive callback runs after MuJoCo has built and factorised M for this step and
        before anything solves with it (the smooth acceleration, the constraint solver, the
        implicit integrators' M - dt D): adding to M and refactorising here puts M + M_A in
        all of them (docs/model.md, "Added mass"). ``views``: :meth:`views` of the mjData.
        """
        _, _, _, geom_xpos, xmat, qvel, M, _, cdof, cdof_dot, cvel, subtree_com = views
        A = self._am_A
        A[:] = 0.0
        added_mass_core(cdof, cdof_dot, cvel, subtree_com, xmat, geom_xpos, qvel[:, 0], *self.tree, self.geoms,
                        self.bodies, self.am_mass, self.am_inertia, self.am_kirchhoff, len(self.geoms),
                        self._am_scratch, W, A)
        add_lower_csr(M[:, 0], A, self.m_rowadr, self.m_rownnz, self.m_colind)
        lib.mj_factorM(m_ptr, d_ptr)

    def effective_mass(self, lib, m_ptr: int, d_ptr: int, views, site: int, direction: np.ndarray) -> float:
        """1 / (a^T M^-1 a), a = J_site^T direction: the model's mass felt at a site along a unit direction (kg).
        ``views``: :meth:`views` of the mjData."""
        P = self._ptr
        site_xpos, cdof, subtree_com = views[1], views[8], views[11]
        parent, root, dofadr, dofnum, _, dof_parent = self.tree
        normal_jacobian_core(cdof, subtree_com, root, parent, dofadr, dofnum, dof_parent, int(self.site_bodyid[site]),
                             site_xpos[site], *direction, self._a)
        lib.mj_solveM(m_ptr, d_ptr, P["_x"], P["_a"], 1)
        return 1.0 / max(float(self._a @ self._x), 1e-12)

    def reset_limiter_count(self) -> None:
        """Start counting the limiter's activity afresh."""
        self.last[11:13] = 0.0

    def limiter_active_fraction(self) -> float:
        """Fraction of callback evaluations since :meth:`reset_limiter_count` in which the fin-force
        stability limiter capped a force (0 = never; NaN before any evaluation). Counted per
        evaluation (RK4: per stage); threads of a rollout share the counters (the native callback adds
        to them atomically, so every thread's evaluations are counted)."""
        n = self.last[11]
        return float(self.last[12] / n) if n > 0 else math.nan

    def check(self) -> None:
        """Raise the exception the callback swallowed, if any (ctypes callbacks cannot raise)."""
        if self.error is not None:
            err, self.error = self.error, None
            raise RuntimeError(f"hydrodynamics callback failed: {err!r}") from err


# The one callback registry (ARCHITECTURE rule 11): model address -> [Hydro, install count].
# Native Hydros are mirrored in robofish_mj.native's table (edited only here, under the lock).
_REGISTRY: dict[int, list] = {}
_STATE = {"previous": None, "trampoline": None, "previous_ptr": None, "installed": None}
_REG_LOCK = threading.RLock()


def _trampoline(m_ptr, d_ptr):
    entry = _REGISTRY.get(m_ptr)
    if entry is not None and not entry[0].native:
        hydro = entry[0]
        try:
            hydro.apply(m_ptr, d_ptr)
        except BaseException as exc:  # noqa: BLE001 - ctypes cannot propagate; re-raised by check()
            hydro.error = exc
        return
    prev = _STATE["previous_ptr"]
    if prev is not None:
        prev(m_ptr, d_ptr)


def active(model) -> "Hydro | None":
    """The Hydro installed for ``model``, or None."""
    entry = _REGISTRY.get(model._address)
    return entry[0] if entry else None


def _want_native(native) -> bool:
    """Resolve installed()'s ``native`` option: True = the compiled callback if numba imports, False = no."""
    from . import native as nat

    if not isinstance(native, bool):
        raise ValueError(f"native must be True (the compiled callback where numba imports) or False, got {native!r}")
    return native and nat.available()


def _refresh() -> None:
    """Install what the registry needs (under _REG_LOCK).

    Nothing registered: the callback found before the first install is put back.
    Only Python-path Hydros: the ctypes trampoline (it chains to the previous one).
    Any native Hydro: the numba cfunc, whose fallback for models outside its table is
    the trampoline (when Python-path Hydros are registered too) or the previous callback.
    """
    import mujoco

    if not _REGISTRY:
        if _STATE["installed"] is not None:
            mujoco.set_mjcb_passive(_STATE["previous"])
            if _STATE["installed"] == "native":
                from . import native as nat

                nat.set_fallback(0)
        _STATE.update(previous=None, previous_ptr=None, trampoline=None, installed=None)
        return
    has_native = any(e[0].native for e in _REGISTRY.values())
    has_python = any(not e[0].native for e in _REGISTRY.values())
    if has_python and _STATE["trampoline"] is None:
        _STATE["trampoline"] = _CALLBACK_T(_trampoline)
    if has_native:
        from . import native as nat

        prev = _STATE["previous_ptr"]
        if has_python:
            fallback = ctypes.cast(_STATE["trampoline"], ctypes.c_void_p).value
        else:
            fallback = ctypes.cast(prev, ctypes.c_void_p).value if prev is not None else 0
        nat.set_fallback(fallback)
        if _STATE["installed"] != "native":
            mujoco.set_mjcb_passive(nat.callback())
            _STATE["installed"] = "native"
    elif _STATE["installed"] != "python":
        mujoco.set_mjcb_passive(_STATE["trampoline"])
        _STATE["installed"] = "python"


@contextmanager
def installed(model, params=None, *, native: bool = True):
    """Install buoyancy, fin forces, added mass and the hull's fluid forces for ``model`` while the block runs.

    The callback adds to ``qfrc_passive`` (never overwrites), acts only on
    ``model`` (any other model gets the callback that was installed before, or
    nothing), lets other models compile meanwhile, and on exit restores what was
    there before. Nesting for the same or different models is allowed.

    Args:
        model: a compiled robofish MjModel (compile before installing).
        params: the FishParams it was built with (default DEFAULT).
        native: True (default) = the numba-compiled callback of ``robofish_mj.native``
            where numba imports, else the Python one; False = the Python callback (the
            reference). ``Hydro.native`` says which runs. Decided when the model is first
            installed; a nested install of the same model reuses that choice. Both fill
            ``Hydro.last``.

    With ``params.fluid.hull_forces == "callback"`` (the default) the callback also computes the
    hull's ellipsoid fluid forces, and ``model.opt.density`` and ``model.opt.viscosity`` read 0
    inside the block (MuJoCo's own fluid step is off; the values found are put back on exit).
    ``Hydro.fluid_rho`` and ``Hydro.fluid_beta`` hold the water the callback uses: the model's,
    or ``params.fluid``'s where both read 0. That is a copy of the model made inside a block,
    which carries the zeros: install it too, as every stepping path of the package does. The
    callback takes ``opt.wind``, ``geom_fluid`` and the geom sizes at install; a change to them
    inside the block is not seen (MuJoCo's step read them live).

    Installations still open at interpreter exit (an environment never closed) are released then, before
    the modules are torn down; the blocks closed later by the garbage collector do nothing.

    Yields:
        The :class:`Hydro` for the model (``last`` holds the fin read-out;
        ``native`` says which path runs).

    Raises:
        ValueError: if the model is not a robofish model, or ``native`` is not a bool.
        RuntimeError: if a Python callable (not a ctypes/native one) is
            installed already: it cannot be chained from a native trampoline.
    """
    import mujoco

    with _REG_LOCK:
        existing = _REGISTRY.get(model._address)
        if existing is not None:
            existing[1] += 1
            hydro = existing[0]
        else:
            use_native = _want_native(native)
            hydro = Hydro(model, params)
            hydro.native = use_native
            if not _REGISTRY:
                prev = mujoco.get_mjcb_passive()
                if prev is not None and not isinstance(prev, ctypes._CFuncPtr):
                    raise RuntimeError(
                        "a Python passive callback is installed already; robofish_mj.hydro can chain only "
                        "native (ctypes/numba) callbacks. Remove it with mujoco.set_mjcb_passive(None)."
                    )
                _STATE["previous"] = prev
                _STATE["previous_ptr"] = prev
            if use_native:
                from . import native as nat

                nat.register(hydro)
            if hydro.hull_forces == "callback":
                # the callback computes the hull's fluid forces: MuJoCo's fluid step stays out of them
                model.opt.density = 0.0
                model.opt.viscosity = 0.0
            _REGISTRY[model._address] = [hydro, 1]
            _refresh()
    state = _STATE  # a local: the block may close after interpreter shutdown has cleared this module
    try:
        yield hydro
    finally:
        if not state.get("at_exit"):  # at exit _release_all has released everything already
            with _REG_LOCK:
                entry = _REGISTRY.get(model._address)
                if entry is not None:
                    entry[1] -= 1
                    if entry[1] <= 0:
                        _drop(model._address)


def _drop(address: int) -> None:
    """Remove the registration of the model at ``address`` (under _REG_LOCK): its water put back, its
    native table row dropped, and the callback the registry now needs installed."""
    hydro = _REGISTRY.pop(address)[0]
    if hydro.hull_forces == "callback":
        hydro.model.opt.density, hydro.model.opt.viscosity = hydro.opt_water
    if hydro.native:
        from . import native as nat

        nat.unregister(hydro)
    _refresh()


@atexit.register
def _release_all() -> None:
    """At interpreter exit, before modules are torn down: release every installation still open (an
    environment never closed), so that blocks closed later by the garbage collector do nothing."""
    with _REG_LOCK:
        for address in list(_REGISTRY):
            _drop(address)
        _STATE["at_exit"] = True
