"""The autopilot (robofish_mj.control.Autopilot) as a dm-control policy, and a rollout helper.

``autopilot_policy(env)`` builds the same closed loop as ``experiments``'
runners, reading its Measurement from the observations instead of MjData:

* track tasks: ``follow(path)`` with the look-ahead ``experiments.run_track``
  uses (``TRACK_LOOKAHEAD``); u(-1) = the gait for the initial speed;
* swim: ``hold(speed, yaw=0, pitch=0, roll=0)`` (``experiments.run_step_test("speed")``);
* heading: ``hold(speed=0.2, yaw=target, pitch=0, roll=0)`` (D15);
* dive: ``hold(speed=0.1, yaw=0, pitch, roll)`` (slow swim, ``TILT_STEP_SPEED``).

The yaw fed back is beat-averaged over 0.35 s (unwrapped moving mean), pitch
and roll raw, as ``ClosedLoop.measure``; the surge speed is averaged inside the
autopilot (D10). The Command maps 1:1 onto the default ("command") action.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..control.autopilot import Autopilot, AutopilotConfig, Command, Measurement
from ..control.filters import AttitudeFilter
from ..control.speed_map import speed_to_drive
from ..control.tracking import track_config
from ..model import snout_geometry
from ..trajectory import Trajectory
from .dive import Dive
from .heading import Heading
from .swim import Swim
from .track import Track

__all__ = ["AutopilotPolicy", "autopilot_policy", "run"]


class AutopilotPolicy:
    """Callable policy(time_step) -> action (4,) for a robofish environment in "command" action mode.

    Args:
        env: an environment from ``robofish_mj.tasks.load``.
        config: autopilot gains; default AutopilotConfig() (track tasks:
            ``control.tracking.track_config()``, as ``robofish track``).

    Attributes:
        autopilot: the :class:`Autopilot` (its ``last_references`` and ``command`` can be read).
    """

    def __init__(self, env, *, config: AutopilotConfig | None = None) -> None:
        task = env.task
        if getattr(task, "action_mode", None) != "command":
            raise ValueError("autopilot_policy needs an environment with the default action "
                             "(task_kwargs action='command'), not raw actuator control")
        if not isinstance(task, (Track, Swim, Heading, Dive)):
            raise ValueError(f"no autopilot mode for task {type(task).__name__}")
        if config is None:
            config = track_config() if isinstance(task, Track) else AutopilotConfig()
        if not math.isclose(env.control_timestep(), config.sample_time, rel_tol=1e-9):
            raise ValueError(f"the autopilot samples every {config.sample_time} s but the environment's control "
                             f"timestep is {env.control_timestep()} s; use the default control timestep (0.01 s)")
        self.env = env
        self.config = config
        self.autopilot = Autopilot(config)
        self.filter = AttitudeFilter(sample_time=config.sample_time)  # yaw beat-averaged, as closedloop

    def _start(self) -> None:
        task, ap = self.env.task, self.autopilot
        if isinstance(task, Track):
            v0 = min(float(np.linalg.norm(task.path.velocity(0.0))), self.config.v_max)
            ap.reset(command=Command(speed_drive=speed_to_drive(v0) if v0 > 0 else 1.0))
            ap.follow(task.path)
        elif isinstance(task, Swim):
            ap.reset(command=Command(speed_drive=speed_to_drive(task.target_speed)))
            ap.hold(speed=task.target_speed, yaw=0.0, pitch=0.0, roll=0.0)
        elif isinstance(task, Heading):
            ap.reset(command=Command(speed_drive=speed_to_drive(task.target_speed)))
            ap.hold(speed=task.target_speed, yaw=task.target_heading, pitch=0.0, roll=0.0)
        else:
            ap.reset(command=Command(speed_drive=speed_to_drive(task.target_speed)))
            ap.hold(speed=task.target_speed, yaw=0.0, pitch=task.target_pitch, roll=task.target_roll)
        self.filter.reset(task.initial_yaw)

    def measurement(self, observation) -> Measurement:
        """Measurement from the observations, yaw beat-averaged (advances the filter: once per call)."""
        return Measurement(observation["position"], self.filter(observation["euler"]), float(observation["velocity"][0]))

    def __call__(self, time_step) -> np.ndarray:
        if time_step.first():
            self._start()
        m = self.measurement(time_step.observation)
        cmd = self.autopilot.update(self.env.physics.time(), m)
        return np.array(cmd.as_tuple())


def autopilot_policy(env, *, config: AutopilotConfig | None = None) -> AutopilotPolicy:
    """The autopilot in the task's mode as a policy(time_step) -> action (see :class:`AutopilotPolicy`)."""
    return AutopilotPolicy(env, config=config)


def run(env, policy, *, max_steps: int | None = None) -> Trajectory:
    """Roll out one episode (reset to the last time step, or ``max_steps`` actions).

    Returns:
        A :class:`~robofish_mj.trajectory.Trajectory`, one sample per time step (n = actions + 1):
        the common observations (NED, SI; yaw unwrapped), the fin's trailing edge and qpos (for
        replay, ``robofish_mj.render.record_video``); ``frequency`` is the gait's nominal tail-beat
        frequency (the cycles ``summary`` averages over). ``extra``: reward (n,) (NaN at the first
        step); action (n, na) the action taken at that step (NaN on the last row); ballast (n, 2) m;
        observations {name: (n, ...)}; episode_return (float).
    """
    wall0 = time.perf_counter()
    ts = env.reset()
    physics = env.physics

    def sample():
        return physics.tail_tip_ned(), physics.data.qpos.copy()

    times, obs, rew, acts, states = [physics.time()], [ts.observation], [np.nan], [], [sample()]
    steps = 0
    while not ts.last() and (max_steps is None or steps < max_steps):
        a = np.asarray(policy(ts), dtype=float)
        acts.append(a)
        ts = env.step(a)
        steps += 1
        times.append(physics.time())
        obs.append(ts.observation)
        rew.append(float(ts.reward))
        states.append(sample())
    na = int(np.prod(env.action_spec().shape))
    acts.append(np.full(na, np.nan))
    stacked = {k: np.array([o[k] for o in obs]) for k in obs[0]}
    euler = stacked["euler"].copy()
    euler[:, 2] = np.unwrap(euler[:, 2])
    reward = np.array(rew)
    p = physics.params
    return Trajectory(
        t=np.array(times), position_ned=stacked["position"], euler_ned=euler, velocity_body=stacked["velocity"],
        joint_angles=stacked["joint_angles"], fin_thrust=stacked["fin_thrust"][:, 0],
        tail_tip_ned=np.array([s[0] for s in states]), frequency=p.gait.frequency,
        wall_time_s=time.perf_counter() - wall0, model="mujoco", qpos=np.array([s[1] for s in states]),
        extra={"reward": reward, "action": np.array(acts), "ballast": stacked["ballast"], "observations": stacked,
               "episode_return": float(np.nansum(reward))},
        **snout_geometry(p))
