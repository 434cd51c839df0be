"""Batch scaling of ``robofish_mj.openloop.simulate_batch`` (mujoco.rollout with the native hydrodynamics callback):
the same batch on 1 and on 2 threads, alternately, several rounds, medians and the median ratio.

The control, in the same rounds: bare MuJoCo (the default fish with no callback, its own fluid step) through
``mujoco.rollout`` on the same numbers of threads and fish. It is what this machine gives MuJoCo alone; the
callback's path cannot scale better than the cores it gets, so the two ratios are read side by side.

Timed: the rollout alone (``FishRun.trajectory.wall_time_s`` x nbatch: simulate's own timer around
``rollout.rollout``), not the model compilation or the trajectory reconstruction after it. Fish: the
default params, forward gait, amplitude scales spread over [0.6, 1.4] (so no two fish are the same run).

    .venv/bin/python benchmarks/batch_scaling.py [--fish 8,16] [--duration 1] [--repeats 3] [--threads 1,2]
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fish", default="8,16", help="batch sizes, comma-separated")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per fish")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", default="1,2")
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
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
