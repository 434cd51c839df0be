"""What added mass costs: step rate with ``fluid.added_mass`` on against off, same integrator.

Same model file, same integrator and step (the defaults: implicitfast, 1 ms), native (numba)
hydrodynamics callback both ways, open-loop forward swim from rest stepped with
``mujoco.rollout`` on one thread (no Python per step), as ``step_rate.py``. The two runs
alternate ``--repeats`` times in one process and the best of each is kept (the machine's speed
drifts); the ratio on/off is the figure, by wall clock and by this process's CPU time (the
second is the steadier on a machine shared with other work). Bare MuJoCo (no callback) is
measured in the same rotation for scale.

``--profile`` adds where the callback's time goes, at a swimming state, in CPU µs: the whole native
callback, its added-mass kernel (``native.hydro_kernel.added_mass_kernel``) with its parts
``added_mass_core`` (all buoyant geoms), ``add_lower_csr`` and ``mj_factorM``, and its hull fluid
forces (``hull_fluid_kernel``), each called many times in a compiled (numba) loop.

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
    """numba loops that call the callback's kernel and each of its parts n times (no Python between calls)."""
    import numba

    from robofish_mj.native._ffi import call_passive
    from robofish_mj.native.hydro_kernel import (add_lower_csr, added_mass_core, added_mass_kernel, apply_kernel,
                                                 hull_fluid_kernel)

    @numba.njit
    def whole(n, m, d, prm, out, fns):
        for _ in range(n):
            apply_kernel(m, d, prm, out, fns)

    @numba.njit
    def kernel(n, m, d, prm, fns, W):
        for _ in range(n):
            added_mass_kernel(m, d, prm, fns, W)

    @numba.njit
    def hull(n, m, d, prm, fns, s, W, subtree_com):
        for _ in range(n):
            hull_fluid_kernel(m, d, prm, fns, s, W, subtree_com)

    @numba.njit
    def core(n, a, tree, geoms, bodies, mass, inertia, kirchhoff, scratch, W, A):
        for _ in range(n):
            added_mass_core(a[0], a[1], a[2], a[3], a[4], a[5], a[6], tree[0], tree[1], tree[2], tree[3], tree[4],
                            tree[5], geoms, bodies, mass, inertia, kirchhoff, geoms.shape[0], scratch, W, A)

    @numba.njit
    def csr(n, M, A, rowadr, rownnz, colind):
        for _ in range(n):
            add_lower_csr(M, A, rowadr, rownnz, colind)

    @numba.njit
    def factor(n, fn, m, d):  # mj_factorM(m, d)
        for _ in range(n):
            call_passive(fn, m, d)

    return whole, kernel, hull, core, csr, factor


def _table_record(m):
    """The native table's (1,) MODEL record of model m (installed)."""
    for i in range(int(hydro_kernel._HEAD[0])):
        row = hydro_kernel._TABLE[i]
        if row[0] == m._address:
            buf = (ctypes.c_char * hydro_kernel.MODEL.itemsize).from_address(int(row[1]))
            return np.frombuffer(buf, dtype=hydro_kernel.MODEL)
    raise RuntimeError("model not in the native table: install hydro with native=True first")


def profile(*, n: int = 20000) -> dict:
    """CPU µs of the native passive callback and of its parts at a swimming state (one thread).

    Each is called n times in a compiled loop (best of 5): the whole callback
    (``native.hydro_kernel.apply_kernel``, once per implicitfast step), its added-mass kernel
    (``added_mass_kernel``) and, inside that, ``added_mass_core`` (all buoyant geoms at once),
    ``add_lower_csr`` and ``mj_factorM``; its hull fluid forces (``hull_fluid_kernel``). The rest of the
    callback is buoyancy and the fin.

    Returns:
        {nbuoy, callback_us, kernel_us, added_mass_core_us, add_lower_csr_us, mj_factorM_us, parts_us
        (core + csr + factorM), other_us (kernel - parts: scratch allocation, reading pointers),
        hull_us, buoyancy_fin_us (callback - kernel - hull)}.
    """
    p = DEFAULT
    m, _, state, ctrl = _rollout_setup(p, nstep=3000)
    d = mujoco.MjData(m)
    loop_whole, loop_kernel, loop_hull, loop_core, loop_csr, loop_factor = _compiled_loops()
    with hydro.installed(m, p, native=True) as hy:
        states, _ = rollout.rollout(m, d, state, ctrl)  # swim 3 s; time the calls at that state
        mujoco.mj_setState(m, d, states[0, -1], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(m, d)
        prm = _table_record(m)
        fns = hydro_kernel._HEAD[2:].copy()
        f_factor = int(fns[hydro_kernel._LIB_FUNCTIONS.index("mj_factorM")])
        ma, da = m._address, d._address
        M0, q0 = d.M.copy(), d.qfrc_passive.copy()
        out = np.zeros(hydro.LAST_SIZE)
        s, W = np.zeros(12), np.zeros((m.nbody, 6))
        com = d.subtree_com.copy()
        timed = {
            "callback": lambda k: loop_whole(k, ma, da, prm, out, fns),  # these add to M and qfrc_passive each call
            "kernel": lambda k: loop_kernel(k, ma, da, prm, fns, W),
            "hull": lambda k: loop_hull(k, ma, da, prm, fns, s, W, com),
        }
        us = {key: _cpu_us(fn, n) for key, fn in timed.items()}
        d.M[:] = M0
        mujoco.mj_factorM(m, d)
        arrays = tuple(np.ascontiguousarray(x) for x in (d.cdof, d.cdof_dot, d.cvel, d.subtree_com, d.xmat,
                                                           d.geom_xpos, d.qvel))
        A = np.zeros((m.nv, m.nv))
        scratch = np.zeros(hydro.added_mass_scratch_size(m.nbody))
        geoms, bodies = (np.asarray(x, dtype=np.int64) for x in (hy.geoms, hy.bodies))
        core = _cpu_us(lambda k: loop_core(k, arrays, hy.tree, geoms, bodies, hy.am_mass, hy.am_inertia,
                                           hy.am_kirchhoff.astype(np.int64), scratch, W, A), n)
        Mc = d.M.copy()
        csr = _cpu_us(lambda k: loop_csr(k, Mc, A, hy.m_rowadr, hy.m_rownnz, hy.m_colind), n)
        fac = _cpu_us(lambda k: loop_factor(k, f_factor, ma, da), n)
        for key, fn in timed.items():  # once more after the parts (the machine drifts): the faster of the two
            us[key] = min(us[key], _cpu_us(fn, n))
        d.M[:], d.qfrc_passive[:] = M0, q0
    parts = core + csr + fac
    return {"nbuoy": len(hy.geoms), "callback_us": us["callback"], "kernel_us": us["kernel"],
            "added_mass_core_us": core, "add_lower_csr_us": csr, "mj_factorM_us": fac, "parts_us": parts,
            "other_us": us["kernel"] - parts, "hull_us": us["hull"],
            "buoyancy_fin_us": us["callback"] - us["kernel"] - us["hull"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nstep", type=int, default=10000, help="steps per timed rollout")
    ap.add_argument("--repeats", type=int, default=7, help="alternating rounds (best of each kept)")
    ap.add_argument("--profile", action="store_true", help="also time the callback, its added-mass kernel and their parts")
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
        print(f"profile, CPU us in compiled loops: the whole callback {pr['callback_us']:.2f} per step = added mass "
              f"{pr['kernel_us']:.2f} + hull fluid forces {pr['hull_us']:.2f} + buoyancy and fin "
              f"{pr['buoyancy_fin_us']:.2f}; added mass: added_mass_core {pr['added_mass_core_us']:.2f} "
              f"({pr['nbuoy']} geoms) + add_lower_csr {pr['add_lower_csr_us']:.2f} + mj_factorM "
              f"{pr['mj_factorM_us']:.2f} = {pr['parts_us']:.2f}; rest {pr['other_us']:.2f}")


if __name__ == "__main__":
    main()
