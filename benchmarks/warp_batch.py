"""Simulated fish-seconds per wall second of the MuJoCo Warp batch against the C batch path.

The default fish, forward gait, implicitfast at 1 ms, open loop from rest. For each
batch size N the Warp batch (``robofish_mj.warp.batch.FishBatch``: all N fish as
worlds of one model, hydrodynamics as its passive callback) steps ``--duration``
simulated seconds on the device Warp finds (``cuda`` if present, else ``cpu``;
``--device`` overrides), timed after a warm-up that compiles or loads the kernels;
the C batch (``robofish_mj.openloop.simulate_batch``: ``mujoco.rollout`` over all cores with
the native callback) swims the same N fish in the same run, its rollout time only.
Both record one sample at the end, so the figures are stepping rates.

    .venv/bin/python benchmarks/warp_batch.py [--sizes 1,4,16,...] [--duration 0.1] [--c-max 1024] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
from tqdm import tqdm

from robofish_mj import openloop
from robofish_mj import model as fishmodel
from robofish_mj.params import DEFAULT

SIZES = (1, 4, 16, 64, 256, 1024, 4096, 16384)


def warp_rate(n: int, duration: float, device: str) -> dict:
    """Fish-seconds per wall second of n forward-swimming fish on MuJoCo Warp (stepping only)."""
    from robofish_mj.warp.batch import FishBatch

    p = DEFAULT
    nstep = int(round(duration / p.timestep))
    ctrl = openloop.control_rows(fishmodel.load(p), p, "forward", nstep)[None]
    t0 = time.perf_counter()
    fb = FishBatch([p] * n, ctrl, np.zeros(n, dtype=int), record_every=nstep, device=device)
    setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    rec = fb.run()
    wall = time.perf_counter() - t0
    finite = bool(np.all(np.isfinite(rec)))
    return {"n": n, "wall_s": wall, "setup_s": setup, "fish_s_per_s": n * nstep * p.timestep / wall, "finite": finite}


def c_rate(n: int, duration: float) -> dict:
    """The same for the C batch path (rollout time over all cores, native callback)."""
    runs = openloop.simulate_batch([DEFAULT] * n, gaits="forward", duration=duration, record_every=int(round(duration / DEFAULT.timestep)))
    wall = sum(r.trajectory.wall_time_s for r in runs)  # batch splits the rollout's time evenly over the fish
    return {"n": n, "wall_s": wall, "fish_s_per_s": n * duration / wall}


def device_name(device: str) -> str:
    import warp as wp

    d = wp.get_device(device)
    return f"{d.alias} ({d.name})" if d.is_cuda else f"cpu ({platform.processor() or platform.machine()}, {os.cpu_count()} cores)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)), help="batch sizes N, comma-separated")
    ap.add_argument("--duration", type=float, default=0.1, help="simulated seconds per fish (default 0.1)")
    ap.add_argument("--c-max", type=int, default=1024, help="largest N also run on the C batch path (default 1024)")
    ap.add_argument("--device", default=None, help="Warp device (default: cuda if present, else cpu)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    import warp as wp

    from robofish_mj.warp.batch import default_device

    wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)
    device = a.device or default_device()
    sizes = [int(s) for s in a.sizes.split(",")]
    warm = time.perf_counter()
    warp_rate(1, 0.002, device)  # compiles (or loads from Warp's kernel cache) every kernel
    warm = time.perf_counter() - warm
    out = {"device": device_name(device), "c_threads": os.cpu_count(), "duration_s": a.duration,
           "warm_up_s": warm, "rows": []}
    if not a.json:
        print(f"Warp device: {out['device']}; C batch: mujoco.rollout on {out['c_threads']} threads; "
              f"{a.duration:g} s per fish; warm-up (kernel compile/load) {warm:.1f} s")
        print(f"{'N':>6} {'Warp fish-s/s':>14} {'C fish-s/s':>11} {'Warp/C':>7} {'Warp set-up s':>14}", flush=True)
    for n in tqdm(sizes, desc="warp_batch", unit="N"):
        row = {"n": n, "warp": warp_rate(n, a.duration, device)}
        if n <= a.c_max:
            row["c"] = c_rate(n, a.duration)
            row["warp_over_c"] = row["warp"]["fish_s_per_s"] / row["c"]["fish_s_per_s"]
        out["rows"].append(row)
        if not a.json:  # each row as it is measured (large N take minutes on a CPU)
            c = f"{row['c']['fish_s_per_s']:11.2f} {row['warp_over_c']:7.3f}" if "c" in row else f"{'-':>11} {'-':>7}"
            tqdm.write(f"{n:>6} {row['warp']['fish_s_per_s']:14.2f} {c} {row['warp']['setup_s']:14.1f}")
    if a.json:
        print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
