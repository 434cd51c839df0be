"""Stepping rates of the library's paths as ratios to bare MuJoCo, for comparing two trees.

Measured in one process, in alternating rounds (best of each), on the default fish:

* bare: ``mujoco.rollout`` of the forward gait's controls, no callback (the unit);
* swim: the open-loop forward swim of ``robofish swim`` (20 s);
* batch: 8 forward swims in one batch on one thread (5 s each);
* p2: the closed loop tracking P2 for 20 s (the compiled loop where numba is present).

Each figure is simulated seconds per wall second over bare MuJoCo's. The script runs on this
tree and on older ones (before the open loop became ``robofish_mj.openloop``), so the same
numbers can be taken for two checkouts one after the other:

    PYTHONPATH=/path/to/other/checkout .venv/bin/python benchmarks/plant_rates.py [--rounds 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

from robofish_mj.commands.bench import _rollout_rate, _rollout_setup  # the same bare rollout as robofish bench
from robofish_mj.params import DEFAULT

try:  # this tree
    from robofish_mj import experiments as _runs
    from robofish_mj import openloop as _open

    _swim, _batch = _open.simulate, _open.simulate_batch
except ImportError:  # older trees
    from robofish_mj import batch as _oldbatch
    from robofish_mj import closedloop as _runs  # type: ignore[no-redef]
    from robofish_mj import swim as _oldswim

    _swim, _batch = _oldswim.simulate, _oldbatch.simulate


def bare_rate(duration_s: float) -> float:
    """Simulated s per wall s of bare MuJoCo (rollout, no callback) swimming the forward gait."""
    m, p, state, ctrl = _rollout_setup(DEFAULT, nstep=int(round(duration_s / DEFAULT.timestep)))
    return _rollout_rate(m, state, ctrl, repeats=1) * p.timestep


def swim_rate(duration_s: float) -> float:
    t0 = time.perf_counter()
    _swim(DEFAULT, gait="forward", duration=duration_s)
    return duration_s / (time.perf_counter() - t0)


def batch_rate(nfish: int, duration_s: float) -> float:
    t0 = time.perf_counter()
    _batch(DEFAULT, gaits=["forward"] * nfish, duration=duration_s, nthread=1)
    return nfish * duration_s / (time.perf_counter() - t0)


def p2_rate(duration_s: float) -> float:
    res = _runs.run_track("p2", duration=duration_s)
    return duration_s / res.wall_time_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if a.rounds < 1:
        ap.error("--rounds must be >= 1")
    runs = {"bare": lambda: bare_rate(10.0), "swim": lambda: swim_rate(20.0), "batch": lambda: batch_rate(8, 5.0),
            "p2": lambda: p2_rate(20.0)}
    best = {k: 0.0 for k in runs}
    for _ in range(a.rounds):
        for k, f in runs.items():
            best[k] = max(best[k], f())
    out = {"sim_s_per_wall_s": best, "x_bare": {k: best[k] / best["bare"] for k in runs},
           "tree": _runs.__file__.rsplit("/robofish_mj/", 1)[0]}
    if a.json:
        print(json.dumps(out))
        return
    print(f"tree {out['tree']}; best of {a.rounds} alternating rounds")
    for k in runs:
        print(f"{k:>6}: {best[k]:8.2f} sim s / wall s = {out['x_bare'][k]:5.2f} x bare")


if __name__ == "__main__":
    main()
