"""What added mass costs: step rate with ``fluid.added_mass`` on against off, same integrator.

Same model file, same integrator and step (the defaults: implicitfast, 1 ms), native (numba)
hydrodynamics callback both ways, open-loop forward swim from rest stepped with
``mujoco.rollout`` on one thread (no Python per step), as ``step_rate.py``. The two runs
alternate ``--repeats`` times in one process and the best of each is kept (the machine's speed
drifts); the ratio on/off is the figure, by wall clock and by this process's CPU time (the
second is the steadier on a machine shared with other work). Bare MuJoCo (no callback) is
measured in the same rotation for scale.

``--profile`` adds where the added mass's time goes, at a swimming state, in CPU µs: the whole
kernel (``native.hydro_kernel.added_mass_kernel``, once per implicitfast step) and its parts, ``mj_jac`` +
``mj_jacDot`` + ``added_mass_core`` per buoyant geom, ``add_lower_csr`` and ``mj_factorM``,
each called many times in a compiled (numba) loop.

    .venv/bin/python benchmarks/added_mass_cost.py [--nstep 10000] [--repeats 7] [--profile] [--json]
"""

from __future__ import annotations

import argparse
import ctypes
import json
import time

import mujoco
import numpy as np
from mujoco import rollout

from robofish_mj import hydro, native
from robofish_mj.native import hydro_kernel
from robofish_mj import model as fishmodel
from robofish_mj.commands.bench import _rollout_setup, machine
from robofish_mj.params import DEFAULT


def _timed_rollout(m, d, state, ctrl) -> tuple[float, float]:
    """Steps per wall second and per CPU second (this process) of one rollout of ctrl from state."""
    w0, c0 = time.perf_counter(), time.process_time()
    rollout.rollout(m, d, state, ctrl)
    n = ctrl.shape[0]
    return n / (time.perf_counter() - w0), n / max(time.process_time() - c0, 1e-9)


def rates(*, nstep: int = 10000, repeats: int = 7) -> dict:
    """Best steps/s (one thread) of added mass on / off (native callback both) and bare, alternating.

    Returns:
        {integrator, timestep_s, step_rate {on, off, bare} (wall), cpu_step_rate {on, off, bare}
        (per CPU second), ratio_on_off, cpu_ratio_on_off, cpu_us_per_step {on, off, bare},
        added_cpu_us_per_step}.
    """
    if not native.available():
        raise SystemExit("numba is needed for the native callback: pip install numba")
    p_on = DEFAULT.replace(fluid__added_mass=True)
    p_off = DEFAULT.replace(fluid__added_mass=False)
    m_on, _, s_on, ctrl = _rollout_setup(p_on, nstep=nstep)
    m_off, _, s_off, _ = _rollout_setup(p_off, nstep=nstep)
    m_bare = fishmodel.load(p_on)
    runs = {"on": (m_on, s_on), "off": (m_off, s_off), "bare": (m_bare, s_on)}
    datas = {k: mujoco.MjData(mm) for k, (mm, _) in runs.items()}
    wall = dict.fromkeys(runs, 0.0)
    cpu = dict.fromkeys(runs, 0.0)
    with hydro.installed(m_on, p_on, native=True), hydro.installed(m_off, p_off, native=True):
        _timed_rollout(m_on, datas["on"], s_on, ctrl[:500])  # warm caches
        for _ in range(max(1, int(repeats))):
            for k, (mm, st) in runs.items():
                w, c = _timed_rollout(mm, datas[k], st, ctrl)
                wall[k], cpu[k] = max(wall[k], w), max(cpu[k], c)
    us = {k: 1e6 / v for k, v in cpu.items()}
    return {"integrator": p_on.integrator, "timestep_s": p_on.timestep, "step_rate": wall, "cpu_step_rate": cpu,
            "ratio_on_off": wall["on"] / wall["off"], "cpu_ratio_on_off": cpu["on"] / cpu["off"],
            "cpu_us_per_step": us, "added_cpu_us_per_step": us["on"] - us["off"]}


def _cpu_us(fn, n: int, repeats: int = 5) -> float:
    """Best-of-``repeats`` CPU µs (this process) per call of fn(n), which makes n calls in compiled code."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.process_time()
        fn(n)
        best = min(best, (time.process_time() - t0) / n)
    return 1e6 * best


def _compiled_loops():
    """numba loops that call the kernel and each of its parts n times (no Python between calls)."""
    import numba

    from robofish_mj.native._ffi import call_passive, call_ptr5_int
    from robofish_mj.native.hydro_kernel import add_lower_csr, added_mass_core, added_mass_kernel

    @numba.njit
    def kernel(n, m, d, prm, fns):
        for _ in range(n):
            added_mass_kernel(m, d, prm, fns)

    @numba.njit
    def jac(n, fn, m, d, jacs, point, b):  # mj_jac or mj_jacDot, by address
        for _ in range(n):
            call_ptr5_int(fn, m, d, jacs[0].ctypes.data, jacs[1].ctypes.data, point.ctypes.data, b)

    @numba.njit
    def core(n, jacs, xm, mass, inertia, qvel, kirchhoff, A, f):
        for _ in range(n):
            added_mass_core(jacs[0], jacs[1], jacs[2], jacs[3], xm, mass, inertia, qvel, kirchhoff, A, f)

    @numba.njit
    def csr(n, M, A, rowadr, rownnz, colind):
        for _ in range(n):
            add_lower_csr(M, A, rowadr, rownnz, colind)

    @numba.njit
    def factor(n, fn, m, d):  # mj_factorM(m, d)
        for _ in range(n):
            call_passive(fn, m, d)

    return kernel, jac, core, csr, factor


def _table_record(m):
    """The native table's (1,) MODEL record of model m (installed)."""
    for i in range(int(hydro_kernel._HEAD[0])):
        row = hydro_kernel._TABLE[i]
        if row[0] == m._address:
            buf = (ctypes.c_char * hydro_kernel.MODEL.itemsize).from_address(int(row[1]))
            return np.frombuffer(buf, dtype=hydro_kernel.MODEL)
    raise RuntimeError("model not in the native table: install hydro with native=True first")


def profile(*, n: int = 20000) -> dict:
    """CPU µs of the added-mass kernel and of its parts at a swimming state (one thread).

    Each is called n times in a compiled loop (best of 5): the whole ``native.hydro_kernel.added_mass_kernel``
    (once per implicitfast step), and per buoyant geom ``mj_jac``, ``mj_jacDot`` and
    ``added_mass_core``, then ``add_lower_csr`` and ``mj_factorM`` once.

    Returns:
        {nbuoy, kernel_us, mj_jac_us, mj_jacDot_us, added_mass_core_us (each per call, geoms
        averaged), add_lower_csr_us, mj_factorM_us, parts_us (nbuoy (jac + jacDot + core) + csr +
        factorM), other_us (kernel - parts: scratch allocation, reading pointers)}.
    """
    p = DEFAULT
    m, _, state, ctrl = _rollout_setup(p, nstep=3000)
    d = mujoco.MjData(m)
    loop_kernel, loop_jac, loop_core, loop_csr, loop_factor = _compiled_loops()
    with hydro.installed(m, p, native=True) as hy:
        states, _ = rollout.rollout(m, d, state, ctrl)  # swim 3 s; time the calls at that state
        mujoco.mj_setState(m, d, states[0, -1], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(m, d)
        prm = _table_record(m)
        fns = hydro_kernel._HEAD[2:].copy()
        f_jac, f_jacdot, f_factor = (int(fns[hydro_kernel._LIB_FUNCTIONS.index(k)]) for k in ("mj_jac", "mj_jacDot", "mj_factorM"))
        ma, da = m._address, d._address
        M0 = d.M.copy()
        kernel = _cpu_us(lambda k: loop_kernel(k, ma, da, prm, fns), n)  # adds to M each call
        d.M[:] = M0
        mujoco.mj_factorM(m, d)
        jacs = np.zeros((4, 3, m.nv))
        A, f = np.zeros((m.nv, m.nv)), np.zeros(m.nv)
        qvel = d.qvel.copy()
        t_jac, t_dot, t_core = [], [], []
        for k, (g, b) in enumerate(zip(hy.geoms, hy.bodies)):
            pt, b = d.geom_xpos[g].copy(), int(b)
            t_jac.append(_cpu_us(lambda k_: loop_jac(k_, f_jac, ma, da, jacs[0:2], pt, b), n))
            t_dot.append(_cpu_us(lambda k_: loop_jac(k_, f_jacdot, ma, da, jacs[2:4], pt, b), n))
            xm = d.xmat[b].copy()
            t_core.append(_cpu_us(lambda k_: loop_core(k_, jacs, xm, hy.am_mass[k], hy.am_inertia[k], qvel,
                                                        bool(hy.am_kirchhoff[k]), A, f), n))
        Mc = d.M.copy()
        csr = _cpu_us(lambda k: loop_csr(k, Mc, A, hy.m_rowadr, hy.m_rownnz, hy.m_colind), n)
        fac = _cpu_us(lambda k: loop_factor(k, f_factor, ma, da), n)
        M0 = d.M.copy()  # the kernel once more after the parts (the machine drifts): the faster of the two
        kernel = min(kernel, _cpu_us(lambda k: loop_kernel(k, ma, da, prm, fns), n))
        d.M[:] = M0
    nb = len(t_jac)
    jac, jdot, core = float(np.mean(t_jac)), float(np.mean(t_dot)), float(np.mean(t_core))
    parts = nb * (jac + jdot + core) + csr + fac
    return {"nbuoy": nb, "kernel_us": kernel, "mj_jac_us": jac, "mj_jacDot_us": jdot, "added_mass_core_us": core,
            "add_lower_csr_us": csr, "mj_factorM_us": fac, "parts_us": parts, "other_us": kernel - parts}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nstep", type=int, default=10000, help="steps per timed rollout")
    ap.add_argument("--repeats", type=int, default=7, help="alternating rounds (best of each kept)")
    ap.add_argument("--profile", action="store_true", help="also time the added-mass kernel and its parts")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    a = ap.parse_args()
    if a.nstep < 100 or a.repeats < 1:
        ap.error(f"--nstep must be >= 100 and --repeats >= 1, got {a.nstep} and {a.repeats}")
    out = {"machine": machine(), **rates(nstep=a.nstep, repeats=a.repeats)}
    if a.profile:
        out["profile"] = profile()
    if a.json:
        print(json.dumps(out, indent=2))
        return
    mc, r, rc, us = out["machine"], out["step_rate"], out["cpu_step_rate"], out["cpu_us_per_step"]
    print(f"machine: {mc['cpu']}, {mc['cores']} cores; {out['integrator']}, dt = {out['timestep_s'] * 1e3:g} ms, "
          f"native callback, best of {a.repeats} alternating rollouts of {a.nstep} steps")
    for k, label in (("off", "added mass off"), ("on", "added mass on"), ("bare", "bare (no callback)")):
        print(f"{label:>20}: {r[k]:9.0f} steps/s wall, {rc[k]:9.0f} per CPU s ({us[k]:5.1f} CPU us/step)")
    print(f"ratio on / off: {out['ratio_on_off']:.2f}x wall, {out['cpu_ratio_on_off']:.2f}x CPU "
          f"(added mass costs {out['added_cpu_us_per_step']:.1f} CPU us a step)")
    if a.profile:
        pr = out["profile"]
        nb = pr["nbuoy"]
        print(f"profile, CPU us in compiled loops: added_mass_kernel {pr['kernel_us']:.2f} per step; parts: "
              f"{nb} x (mj_jac {pr['mj_jac_us']:.2f} + mj_jacDot {pr['mj_jacDot_us']:.2f} + added_mass_core "
              f"{pr['added_mass_core_us']:.2f}) + add_lower_csr {pr['add_lower_csr_us']:.2f} + mj_factorM "
              f"{pr['mj_factorM_us']:.2f} = {pr['parts_us']:.2f}; rest {pr['other_us']:.2f}")


if __name__ == "__main__":
    main()
