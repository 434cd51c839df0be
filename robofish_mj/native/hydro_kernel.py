"""The hydrodynamics callback compiled with numba: the fast path of ``robofish_mj.hydro``.

Same forces as :meth:`robofish_mj.hydro.Hydro.apply` (added mass, the hull's ellipsoid
fluid forces, buoyancy -rho V g at each buoyant geom's centre, fin lift at the fin centre,
Lighthill's reactive force at the trailing edge), computed by the *same* Python source: the
scalar cores of ``hydro_core`` (``fin_forces_core``, ``fin_normal_force_core``,
``lighthill_coefficients``, ``added_mass_core``, ``ellipsoid_fluid_core``, ``add_wrench_core``,
``add_local_wrench_core``, ``wrench_to_qfrc_core``, ``normal_jacobian_core``) are compiled here with
``numba.njit``. The Python path stays the reference;
``tests/test_native.py`` checks the two agree to round-off (ARCHITECTURE rule 12).

Layout (all compiled code is model-independent, so one compile serves every
model in the process):

* ``apply_kernel(m, d, prm, out, fns)`` -- ``njit(cache=True)``:
  reads mjData's arrays through raw pointers at the byte offsets of
  :func:`robofish_mj.hydro_core.data_field_offsets`, calls libmujoco's
  ``mj_objectVelocity`` / ``mj_solveM`` (the effective mass of the stability limiter) /
  ``mj_factorM`` through their addresses (passed in, so the machine code holds no
  process-specific constant and can be cached on disk). Every force goes into one spatial force
  per body, mapped to ``qfrc_passive`` in one pass over the tree at the end.
* a ``cfunc(void(void*, void*))`` (:func:`callback`, cached on disk too) that looks the
  model address up in a small fixed table (:data:`CAPACITY` rows of
  ``[m_ptr, prm address, last address]``), runs the kernel for
  a registered model and otherwise calls the fallback (the Python trampoline of
  ``hydro`` when Python-path models are installed too, else the callback that
  was installed before ``hydro``, else nothing). The table is the native mirror
  of ``hydro._REGISTRY``; only ``hydro.installed`` edits it, under its lock.

Per-model constants (offsets, ids, volumes, fin parameters) live in one record per
model (:data:`MODEL`, a NumPy structured dtype read by field name) kept alive by
the :class:`robofish_mj.hydro.Hydro`. The fin read-out is written into
``Hydro.last`` (its address is in the table). The kernel computes in its own
scratch, so one model may be stepped from several threads at once (``mujoco.rollout``);
the read-out then holds whichever thread wrote last (and may mix two threads' entries), while
the two counters after it are added to atomically, so they count every evaluation.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from .. import hydro_core
from ._ffi import drop_stale_cache, numba, require

if numba is not None:
    from numba import types as nbt

    from ._ffi import (
        as_voidptr,
        atomic_add_f64,
        call_objvel,
        call_passive,
        call_solvem,
        jit_same_source,
        load_i64,
        ptr_as_int,
        publish,
        symbol_address,
    )

__all__ = ["CAPACITY", "MODEL", "callback", "callback_address", "register", "unregister", "set_fallback", "kernel_args"]

CAPACITY = 256  # models registered at once (natively) in one process

MAX_BUOY = 16  # buoyant geoms
MAX_FLUID = 32  # geoms of the hull's ellipsoid fluid model (fluid.hull_forces = "callback")
MAX_NV = 64  # degrees of freedom
MAX_BODY = 64  # bodies, the world included
MAX_NC = MAX_NV * (MAX_NV + 1) // 2  # nonzeros of the lower-triangular mass matrix
_I, _F = np.int64, np.float64
# One model's constants, as the kernel reads them.
MODEL = np.dtype([
    # mjData byte offsets (data_field_offsets)
    ("qfrc_passive", _I), ("site_xpos", _I), ("site_xmat", _I), ("geom_xpos", _I), ("xmat", _I), ("qvel", _I),
    ("M", _I), ("geom_xmat", _I), ("cdof", _I), ("cdof_dot", _I), ("cvel", _I), ("subtree_com", _I),
    # ids: the fin-centre and trailing-edge sites, the head and fin bodies; the sites' object type (mjOBJ_SITE)
    ("fin_centre", _I), ("fin_te", _I), ("head", _I), ("fin_body", _I), ("objtype", _I),
    ("fin_site_bodies", _I, 2),  # the bodies of the fin-centre and trailing-edge sites
    ("fixed", _I),  # 1 = the fish is held (inflow instead of its own velocity)
    ("nbuoy", _I), ("nv", _I),
    ("added_mass", _I),  # 1 = added mass on
    ("nc", _I),  # nonzeros of mjData.M
    ("nbody", _I), ("ngeom", _I),
    ("geoms", _I, MAX_BUOY), ("bodies", _I, MAX_BUOY),  # buoyant geoms and their bodies
    ("kirchhoff", _I, MAX_BUOY),  # per buoyant geom: 1 = the velocity-product added-mass terms
    # the kinematic tree (mjModel.body_parentid, body_rootid, body_dofadr, body_dofnum, dof_bodyid, dof_parentid)
    ("body_parentid", _I, MAX_BODY), ("body_rootid", _I, MAX_BODY), ("body_dofadr", _I, MAX_BODY),
    ("body_dofnum", _I, MAX_BODY), ("dof_bodyid", _I, MAX_NV), ("dof_parentid", _I, MAX_NV),
    # the mass matrix's CSR structure (mjModel.M_rowadr, M_rownnz, M_colind)
    ("m_rowadr", _I, MAX_NV), ("m_rownnz", _I, MAX_NV), ("m_colind", _I, MAX_NC),
    # the fin (hydro.Hydro.fin_args): inflow speed (m/s), rho (kg/m^3), span, half chord (m), lift and reactive scales
    ("inflow", _F), ("rho", _F), ("span", _F), ("half_chord", _F), ("lift_scale", _F), ("reactive_scale", _F),
    ("dt", _F),  # physics step (s)
    ("buoyancy", _F, MAX_BUOY),  # rho V g per buoyant geom (N)
    ("am_mass", _F, (MAX_BUOY, 3)), ("am_inertia", _F, (MAX_BUOY, 3)),  # added mass (kg), inertia (kg m^2), body axes
    # the hull's ellipsoid fluid model (Hydro.fluid_*): geoms, their bodies, semi-axes (m), geom_fluid rows,
    # rho (kg/m^3), viscosity (Pa s), wind (m/s, world); the geom object type (mjOBJ_GEOM)
    ("nfluid", _I), ("geom_objtype", _I),
    ("fluid_geoms", _I, MAX_FLUID), ("fluid_bodies", _I, MAX_FLUID),
    ("fluid_semi", _F, (MAX_FLUID, 3)), ("fluid_coef", _F, (MAX_FLUID, 12)),
    ("fluid_rho", _F), ("fluid_beta", _F), ("wind", _F, 3),
])

_compiled: dict = {}
# The native registry mirror: rows [m_ptr, MODEL record addr, last addr]; header
# [count, fallback callback address (0 = none), then the addresses of mj_objectVelocity, mj_solveM,
# mj_factorM].
_LIB_FUNCTIONS = ("mj_objectVelocity", "mj_solveM", "mj_factorM")
_TABLE = np.zeros((CAPACITY, 3), dtype=np.int64)
_HEAD = np.zeros(2 + len(_LIB_FUNCTIONS), dtype=np.int64)


if numba is not None:
    publish("robofish_native_table", _TABLE)
    publish("robofish_native_head", _HEAD)
    _table_address = symbol_address("robofish_native_table")
    _head_address = symbol_address("robofish_native_head")

    # The cores of hydro_core, compiled from their own source (one implementation of each law).
    fin_normal_force_core = numba.njit(cache=True)(hydro_core.fin_normal_force_core)
    lighthill_coefficients = numba.njit(cache=True)(hydro_core.lighthill_coefficients)
    fin_forces_core = jit_same_source(
        hydro_core.fin_forces_core, fin_normal_force_core=fin_normal_force_core, lighthill_coefficients=lighthill_coefficients
    )

    add_wrench_core = numba.njit(cache=True)(hydro_core.add_wrench_core)
    normal_jacobian_core = numba.njit(cache=True)(hydro_core.normal_jacobian_core)
    wrench_to_qfrc_core = numba.njit(cache=True)(hydro_core.wrench_to_qfrc_core)
    add_local_wrench_core = jit_same_source(hydro_core.add_local_wrench_core, add_wrench_core=add_wrench_core)
    added_mass_core = jit_same_source(hydro_core.added_mass_core, add_local_wrench_core=add_local_wrench_core)
    ellipsoid_fluid_core = numba.njit(cache=True)(hydro_core.ellipsoid_fluid_core)
    add_lower_csr = numba.njit(cache=True)(hydro_core.add_lower_csr)
    added_mass_scratch_size = numba.njit(cache=True)(hydro_core.added_mass_scratch_size)

    @numba.njit(cache=True)
    def added_mass_kernel(m, d, prm, fns, W):
        """Added mass into mjData.M (refactorised) and its explicit terms into the bodies' spatial forces W
        (nbody, 6): as hydro.Hydro.add_added_mass. ``prm``: the model's (1,) MODEL record."""
        p = prm[0]
        nv = p.nv
        nb = p.nbody
        qvel = numba.carray(as_voidptr(load_i64(d + p.qvel)), (nv,), np.float64)
        M = numba.carray(as_voidptr(load_i64(d + p.M)), (p.nc,), np.float64)
        cdof = numba.carray(as_voidptr(load_i64(d + p.cdof)), (nv, 6), np.float64)
        cdof_dot = numba.carray(as_voidptr(load_i64(d + p.cdof_dot)), (nv, 6), np.float64)
        cvel = numba.carray(as_voidptr(load_i64(d + p.cvel)), (nb, 6), np.float64)
        subtree_com = numba.carray(as_voidptr(load_i64(d + p.subtree_com)), (nb, 3), np.float64)
        xmat = numba.carray(as_voidptr(load_i64(d + p.xmat)), (nb, 9), np.float64)
        geom_xpos = numba.carray(as_voidptr(load_i64(d + p.geom_xpos)), (p.ngeom, 3), np.float64)
        ns = added_mass_scratch_size(nb)
        work = np.zeros(ns + nv * nv)  # the core's scratch, then A
        A = work[ns:].reshape(nv, nv)
        added_mass_core(cdof, cdof_dot, cvel, subtree_com, xmat, geom_xpos, qvel, p.body_parentid[:nb],
                        p.body_rootid[:nb], p.body_dofadr[:nb], p.body_dofnum[:nb], p.dof_bodyid[:nv],
                        p.dof_parentid[:nv], p.geoms, p.bodies, p.am_mass, p.am_inertia, p.kirchhoff, p.nbuoy,
                        work[:ns], W, A)
        add_lower_csr(M, A, p.m_rowadr[:nv], p.m_rownnz[:nv], p.m_colind[:p.nc])
        call_passive(fns[2], m, d)  # mj_factorM(m, d): void(m, d), the same signature

    @numba.njit(cache=True)
    def hull_fluid_kernel(m, d, prm, fns, s, W, subtree_com):
        """The hull's ellipsoid fluid forces into the bodies' spatial forces W: as the loop in hydro.Hydro.apply.

        ``s``: scratch of at least 12 (local velocity 0:6, local torque and force 6:12)."""
        p = prm[0]
        geom_xpos = numba.carray(as_voidptr(load_i64(d + p.geom_xpos)), (p.ngeom, 3), np.float64)
        geom_xmat = load_i64(d + p.geom_xmat)
        sp = s.ctypes.data
        wx, wy, wz = p.wind[0], p.wind[1], p.wind[2]
        root = p.body_rootid[:p.nbody]
        for k in range(p.nfluid):
            g = p.fluid_geoms[k]
            call_objvel(fns[0], m, d, p.geom_objtype, g, sp, 1)
            R = numba.carray(as_voidptr(geom_xmat + 72 * g), (9,), np.float64)
            for c in range(3):  # minus the wind in geom axes, R^T wind
                s[3 + c] -= R[c] * wx + R[3 + c] * wy + R[6 + c] * wz
            for i in range(6, 12):
                s[i] = 0.0
            ellipsoid_fluid_core(s[0:6], p.fluid_semi[k], p.fluid_coef[k], p.fluid_rho, p.fluid_beta, s[6:12])
            add_local_wrench_core(W, p.fluid_bodies[k], geom_xpos[g], R, s[6:12], subtree_com, root)

    @numba.njit(cache=True)
    def effective_masses(m, d, p, site_xpos, cdof, subtree_com, nx, ny, nz, f_solvem, work, out):
        """1 / (a^T M^-1 a), a = J_site^T n (kg), at the fin centre and trailing edge into ``out`` (2,): as
        hydro.Hydro.effective_mass. ``p``: the MODEL record; ``work``: scratch of at least 4 nv."""
        nv, nb = p.nv, p.nbody
        a = work[0:2 * nv]
        x = work[2 * nv:4 * nv]
        for k in range(2):
            site = p.fin_centre if k == 0 else p.fin_te
            normal_jacobian_core(cdof, subtree_com, p.body_rootid[:nb], p.body_parentid[:nb], p.body_dofadr[:nb],
                                 p.body_dofnum[:nb], p.dof_parentid[:nv], p.fin_site_bodies[k], site_xpos[site],
                                 nx, ny, nz, a[k * nv:(k + 1) * nv])
        call_solvem(f_solvem, m, d, x.ctypes.data, a.ctypes.data, 2)
        for k in range(2):
            dot = 0.0
            for j in range(nv):
                dot += a[k * nv + j] * x[k * nv + j]
            out[k] = 1.0 / max(dot, 1e-12)

    @numba.njit(cache=True)
    def apply_kernel(m, d, prm, out, fns):
        """Add added mass, the hull's fluid forces, buoyancy and fin forces to the mjData at address d.

        The same steps as hydro.Hydro.apply: added mass, hull fluid forces, buoyancy per geom, fin-centre and
        trailing-edge velocities, fin_forces_core, lift and reactive force at the fin centre with the reactive
        force's moment about it; every force into one spatial force per body, mapped to qfrc_passive once at
        the end. ``prm``: the model's (1,) MODEL record. Writes the read-out into ``out`` (hydro_core.LAST_SIZE,).
        """
        p = prm[0]
        nv = p.nv
        nb = p.nbody
        # scratch: the hull kernel's 0:12, v_centre 12:18, v_te 18:24, fin read-out 24:35, effective masses
        # 35:37, their work 37:37 + 4 nv, then W (nbody, 6)
        nw = 37 + 4 * nv
        s = np.zeros(nw + 6 * nb)
        W = s[nw:].reshape(nb, 6)
        sp = s.ctypes.data
        subtree_com = numba.carray(as_voidptr(load_i64(d + p.subtree_com)), (nb, 3), np.float64)
        root = p.body_rootid[:nb]
        if p.added_mass != 0:
            added_mass_kernel(m, d, prm, fns, W)
        if p.nfluid > 0:
            hull_fluid_kernel(m, d, prm, fns, s, W, subtree_com)
        site_xpos = numba.carray(as_voidptr(load_i64(d + p.site_xpos)), (max(p.fin_centre, p.fin_te) + 1, 3),
                                 np.float64)
        cdof = numba.carray(as_voidptr(load_i64(d + p.cdof)), (nv, 6), np.float64)
        site_xmat = load_i64(d + p.site_xmat)
        geom_xpos = numba.carray(as_voidptr(load_i64(d + p.geom_xpos)), (p.ngeom, 3), np.float64)
        xmat = load_i64(d + p.xmat)
        for k in range(p.nbuoy):
            add_wrench_core(W, p.bodies[k], geom_xpos[p.geoms[k]], 0.0, 0.0, p.buoyancy[k], 0.0, 0.0, 0.0,
                            subtree_com, root)
        fc = p.fin_centre
        te = p.fin_te
        call_objvel(fns[0], m, d, p.objtype, fc, sp + 8 * 12, 0)
        call_objvel(fns[0], m, d, p.objtype, te, sp + 8 * 18, 0)
        fin_xmat = numba.carray(as_voidptr(site_xmat + 72 * fc), (9,), np.float64)
        head_xmat = numba.carray(as_voidptr(xmat + 72 * p.head), (9,), np.float64)
        effective_masses(m, d, p, site_xpos, cdof, subtree_com, fin_xmat[1], fin_xmat[4], fin_xmat[7], fns[1],
                         s[37:nw], s[35:37])
        r = s[24:35]
        fin_forces_core(
            fin_xmat, head_xmat, s[15:18], s[21:24], r, p.fixed != 0,
            p.inflow, p.rho, p.span, p.half_chord, p.lift_scale, p.reactive_scale, p.dt, s[35], s[36],
        )
        pc = site_xpos[fc]
        # lift + reactive at the fin centre, plus the reactive force's moment (arm x F)
        ax, ay, az = site_xpos[te, 0] - pc[0], site_xpos[te, 1] - pc[1], site_xpos[te, 2] - pc[2]
        add_wrench_core(W, p.fin_body, pc, r[0] + r[3], r[1] + r[4], r[2] + r[5], ay * r[5] - az * r[4],
                        az * r[3] - ax * r[5], ax * r[4] - ay * r[3], subtree_com, root)
        qfrc = numba.carray(as_voidptr(load_i64(d + p.qfrc_passive)), (nv,), np.float64)
        wrench_to_qfrc_core(W, cdof, p.body_parentid[:nb], p.dof_bodyid[:nv], qfrc)
        for i in range(11):
            out[i] = r[i]
        counters = out.ctypes.data + 8 * 11  # evaluations, then those the limiter capped: threads share them
        atomic_add_f64(counters, 1.0)
        if r[10] > 1.0:
            atomic_add_f64(counters + 8, 1.0)

    @numba.njit(cache=True)
    def dispatch(m, d, table_addr, head_addr):
        """Run the kernel if model m is in the table, else the fallback callback (if any)."""
        head = numba.carray(as_voidptr(head_addr), (2 + len(_LIB_FUNCTIONS),), np.int64)
        table = numba.carray(as_voidptr(table_addr), (CAPACITY, 3), np.int64)
        for i in range(head[0]):
            if table[i, 0] == m:
                prm = numba.carray(as_voidptr(table[i, 1]), (1,), MODEL)
                out = numba.carray(as_voidptr(table[i, 2]), (hydro_core.LAST_SIZE,), np.float64)
                apply_kernel(m, d, prm, out, head[2:])
                return
        if head[1] != 0:
            call_passive(head[1], m, d)


def _passive(m_ptr, d_ptr):
    """The passive callback: the table lookup of :func:`dispatch` (compiled as a cached cfunc by _build)."""
    dispatch(ptr_as_int(m_ptr), ptr_as_int(d_ptr), _table_address(), _head_address())


if numba is not None:
    _HERE = Path(__file__).resolve().parent
    drop_stale_cache("robofish_native.stamp",
                     [_HERE.parent / "hydro_core.py", _HERE / "_ffi.py", _HERE / "hydro_kernel.py"],
                     [fin_normal_force_core, lighthill_coefficients, fin_forces_core, add_wrench_core,
                      add_local_wrench_core, wrench_to_qfrc_core, normal_jacobian_core, added_mass_core,
                      added_mass_scratch_size, add_lower_csr, ellipsoid_fluid_core, added_mass_kernel,
                      hull_fluid_kernel, effective_masses, apply_kernel, dispatch, _passive])


def _build():
    """Load (or, the first time, compile) the cfunc and fill in the libmujoco addresses. Once per process."""
    if _compiled:
        return _compiled
    require()
    # cache=True: the tables are reached through process symbols (publish), so the machine code
    # holds no process-specific address and loads from numba's cache in the next process.
    passive = numba.cfunc(nbt.void(nbt.voidptr, nbt.voidptr), cache=True)(_passive)
    lib = hydro_core.mujoco_library()
    for i, name in enumerate(_LIB_FUNCTIONS):
        _HEAD[2 + i] = ctypes.cast(getattr(lib, name), ctypes.c_void_p).value
    _compiled.update(passive=passive)
    return _compiled


def callback():
    """The native passive callback (``numba`` cfunc ``.ctypes`` object), compiled once per process."""
    return _build()["passive"].ctypes


def callback_address() -> int:
    """Address of the native passive callback."""
    return int(_build()["passive"].address)


def kernel_args(h) -> np.ndarray:
    """The (1,) MODEL record of a :class:`robofish_mj.hydro.Hydro`: the constants the kernel reads."""
    o = h.offsets
    ids = h.ids
    nb = len(h.geoms)
    if nb > MAX_BUOY:
        raise ValueError(f"native callback supports at most {MAX_BUOY} buoyant geoms, model has {nb}")
    if h.nv > MAX_NV:
        raise ValueError(f"native callback supports at most {MAX_NV} degrees of freedom, model has {h.nv}")
    if h.nbody > MAX_BODY:
        raise ValueError(f"native callback supports at most {MAX_BODY} bodies, model has {h.nbody}")
    fixed, inflow_speed, rho, span, half_chord, lift_scale, reactive_scale = h.fin_args
    prm = np.zeros(1, dtype=MODEL)
    p = prm[0]  # a view: writes go into prm
    for name in ("qfrc_passive", "site_xpos", "site_xmat", "geom_xpos", "xmat", "qvel", "M", "geom_xmat", "cdof",
                 "cdof_dot", "cvel", "subtree_com"):
        p[name] = o[name]
    p["fin_centre"], p["fin_te"], p["head"], p["fin_body"] = ids.fin_centre, ids.fin_te, ids.head, ids.fin_body
    p["objtype"], p["fixed"] = h.site_objtype, 1 if fixed else 0
    p["fin_site_bodies"] = h.site_bodyid[ids.fin_centre], h.site_bodyid[ids.fin_te]
    p["nbuoy"], p["nv"], p["added_mass"], p["nc"] = nb, h.nv, 1 if h.am_on else 0, h.nC
    p["geoms"][:nb], p["bodies"][:nb], p["kirchhoff"][:nb] = h.geoms, h.bodies, h.am_kirchhoff
    p["m_rowadr"][:h.nv], p["m_rownnz"][:h.nv], p["m_colind"][:h.nC] = h.m_rowadr, h.m_rownnz, h.m_colind
    p["nbody"], p["ngeom"] = h.nbody, h.ngeom
    for name, a in zip(("body_parentid", "body_rootid", "body_dofadr", "body_dofnum", "dof_bodyid", "dof_parentid"),
                       h.tree):
        p[name][:len(a)] = a
    p["inflow"], p["rho"], p["span"], p["half_chord"] = inflow_speed, rho, span, half_chord
    p["lift_scale"], p["reactive_scale"], p["dt"] = lift_scale, reactive_scale, h.dt
    p["buoyancy"][:nb] = h.buoyancy
    p["am_mass"][:nb], p["am_inertia"][:nb] = h.am_mass, h.am_inertia
    nf = len(h.fluid_geoms)
    if nf > MAX_FLUID:
        raise ValueError(f"native callback supports at most {MAX_FLUID} fluid geoms, model has {nf}; "
                         "set fluid.hull_forces='mujoco' for this model")
    p["nfluid"], p["geom_objtype"] = nf, h.geom_objtype
    p["fluid_geoms"][:nf], p["fluid_bodies"][:nf] = h.fluid_geoms, h.fluid_bodies
    p["fluid_semi"][:nf], p["fluid_coef"][:nf] = h.fluid_semi, h.fluid_coef
    p["fluid_rho"], p["fluid_beta"], p["wind"] = h.fluid_rho, h.fluid_beta, h.wind
    return prm


def register(h) -> None:
    """Add a Hydro to the native table (call under ``hydro._REG_LOCK``)."""
    _build()
    prm = kernel_args(h)
    h._native_arrays = (prm,)  # kept alive with the Hydro: its address is in the table
    n = int(_HEAD[0])
    for i in range(n):
        if _TABLE[i, 0] == h.address:
            return
    if n >= CAPACITY:
        raise RuntimeError(f"more than {CAPACITY} models installed natively at once; leave some installed() blocks")
    _TABLE[n] = (h.address, prm.ctypes.data, h.last.ctypes.data)
    _HEAD[0] = n + 1


def unregister(h) -> None:
    """Remove a Hydro from the native table (call under ``hydro._REG_LOCK``)."""
    n = int(_HEAD[0])
    for i in range(n):
        if _TABLE[i, 0] == h.address:
            # keep the rows 0..n-2 valid at every instant: move the last row here first
            _TABLE[i] = _TABLE[n - 1]
            _HEAD[0] = n - 1
            _TABLE[n - 1] = 0
            return


def set_fallback(address: int | None) -> None:
    """Callback the native one calls for models not in its table (0/None = nothing)."""
    _HEAD[1] = int(address or 0)
