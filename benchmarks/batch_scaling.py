"""Batch scaling of ``robofish_mj.openloop.simulate_batch`` (mujoco.rollout with the native hydrodynamics callback):
the same batch on 1 and on 2 threads, alternately, several rounds, medians and the median ratio.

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


def rollout_wall(nfish: int, duration: float, nthread: int) -> float:
    runs = openloop.simulate_batch(amplitude_scales=list(np.linspace(0.6, 1.4, nfish)), duration=duration, nthread=nthread)
    return runs[0].trajectory.wall_time_s * nfish


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fish", default="8,16", help="batch sizes, comma-separated")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per fish")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", default="1,2")
    a = ap.parse_args()
    threads = [int(x) for x in a.threads.split(",")]
    rollout_wall(2, 0.01, threads[-1])  # warm: models, numba cache
    load0 = os.getloadavg()[0]
    print(f"openloop.simulate_batch rollout, {a.duration:g} s per fish at 1 ms, median of {a.repeats} alternating rounds; "
          f"{os.cpu_count()} cores, load average {load0:.1f} at start")
    print(f"{'fish':>5s} " + " ".join(f"{f'{n} thr steps/s':>16s}" for n in threads) + f" {'ratio':>7s} {'rounds':>24s}")
    for nfish in [int(x) for x in a.fish.split(",")]:
        walls = {n: [] for n in threads}
        for _ in range(a.repeats):
            for n in threads:
                walls[n].append(rollout_wall(nfish, a.duration, n))
        steps = nfish * round(a.duration / 1e-3)
        rates = {n: steps / statistics.median(w) for n, w in walls.items()}
        ratios = [w1 / w2 for w1, w2 in zip(walls[threads[0]], walls[threads[-1]])]
        print(f"{nfish:5d} " + " ".join(f"{rates[n]:16.0f}" for n in threads)
              + f" {statistics.median(ratios):7.2f} {' '.join(f'{r:.2f}' for r in ratios):>24s}")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
