"""Randomised episodes over the task suite: random seeds, random actions, short time limits.

The robustness check behind ``benchmarks/random_episodes.py`` and
``tests/test_random_episodes.py`` (issue 8). Actions are drawn uniformly from
a box 1.5x as wide as the action spec (so the clipping is exercised too),
in either action mode, a fresh one every ``hold`` control steps. Tasks load with
no options, so each episode seed also draws the targets and ``track``'s path.

Outcomes: an episode either ends with finite observations and no MuJoCo
warning, or stops with a detected :class:`robofish_mj.tasks.DivergenceError`
("diverged": time and cause named), or fails otherwise ("failures": a
non-finite observation or a warning that got through, or any other
exception - always a bug). Known issue: with a new random turn bias / servo
reference every 10 ms, about one episode in eight diverges (the fin's
Lighthill reactive force; reactive_scale=0 gives none).

    from robofish_mj.tasks.episodes import random_episodes
    report = random_episodes(episodes_per_task=10, time_limit=0.5, seed=0)
    assert report["failures"] == []
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np

__all__ = ["random_episodes"]


def random_episodes(task_names: Sequence[str] | None = None, *, episodes_per_task: int = 10,
                    time_limit: float = 0.5, seed: int = 0, actions: Sequence[str] = ("command", "torque"),
                    hold: int = 1) -> dict:
    """Run episodes with random initial noise and random actions; report what went wrong.

    One environment per (task, action mode) is built and reset for every
    episode with a fresh seed (``task.random.seed``).

    Args:
        task_names: tasks to run (default: every task of ``robofish_mj.tasks.ALL_TASKS``).
        episodes_per_task: episodes per task, split over the action modes in turn.
        time_limit: simulated seconds per episode (s).
        seed: master seed: episode seeds and actions derive from it.
        actions: action modes to alternate over.
        hold: control steps (0.01 s each) every random action is held, >= 1.

    Returns:
        {"episodes": int, "steps": int, "diverged": [(task, action, episode seed, message)],
         "failures": [same], "per_task": {task: episodes}, "wall_time_s": float}.
    """
    from . import ALL_TASKS, load
    from .physics import DivergenceError

    names = list(task_names) if task_names is not None else list(ALL_TASKS)
    rng = np.random.default_rng(seed)
    out = {"episodes": 0, "steps": 0, "diverged": [], "failures": [], "per_task": {}, "wall_time_s": 0.0}
    wall0 = time.perf_counter()
    for name in names:
        envs = {}
        try:
            for k in range(episodes_per_task):
                mode = actions[k % len(actions)]
                if mode not in envs:
                    envs[mode] = load(name, task_kwargs={"action": mode, "random": 0},
                                      environment_kwargs={"time_limit": time_limit})
                env = envs[mode]
                ep_seed = int(rng.integers(2**31))
                env.task.random.seed(ep_seed)
                spec = env.action_spec()
                lo, hi = spec.minimum, spec.maximum
                mid, half = (lo + hi) / 2, (hi - lo) / 2
                try:
                    ts = env.reset()
                    _check(env, ts)
                    n = 0
                    while not ts.last():
                        if n % max(int(hold), 1) == 0:
                            a = mid + half * rng.uniform(-1.5, 1.5, spec.shape)
                        ts = env.step(a)
                        _check(env, ts)
                        out["steps"] += 1
                        n += 1
                except DivergenceError as exc:
                    out["diverged"].append((name, mode, ep_seed, str(exc)))
                except Exception as exc:  # noqa: BLE001 - counted and reported, the run goes on
                    out["failures"].append((name, mode, ep_seed, f"{type(exc).__name__}: {exc}"))
                out["episodes"] += 1
                out["per_task"][name] = out["per_task"].get(name, 0) + 1
        finally:
            for env in envs.values():
                env.close()
    out["wall_time_s"] = time.perf_counter() - wall0
    return out


def _check(env, ts) -> None:
    """RuntimeError unless every observation is finite and MuJoCo raised no warning."""
    for key, v in ts.observation.items():
        if not np.all(np.isfinite(v)):
            raise RuntimeError(f"observation {key!r} is not finite at t = {env.physics.time():.3f} s: {v}")
    warned = np.flatnonzero(np.asarray(env.physics.data.warning.number))
    if warned.size:
        raise RuntimeError(f"MuJoCo warning(s) {warned.tolist()} at t = {env.physics.time():.3f} s")
