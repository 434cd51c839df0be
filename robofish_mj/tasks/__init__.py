"""dm-control tasks for the robofish (ARCHITECTURE rule 1; dm_control ``suite/__init__.py``).

    from robofish_mj import tasks
    env = tasks.load("track_p2", task_kwargs={"random": 0}, environment_kwargs={"time_limit": 10})
    traj = tasks.run(env, tasks.autopilot_policy(env))
    env.close()   # releases the hydrodynamics callback

Tasks (one module per family): ``swim`` (hold a speed), ``heading`` (turn to
and hold a heading), ``dive`` (pitch and roll with the ballast), ``track_p1``,
``track_p2`` and ``track`` (a new smooth random path every episode, or
task_kwargs["path"]: CSV file, "p1"/"p2", Path, or a callable with
task_kwargs["duration"]). Every task loads with no options: targets left out
(speed, heading, pitch, roll, path) are drawn every episode from the task's
random state (task_kwargs["random"]), so the same seed gives the same targets
and paths. Default time limits: 40 s for the set-point tasks, 60 / 64 s for
P1 / P2, the path's duration for ``track`` (60 s for random paths).
Actions, timing and noise: see ``robofish_mj.tasks.base``; read-outs:
``robofish_mj.tasks.physics.Physics``.
"""

from __future__ import annotations

import os

# Headless by default: dm_control picks its GL backend from MUJOCO_GL when it is first
# imported (without it, glfw warns that there is no DISPLAY). A user's choice is kept.
os.environ.setdefault("MUJOCO_GL", "egl")

import inspect

from . import dive, heading, swim, track  # noqa: F401 - register the tasks in SUITE
from .base import ACTIONS, COMMAND_MAXIMUM, COMMAND_MINIMUM, COMMAND_NAMES, COMMAND_UNITS, CONTROL_TIMESTEP, SUITE
from .physics import DivergenceError, Physics
from .policy import AutopilotPolicy, autopilot_policy, run

__all__ = [
    "SUITE",
    "ALL_TASKS",
    "ACTIONS",
    "COMMAND_NAMES",
    "COMMAND_UNITS",
    "COMMAND_MINIMUM",
    "COMMAND_MAXIMUM",
    "CONTROL_TIMESTEP",
    "Physics",
    "DivergenceError",
    "AutopilotPolicy",
    "autopilot_policy",
    "load",
    "run",
]

ALL_TASKS = tuple(SUITE)


def load(task_name: str, task_kwargs: dict | None = None, environment_kwargs: dict | None = None):
    """Build the environment of ``task_name`` (one of ALL_TASKS).

    Args:
        task_name: e.g. "swim", "track_p2".
        task_kwargs: the task's options (e.g. {"random": 0}, {"speed": 0.3},
            {"action": "torque"}, {"path": "my.csv"}).
        environment_kwargs: passed to dm_control.rl.control.Environment
            (time_limit, flat_observation, legacy_step, ...); control_timestep defaults to 0.01 s.

    Returns:
        A ``dm_control.rl.control.Environment`` (a FishEnvironment: ``close()`` releases the callback).

    Raises:
        ValueError: unknown task name (the message lists ALL_TASKS) or task option.
    """
    if task_name not in SUITE:
        raise ValueError(f"unknown task {task_name!r}; choose one of {', '.join(ALL_TASKS)}")
    factory = SUITE[task_name]
    kw = dict(task_kwargs or {})
    allowed = [p for p in inspect.signature(factory).parameters if p != "environment_kwargs"]
    bad = sorted(set(kw) - set(allowed))
    if bad:
        raise ValueError(f"unknown task_kwargs {bad} for task {task_name!r}; allowed: {', '.join(allowed)}")
    return factory(**kw, environment_kwargs=environment_kwargs)
