"""Evaluations per second of the execution backends: local threads and Ray tasks, 1 and 2 workers.

One evaluation is one open-loop forward swim from rest (``execution.Job``, the
default fish at a spread of frequencies and amplitude scales), the unit of
``robofish sweep`` and ``robofish optimize``. Each configuration runs the same
jobs after a warm-up batch (worker start, numba cache load); the best of
``--repeats`` runs is kept (this machine's speed drifts), and the runs of the
configurations alternate. Ray's start-up (``ray.init``) is reported apart: on
a cluster it is paid once per command. Every configuration's summaries are
checked equal to the first's (wall times aside).

    .venv/bin/python benchmarks/backend_scaling.py [--jobs 16] [--duration 2] [--repeats 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import time

from robofish_mj import execution
from robofish_mj.commands import sweep
from robofish_mj.commands.bench import machine


def _jobs(n: int) -> list:
    freqs = [1.5 + 2.0 * i / max(1, n // 4 - 1) for i in range(max(1, n // 4))]
    pts = sweep.plan(frequencies=freqs, amplitude_scales=[0.6, 0.8, 1.0, 1.2])
    return sweep.jobs(pts)[:n]


def _strip(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def _same(a: list[dict], b: list[dict]) -> bool:
    return all(x.keys() == y.keys() and all(x[k] == y[k] or (x[k] != x[k] and y[k] != y[k]) for k in x)
               for x, y in zip(_strip(a), _strip(b)))


def main() -> None:
    import ray

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=16, help="swims per run (default 16)")
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per swim (default 2)")
    ap.add_argument("--repeats", type=int, default=3, help="runs per configuration; the best is kept (default 3)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    jobs = _jobs(a.jobs)
    results, reference = {}, None

    def timed(backend) -> float:
        nonlocal reference
        t0 = time.perf_counter()
        rows = backend.run(jobs, duration=a.duration)
        wall = time.perf_counter() - t0
        reference = reference or rows
        if not _same(rows, reference):
            raise SystemExit(f"{backend.name} x{backend.workers}: results differ from the first configuration")
        return wall

    for workers in (1, 2):
        local = execution.LocalBackend(threads=workers)
        timed(local)  # warm-up: numba cache, model compilation paths
        t0 = time.perf_counter()
        ray.init(address="local", num_cpus=workers, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
        init_s = time.perf_counter() - t0
        remote = execution.RayBackend()
        t0 = time.perf_counter()
        timed(remote)  # warm-up: worker processes start, import, load the numba cache
        warm_s = time.perf_counter() - t0
        best = {"local": math.inf, "ray": math.inf}
        for _ in range(a.repeats):
            best["local"] = min(best["local"], timed(local))
            best["ray"] = min(best["ray"], timed(remote))
        remote.close()
        ray.shutdown()
        for name in ("local", "ray"):
            results[f"{name}_{workers}"] = {"backend": name, "workers": workers, "wall_s": best[name],
                                            "evaluations_per_s": len(jobs) / best[name]}
        results[f"ray_{workers}"].update(init_s=init_s, first_run_s=warm_s)
    out = {"machine": machine(), "jobs": len(jobs), "duration_s": a.duration, "repeats": a.repeats, "results": results,
           "scaling": {name: results[f"{name}_2"]["evaluations_per_s"] / results[f"{name}_1"]["evaluations_per_s"]
                       for name in ("local", "ray")},
           "ray_over_local": {w: results[f"ray_{w}"]["evaluations_per_s"] / results[f"local_{w}"]["evaluations_per_s"]
                              for w in (1, 2)}}
    if a.json:
        print(json.dumps(out, indent=2))
        return
    mc = out["machine"]
    print(f"machine: {mc['cpu']}, {mc['cores']} cores; {len(jobs)} swims of {a.duration:g} s, best of {a.repeats}")
    for r in results.values():
        extra = f"  (ray.init {r['init_s']:.1f} s, first run {r['first_run_s']:.1f} s)" if r["backend"] == "ray" else ""
        print(f"{r['backend']:>6} x{r['workers']}: {r['evaluations_per_s']:6.2f} evaluations/s ({r['wall_s']:.2f} s){extra}")
    print(f"2 vs 1 worker: local {out['scaling']['local']:.2f}x, ray {out['scaling']['ray']:.2f}x; "
          f"ray / local: {out['ray_over_local'][1]:.2f} (1 worker), {out['ray_over_local'][2]:.2f} (2 workers)")


if __name__ == "__main__":
    main()
