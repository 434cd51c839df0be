"""The hydrodynamics callback compiled with numba: the fast path of ``robofish_mj.hydro``.

Same forces as :meth:`robofish_mj.hydro.Hydro.apply` (added mass, the hull's ellipsoid
fluid forces, buoyancy -rho V g at each buoyant geom's centre, fin lift at the fin centre,
Lighthill's reactive force at the trailing edge), computed by the *same* Python source: the
scalar cores of ``hydro_core`` (``fin_forces_core``, ``fin_normal_force_core``,
``lighthill_coefficients``, ``added_mass_core``, ``ellipsoid_fluid_core``) are compiled here with ``numba.njit``. The Python
path stays the reference; ``tests/test_native.py`` checks the two agree to
round-off (ARCHITECTURE rule 12).

Layout (all compiled code is model-independent, so one compile serves every
model in the process):

* ``apply_kernel(m, d, prm, out, fns)`` -- ``njit(cache=True)``:
  reads mjData's arrays through raw pointers at the byte offsets of
  :func:`robofish_mj.hydro_core.data_field_offsets`, calls libmujoco's
  ``mj_applyFT`` / ``mj_objectVelocity`` / ``mj_jacSite`` / ``mj_solveM``
  (the effective mass of the stability limiter) through their addresses (passed in, so
  the machine code holds no process-specific constant and can be cached on disk).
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
stack-local scratch, so one model may be stepped from several threads at once
(``mujoco.rollout``); ``last`` then holds whichever thread wrote last.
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
        call_applyft,
        call_jacsite,
        call_objvel,
        call_passive,
        call_ptr5_int,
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
MAX_NC = MAX_NV * (MAX_NV + 1) // 2  # nonzeros of the lower-triangular mass matrix
_I, _F = np.int64, np.float64
# One model's constants, as the kernel reads them.
MODEL = np.dtype([
    # mjData byte offsets (data_field_offsets)
    ("qfrc_passive", _I), ("site_xpos", _I), ("site_xmat", _I), ("geom_xpos", _I), ("xmat", _I), ("qvel", _I),
    ("M", _I), ("geom_xmat", _I),
    # ids: the fin-centre and trailing-edge sites, the head and fin bodies; the sites' object type (mjOBJ_SITE)
    ("fin_centre", _I), ("fin_te", _I), ("head", _I), ("fin_body", _I), ("objtype", _I),
    ("fixed", _I),  # 1 = the fish is held (inflow instead of its own velocity)
    ("nbuoy", _I), ("nv", _I),
    ("added_mass", _I),  # 1 = added mass on
    ("nc", _I),  # nonzeros of mjData.M
    ("geoms", _I, MAX_BUOY), ("bodies", _I, MAX_BUOY),  # buoyant geoms and their bodies
    ("kirchhoff", _I, MAX_BUOY),  # per buoyant geom: 1 = the velocity-product added-mass terms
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
# [count, fallback callback address (0 = none), then the addresses of mj_applyFT, mj_objectVelocity,
# mj_jacSite, mj_solveM, mj_jac, mj_jacDot, mj_factorM].
_LIB_FUNCTIONS = ("mj_applyFT", "mj_objectVelocity", "mj_jacSite", "mj_solveM", "mj_jac", "mj_jacDot", "mj_factorM")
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

    added_mass_core = numba.njit(cache=True)(hydro_core.added_mass_core)
    ellipsoid_fluid_core = numba.njit(cache=True)(hydro_core.ellipsoid_fluid_core)
    add_lower_csr = numba.njit(cache=True)(hydro_core.add_lower_csr)

    @numba.njit(cache=True)
    def added_mass_kernel(m, d, prm, fns):
        """Added mass into mjData.M (refactorised) and its explicit terms into qfrc_passive: as
        hydro.Hydro.add_added_mass. ``prm``: the model's (1,) MODEL record."""
        p = prm[0]
        nv = p.nv
        nc = p.nc
        nb = p.nbuoy
        qfrc = numba.carray(as_voidptr(load_i64(d + p.qfrc_passive)), (nv,), np.float64)
        qvel = numba.carray(as_voidptr(load_i64(d + p.qvel)), (nv,), np.float64)
        M = numba.carray(as_voidptr(load_i64(d + p.M)), (nc,), np.float64)
        geom_xpos = load_i64(d + p.geom_xpos)
        xmat = load_i64(d + p.xmat)
        jacs = np.zeros((4, 3, nv))
        A = np.zeros((nv, nv))
        f = np.zeros(nv)
        point = np.zeros(3)
        for k in range(nb):
            g = p.geoms[k]
            b = p.bodies[k]
            gp = numba.carray(as_voidptr(geom_xpos + 24 * g), (3,), np.float64)
            point[0], point[1], point[2] = gp[0], gp[1], gp[2]
            call_ptr5_int(fns[4], m, d, jacs[0].ctypes.data, jacs[1].ctypes.data, point.ctypes.data, b)
            call_ptr5_int(fns[5], m, d, jacs[2].ctypes.data, jacs[3].ctypes.data, point.ctypes.data, b)
            xm = numba.carray(as_voidptr(xmat + 72 * b), (9,), np.float64)
            added_mass_core(jacs[0], jacs[1], jacs[2], jacs[3], xm, p.am_mass[k], p.am_inertia[k], qvel,
                            p.kirchhoff[k] != 0, A, f)
        add_lower_csr(M, A, p.m_rowadr[:nv], p.m_rownnz[:nv], p.m_colind[:nc])
        call_passive(fns[6], m, d)  # mj_factorM(m, d): void(m, d), the same signature
        for i in range(nv):
            qfrc[i] += f[i]

    @numba.njit(cache=True)
    def hull_fluid_kernel(m, d, prm, fns, s):
        """The hull's ellipsoid fluid forces into qfrc_passive: as the loop in hydro.Hydro.apply.

        ``s``: scratch of at least 21 (apply_kernel's, whose entries 21: it leaves as they are): local
        velocity 0:6, local torque and force 6:12, force 12:15, torque 15:18, point 18:21."""
        p = prm[0]
        qfrc = load_i64(d + p.qfrc_passive)
        geom_xpos = load_i64(d + p.geom_xpos)
        geom_xmat = load_i64(d + p.geom_xmat)
        sp = s.ctypes.data
        wx, wy, wz = p.wind[0], p.wind[1], p.wind[2]
        for k in range(p.nfluid):
            g = p.fluid_geoms[k]
            call_objvel(fns[1], m, d, p.geom_objtype, g, sp, 1)
            R = numba.carray(as_voidptr(geom_xmat + 72 * g), (9,), np.float64)
            for c in range(3):  # minus the wind in geom axes, R^T wind
                s[3 + c] -= R[c] * wx + R[3 + c] * wy + R[6 + c] * wz
            for i in range(6, 12):
                s[i] = 0.0
            ellipsoid_fluid_core(s[0:6], p.fluid_semi[k], p.fluid_coef[k], p.fluid_rho, p.fluid_beta, s[6:12])
            for r in range(3):
                s[12 + r] = R[3 * r] * s[9] + R[3 * r + 1] * s[10] + R[3 * r + 2] * s[11]
                s[15 + r] = R[3 * r] * s[6] + R[3 * r + 1] * s[7] + R[3 * r + 2] * s[8]
            gp = numba.carray(as_voidptr(geom_xpos + 24 * g), (3,), np.float64)
            s[18], s[19], s[20] = gp[0], gp[1], gp[2]
            call_applyft(fns[0], m, d, sp + 8 * 12, sp + 8 * 15, sp + 8 * 18, p.fluid_bodies[k], qfrc)

    @numba.njit(cache=True)
    def effective_mass(m, d, site, nx, ny, nz, nv, f_jacsite, f_solvem):
        """1 / (a^T M^-1 a), a = J_site^T n (kg): as hydro.Hydro.effective_mass."""
        jac = np.zeros(3 * nv)
        a = np.zeros(nv)
        x = np.zeros(nv)
        call_jacsite(f_jacsite, m, d, jac.ctypes.data, 0, site)
        for j in range(nv):
            a[j] = nx * jac[j] + ny * jac[nv + j] + nz * jac[2 * nv + j]
        call_solvem(f_solvem, m, d, x.ctypes.data, a.ctypes.data, 1)
        return 1.0 / max(np.dot(a, x), 1e-12)


    @numba.njit(cache=True)
    def apply_kernel(m, d, prm, out, fns):
        """Add buoyancy and fin forces to qfrc_passive of the mjData at address d.

        The same steps as hydro.Hydro.apply: added mass, buoyancy per geom, fin-centre and
        trailing-edge velocities, fin_forces_core, one mj_applyFT at the fin centre
        with the reactive force's moment about it. ``prm``: the model's (1,) MODEL record. Writes the
        read-out into ``out`` (hydro_core.LAST_SIZE,).
        """
        p = prm[0]
        # scratch: force 0:3, torque 3:6, point 6:9, v_centre 9:15, v_te 15:21, zero 21:24 (and the hull
        # kernel's 0:21 before these)
        s = np.zeros(24)
        sp = s.ctypes.data
        if p.added_mass != 0:
            added_mass_kernel(m, d, prm, fns)
        if p.nfluid > 0:
            hull_fluid_kernel(m, d, prm, fns, s)
        qfrc = load_i64(d + p.qfrc_passive)
        site_xpos = load_i64(d + p.site_xpos)
        site_xmat = load_i64(d + p.site_xmat)
        geom_xpos = load_i64(d + p.geom_xpos)
        xmat = load_i64(d + p.xmat)
        for k in range(p.nbuoy):
            g = p.geoms[k]
            b = p.bodies[k]
            gp = numba.carray(as_voidptr(geom_xpos + 24 * g), (3,), np.float64)
            s[0] = 0.0
            s[1] = 0.0
            s[2] = p.buoyancy[k]
            s[6] = gp[0]
            s[7] = gp[1]
            s[8] = gp[2]
            call_applyft(fns[0], m, d, sp, sp + 8 * 21, sp + 8 * 6, b, qfrc)
        fc = p.fin_centre
        te = p.fin_te
        call_objvel(fns[1], m, d, p.objtype, fc, sp + 8 * 9, 0)
        call_objvel(fns[1], m, d, p.objtype, te, sp + 8 * 15, 0)
        fin_xmat = numba.carray(as_voidptr(site_xmat + 72 * fc), (9,), np.float64)
        head_xmat = numba.carray(as_voidptr(xmat + 72 * p.head), (9,), np.float64)
        nx, ny, nz = fin_xmat[1], fin_xmat[4], fin_xmat[7]
        nv = p.nv
        m_c = effective_mass(m, d, fc, nx, ny, nz, nv, fns[2], fns[3])
        m_te = effective_mass(m, d, te, nx, ny, nz, nv, fns[2], fns[3])
        r = np.zeros(11)
        fin_forces_core(
            fin_xmat, head_xmat, s[12:15], s[18:21], r, p.fixed != 0,
            p.inflow, p.rho, p.span, p.half_chord, p.lift_scale, p.reactive_scale, p.dt, m_c, m_te,
        )
        pc = numba.carray(as_voidptr(site_xpos + 24 * fc), (3,), np.float64)
        pt = numba.carray(as_voidptr(site_xpos + 24 * te), (3,), np.float64)
        # one call: lift + reactive at the fin centre, plus the reactive force's moment (arm x F)
        ax, ay, az = pt[0] - pc[0], pt[1] - pc[1], pt[2] - pc[2]
        s[0] = r[0] + r[3]
        s[1] = r[1] + r[4]
        s[2] = r[2] + r[5]
        s[3] = ay * r[5] - az * r[4]
        s[4] = az * r[3] - ax * r[5]
        s[5] = ax * r[4] - ay * r[3]
        s[6] = pc[0]
        s[7] = pc[1]
        s[8] = pc[2]
        call_applyft(fns[0], m, d, sp, sp + 8 * 3, sp + 8 * 6, p.fin_body, qfrc)
        for i in range(11):
            out[i] = r[i]
        out[11] += 1.0
        if r[10] > 1.0:
            out[12] += 1.0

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
                     [fin_normal_force_core, lighthill_coefficients, fin_forces_core, added_mass_core, add_lower_csr,
                      ellipsoid_fluid_core, added_mass_kernel, hull_fluid_kernel, effective_mass, apply_kernel,
                      dispatch, _passive])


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
    fixed, inflow_speed, rho, span, half_chord, lift_scale, reactive_scale = h.fin_args
    prm = np.zeros(1, dtype=MODEL)
    p = prm[0]  # a view: writes go into prm
    for name in ("qfrc_passive", "site_xpos", "site_xmat", "geom_xpos", "xmat", "qvel", "M", "geom_xmat"):
        p[name] = o[name]
    p["fin_centre"], p["fin_te"], p["head"], p["fin_body"] = ids.fin_centre, ids.fin_te, ids.head, ids.fin_body
    p["objtype"], p["fixed"] = h.site_objtype, 1 if fixed else 0
    p["nbuoy"], p["nv"], p["added_mass"], p["nc"] = nb, h.nv, 1 if h.am_on else 0, h.nC
    p["geoms"][:nb], p["bodies"][:nb], p["kirchhoff"][:nb] = h.geoms, h.bodies, h.am_kirchhoff
    p["m_rowadr"][:h.nv], p["m_rownnz"][:h.nv], p["m_colind"][:h.nC] = h.m_rowadr, h.m_rownnz, h.m_colind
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
