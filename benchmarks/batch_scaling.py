"""Batch scaling of ``robofish_mj.openloop.simulate_batch`` (mujoco.rollout with the native hydrodynamics callback):
the same batch on 1 and on 2 threads, alternately, several rounds, medians and the median ratio.

The control, in the same rounds: bare MuJoCo (the default fish with no callback, its own fluid step) through
``mujoco.rollout`` on the same numbers of threads and fish. It is what this machine gives MuJoCo alone; the
callback's path cannot scale better than the cores it gets, so the two ratios are read side by side.

``--processes S`` adds the machine's own ceiling, with no threads in it: bare MuJoCo's one-thread rollout in one
process for S seconds, then in two processes started together, each for S seconds; their combined steps/s over
the lone one's, alternately, ``--repeats`` rounds.

Timed: the rollout alone (``FishRun.trajectory.wall_time_s`` x nbatch: simulate's own timer around
``rollout.rollout``), not the model compilation or the trajectory reconstruction after it. Fish: the
default params, forward gait, amplitude scales spread over [0.6, 1.4] (so no two fish are the same run).

    .venv/bin/python benchmarks/batch_scaling.py [--fish 8,16] [--duration 1] [--repeats 3] [--threads 1,2]
        [--processes SECONDS]
"""

from __future__ import annotations

import argparse
import os
import statistics

import numpy as np

from robofish_mj import openloop
from robofish_mj.commands.bench import _rollout_rate, _rollout_setup


def rollout_wall(nfish: int, duration: float, nthread: int) -> float:
    runs = openloop.simulate_batch(amplitude_scales=list(np.linspace(0.6, 1.4, nfish)), duration=duration, nthread=nthread)
    return runs[0].trajectory.wall_time_s * nfish


def bare_wall(setup, nfish: int, nthread: int) -> float:
    """Wall time of bare MuJoCo's rollout (no callback) of ``nfish`` copies of the forward swim."""
    m, _, state, ctrl = setup
    return nfish * ctrl.shape[0] / _rollout_rate(m, state, ctrl, nfish=nfish, nthread=nthread, repeats=1)


def _bare_process(seconds: float, start, out) -> None:
    """One process: bare MuJoCo's one-thread rollout, repeated for ``seconds`` after ``start`` is set; steps/s to out."""
    import time

    m, _, state, ctrl = _rollout_setup(nstep=2000)
    _rollout_rate(m, state, ctrl[:100], repeats=1)  # warm
    start.wait()
    t0, n = time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        _rollout_rate(m, state, ctrl, repeats=1)
        n += ctrl.shape[0]
    out.put(n / (time.perf_counter() - t0))


def process_ceiling(seconds: float, nproc: int) -> float:
    """Combined steps/s of ``nproc`` bare-MuJoCo processes run together (each started, warmed, then released)."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    start, out = ctx.Event(), ctx.Queue()
    procs = [ctx.Process(target=_bare_process, args=(seconds, start, out)) for _ in range(nproc)]
    for pr in procs:
        pr.start()
    start.set()
    rates = [out.get() for _ in procs]
    for pr in procs:
        pr.join()
    return sum(rates)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fish", default="8,16", help="batch sizes, comma-separated")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per fish")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--processes", type=float, default=0.0, metavar="SECONDS",
                    help="also measure 1 against 2 bare-MuJoCo processes, SECONDS each (0: skip)")
    a = ap.parse_args()
    threads = [int(x) for x in a.threads.split(",")]
    rollout_wall(2, 0.01, threads[-1])  # warm: models, numba cache
    setup = _rollout_setup(nstep=round(a.duration / 1e-3))
    load0 = os.getloadavg()[0]
    print(f"openloop.simulate_batch rollout, {a.duration:g} s per fish at 1 ms, median of {a.repeats} alternating rounds; "
          f"control: bare MuJoCo's rollout in the same rounds; {os.cpu_count()} cores, load average {load0:.1f} at start")
    print(f"{'fish':>5s} {'run':>8s} " + " ".join(f"{f'{n} thr steps/s':>16s}" for n in threads)
          + f" {'ratio':>7s} {'rounds':>30s}")
    for nfish in [int(x) for x in a.fish.split(",")]:
        walls = {(kind, n): [] for kind in ("fish", "bare") for n in threads}
        for _ in range(a.repeats):
            for n in threads:
                walls["fish", n].append(rollout_wall(nfish, a.duration, n))
                walls["bare", n].append(bare_wall(setup, nfish, n))
        steps = nfish * round(a.duration / 1e-3)
        for kind, label in (("fish", "callback"), ("bare", "bare")):
            rates = {n: steps / statistics.median(walls[kind, n]) for n in threads}
            ratios = [w1 / w2 for w1, w2 in zip(walls[kind, threads[0]], walls[kind, threads[-1]])]
            print(f"{nfish:5d} {label:>8s} " + " ".join(f"{rates[n]:16.0f}" for n in threads)
                  + f" {statistics.median(ratios):7.2f} {' '.join(f'{r:.2f}' for r in ratios):>30s}")
    if a.processes > 0:
        n = threads[-1]
        rounds = [(process_ceiling(a.processes, 1), process_ceiling(a.processes, n)) for _ in range(a.repeats)]
        ratios = [many / one for one, many in rounds]
        print(f"machine ceiling, bare MuJoCo in 1 against {n} processes ({a.processes:g} s each): "
              f"{statistics.median([o for o, _ in rounds]):.0f} against {statistics.median([x for _, x in rounds]):.0f} "
              f"steps/s, ratio {statistics.median(ratios):.2f} (rounds {' '.join(f'{r:.2f}' for r in ratios)})")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
