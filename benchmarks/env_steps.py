"""Environment steps per second of the dm-control tasks, as a ratio to the physics' own step rate.

One environment step = one action = n_sub physics steps (control timestep 0.01 s, dt 1 ms: 10).
Measured alternately in one process, ``--repeats`` rounds, medians (this 2-core machine's speed
drifts from one minute to the next, so only ratios within a round count):

* env, fixed action: ``env.step(a)`` for ``--seconds`` simulated seconds from ``env.reset()``
  (a = [1, 0, 0, 0]: the gait at drive 1, no turn, ballast neutral): the env's whole cost;
* physics, Python loop: the same model with the same hydrodynamics callback installed, from the
  same initial state, the same controls (the rows the env planned, recorded in a first episode),
  for the same simulated time: ``ctrl[:] = row; mujoco.mj_step(m, d)`` per physics step;
* physics, native block: the same, one ``native.block.step_rows`` call per control step (the rows
  and the ``mj_step`` calls in machine code: no Python per physics step), the env's own stepper;
* env and native block in turns (``interleaved_time``): the two, timed in turns of 10 control
  steps over one episode, so both meet the same moments of the machine (its speed changes within a
  second: single rounds' ratios ranged 0.43-1.25x in one run). The env starts from its own reset, a
  few mm from the recorded start: the same work;
* bare physics: the Python loop after ``env.close()`` (no callback: context only);
* env + autopilot policy (``--autopilot``): ``tasks.run(env, tasks.autopilot_policy(env))``.

Ratios: env steps/s x n_sub over each physics rate (same simulated time, so = physics time / env time),
by the wall clock and by this thread's CPU clock (``time.thread_time``: without the time this shared
machine gave to other work).

    .venv/bin/python benchmarks/env_steps.py [--task swim] [--seconds 3] [--repeats 9] [--autopilot]
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import statistics

import mujoco
import numpy as np

from robofish_mj import tasks
from robofish_mj.commands.bench import env_load, env_rounds, env_setup, loop_time  # robofish bench's


def measure(name: str, seconds: float, repeats: int, *, legacy: bool = True, autopilot: bool = False) -> dict:
    env = env_load(name, seconds, legacy_step=legacy)
    setup = env_setup(env, seconds)
    m, n_sub, nsteps, data0, plan = setup
    # the recorded rows reproduce the env's trajectory (same physics work in every row)
    d = copy.copy(data0)
    for row in plan:
        d.ctrl[:] = row
        mujoco.mj_step(m, d)
    same = bool(np.allclose(d.qpos, env.physics.data.ptr.qpos, atol=1e-9))

    def autopilot_round(r: dict) -> None:
        ap = env_load(name, seconds, legacy_step=legacy)
        try:
            out = tasks.run(ap, tasks.autopilot_policy(ap))
            r["autopilot"] = (out.wall_time_s * nsteps / (len(out.t) - 1), math.nan)
        finally:
            ap.close()

    rounds = env_rounds(env, setup, repeats, autopilot_round if autopilot else None)
    native = bool(env.physics.hydro.native)
    env.close()
    bare = statistics.median(loop_time(m, data0, plan).wall for _ in range(repeats))
    med = {k: statistics.median(r[k][0] for r in rounds) for k in rounds[0] if k != "turns"}
    ratio = {k: statistics.median(r[k][0] / r["env"][0] for r in rounds) for k in ("loop", "block")}
    ratio_cpu = {k: statistics.median(r[k][1] / r["env"][1] for r in rounds) for k in ("loop", "block")}
    inter = [r["turns"][1][0] / r["turns"][0][0] for r in rounds]  # block / env, wall
    return dict(task=name, seconds=seconds, repeats=repeats, n_sub=n_sub, nsteps=nsteps, dt=m.opt.timestep,
                native=native, legacy_step=legacy, same_trajectory=same, wall=med, bare_wall=bare,
                ratio_to_loop=ratio["loop"], ratio_to_block=ratio["block"], rounds_to_block=[
                    r["block"][0] / r["env"][0] for r in rounds], cpu_ratio_to_loop=ratio_cpu["loop"],
                cpu_ratio_to_block=ratio_cpu["block"], interleaved_to_block=statistics.median(inter),
                rounds_interleaved=inter,
                load=os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan"))


def report(r: dict) -> None:
    n, ns, dt = r["nsteps"], r["n_sub"], r["dt"]
    print(f"task {r['task']}, {r['seconds']:g} s ({n} env steps of {ns} physics steps of {dt * 1e3:g} ms), "
          f"median of {r['repeats']} alternating rounds; callback: {'native' if r['native'] else 'python'}; "
          f"legacy_step={r['legacy_step']}; load average {r['load']:.1f} on {os.cpu_count()} cores; "
          f"recorded controls reproduce the env: {r['same_trajectory']}")
    rows = [("env, fixed action", r["wall"]["env"])]
    if "autopilot" in r["wall"]:
        rows.append(("env + autopilot policy", r["wall"]["autopilot"]))
    rows += [("physics + hydro, Python loop", r["wall"]["loop"]),
             ("physics + hydro, native block", r["wall"]["block"]),
             ("bare physics, Python loop", r["bare_wall"])]
    print(f"{'':32s} {'env steps/s':>12s} {'physics steps/s':>16s} {'real-time x':>12s}")
    for label, wall in rows:
        print(f"{label:32s} {n / wall:12.0f} {n * ns / wall:16.0f} {n * ns * dt / wall:12.1f}")
    print(f"env (fixed action) / physics, median of per-round ratios: {r['ratio_to_loop']:.2f}x the Python-loop "
          f"physics, {r['ratio_to_block']:.2f}x the native-block physics (rounds "
          f"{min(r['rounds_to_block']):.2f}-{max(r['rounds_to_block']):.2f}x); by the CPU clock "
          f"{r['cpu_ratio_to_loop']:.2f}x and {r['cpu_ratio_to_block']:.2f}x")
    print(f"env / native-block physics timed in turns of 10 control steps: {r['interleaved_to_block']:.2f}x "
          f"(rounds {min(r['rounds_interleaved']):.2f}-{max(r['rounds_interleaved']):.2f}x)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="swim", choices=tasks.ALL_TASKS)
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds per episode")
    ap.add_argument("--repeats", type=int, default=9, help="alternating rounds (medians)")
    ap.add_argument("--no-legacy-step", action="store_true", help="environment_kwargs legacy_step=False")
    ap.add_argument("--autopilot", action="store_true", help="also time the autopilot policy through the env")
    a = ap.parse_args()
    report(measure(a.task, a.seconds, a.repeats, legacy=not a.no_legacy_step, autopilot=a.autopilot))


if __name__ == "__main__":
    main()
