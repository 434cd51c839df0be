"""Gymnasium environments over the robofish tasks (modelled on Gymnasium's MuJoCo envs, Swimmer-v5).

    import gymnasium as gym
    import robofish_mj.gym  # noqa: F401 - registers the ids below
    env = gym.make("robofish/Heading-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    env.close()  # releases the hydrodynamics callback

``gym.make("robofish_mj.gym:robofish/Track-v0")`` imports and registers in one go.

Ids (``IDS``; one per task of ``robofish_mj.tasks``, options as in ``tasks.load``):

======================  ==========  =================  =========  =============================================
id                      task        max_episode_steps  threshold  what a new episode draws
======================  ==========  =================  =========  =============================================
robofish/Swim-v0        swim        4000 (40 s)        3600       target speed, uniform in [0.1, 0.4] m/s
robofish/Heading-v0     heading     4000 (40 s)        3200       target heading, uniform in [-pi, pi) rad
robofish/Dive-v0        dive        4000 (40 s)        3000       target pitch and roll, each in +-20 deg
robofish/TrackP1-v0     track_p1    6000 (60 s)        5400       - (the paper's P1)
robofish/TrackP2-v0     track_p2    6400 (64 s)        6080       - (the paper's P2)
robofish/Track-v0       track       6000 (60 s)        5700       a smooth random 3-D path (control.paths.random_path)
======================  ==========  =================  =========  =============================================

``threshold`` is the registered ``reward_threshold`` (``REWARD_THRESHOLDS``): the largest
multiple of 0.05 x max_episode_steps at or below 95 % of the worst full-episode return
measured for the paper's autopilot (``autopilot_action``; the autopilot scores 0.80-1.00
of the maximum, ``benchmarks/autopilot_returns.py``).

Every episode also draws the start's noise (+-1 cm per axis, +-2 deg of yaw).
``gym.make(id, task_kwargs={...})`` passes task options (e.g. ``{"speed": 0.3}``
fixes the target, ``{"action": "torque"}`` gives raw actuator control).

Observations: a flat float64 ``Box`` (unbounded), the task's dm-control
observations concatenated in order. ``env.unwrapped.observation_names`` names
every element, ``"<group>.<element>_<unit>"``; NED earth frame (x north, y east,
z down), body frame (x forward, y starboard, z down), angles in rad:

=========================  ====  ==============================================================
group                      size  elements
=========================  ====  ==============================================================
position                   3     north_m, east_m, depth_m: centre of buoyancy, NED
euler                      3     roll_rad, pitch_rad (nose up > 0), yaw_rad (in (-pi, pi])
velocity                   6     u, v, w (m/s), p, q, r (rad/s): body frame, at the centre of buoyancy
joint_angles               4     theta2..theta4 (tail joints), theta5 (passive fin), rad, > 0 starboard
ballast                    2     dl_x_m (forward), dl_y_m (starboard): ballast displacements
fin_thrust                 1     N, fin force along the head's forward axis
=========================  ====  ==============================================================

then per task: Swim-v0 ``target_speed`` (m/s), ``speed_error`` = target - u (m/s);
Heading-v0 ``target_heading``, ``heading_error`` = wrap(target - yaw) (rad);
Dive-v0 ``target_attitude`` [pitch, roll], ``attitude_error`` = target - [pitch,
roll] (rad); the Track ids ``reference`` (path point, NED m), ``path_error`` =
reference - position (NED m), ``path_error_body`` (the same in the body frame, m),
``reference_velocity_body`` (path velocity in the body frame, m/s). Sizes: 21 (Swim,
Heading), 23 (Dive), 31 (Track).

Actions: ``Box(-1, 1, (4,), float32)``, mapped affinely onto the task's action
spec: -1 -> minimum, +1 -> maximum of [amplitude_scale (0..2.5), turn_bias_rad
(+-20 deg), ballast_x_m (+-0.015), ballast_y_m (+-0.012)] (``tasks.COMMAND_NAMES``;
torque mode: the actuators' ctrlrange). Out-of-range values are clipped; a
NaN / inf entry or a wrong shape raises ValueError.

Rewards in [0, 1] per 0.01 s step (the task's ``get_reward``). ``truncated``:
the time limit (``max_episode_steps``, Gymnasium's TimeLimit); ``terminated``:
only when the simulation diverged (``info["diverged"]`` holds the message,
the observation is the last valid one); call ``reset()`` then.

Seeding: ``reset(seed=s)`` seeds ``np_random`` (``super().reset``) and reseeds
the task's random state from it, so the same seed gives the same targets,
path and start. Rendering: ``render_mode`` ``"rgb_array"`` ((H, W, 3) uint8) or
``"depth_array"`` ((H, W) float32, m), from the fish's ``tracking`` camera;
``metadata["render_fps"]`` = round(1 / control_timestep) = 100.

Vector envs: ``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`` gives a
:class:`RobofishVectorEnv`: N fish in one process, Gymnasium's NEXT_STEP autoreset
(``metadata["autoreset_mode"]``, as ``SyncVectorEnv``), the same as N single envs seeded
``seed + i`` (or a list of seeds) to the bit; ``reset`` takes ``options={"reset_mask": ...}``
as SyncVectorEnv does. Each fish is stepped by its own Physics, one after another.
``gym.make_vec(..., vectorization_mode="sync")`` gives Gymnasium's own SyncVectorEnv
over single envs (the reference the tests compare with).
"""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless, as robofish_mj.tasks

import dm_env
import gymnasium
import numpy as np
from dm_control.rl import control as dm_control_env
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import tasks
from .control import paths
from .tasks import dive, heading, swim
from .tasks.policy import AutopilotPolicy

__all__ = ["IDS", "OBSERVATION_ELEMENTS", "REWARD_THRESHOLDS", "RobofishEnv", "RobofishVectorEnv", "register"]

_STEPS_PER_S = round(1.0 / tasks.CONTROL_TIMESTEP)
# id -> (task name, default time limit in s); max_episode_steps = time limit / 0.01 s.
IDS = {
    "robofish/Swim-v0": ("swim", swim.TIME_LIMIT),
    "robofish/Heading-v0": ("heading", heading.TIME_LIMIT),
    "robofish/Dive-v0": ("dive", dive.TIME_LIMIT),
    "robofish/TrackP1-v0": ("track_p1", paths.PATHS["p1"].duration),
    "robofish/TrackP2-v0": ("track_p2", paths.PATHS["p2"].duration),
    "robofish/Track-v0": ("track", paths.RANDOM_PATH_DURATION),
}

# id -> gymnasium reward_threshold: the return (rewards in [0, 1] per 0.01 s step, so at most
# max_episode_steps) that counts as solved. Rule: the largest multiple of 0.05 x max_episode_steps at
# or below 95 % of the paper's autopilot's worst return, measured (benchmarks/autopilot_returns.py:
# RobofishEnv.autopilot_action, full episodes, seeds 2000-2002, tree 8b45427, 2026-12-16;
# worst / mean / max return, worst / max):
#   Swim-v0      3886 / 3901 / 4000 (0.971) -> 3600 (0.90)
#   Heading-v0   3512 / 3607 / 4000 (0.878) -> 3200 (0.80)
#   Dive-v0      3194 / 3263 / 4000 (0.798) -> 3000 (0.75)
#   TrackP1-v0   5984 / 5984 / 6000 (0.997) -> 5400 (0.90)
#   TrackP2-v0   6400 / 6400 / 6400 (1.000) -> 6080 (0.95)
#   Track-v0     6000 / 6000 / 6000 (1.000) -> 5700 (0.95)
# A policy that reaches it does about as well as the autopilot on every draw of targets and start.
REWARD_THRESHOLDS = {
    "robofish/Swim-v0": 3600.0,
    "robofish/Heading-v0": 3200.0,
    "robofish/Dive-v0": 3000.0,
    "robofish/TrackP1-v0": 5400.0,
    "robofish/TrackP2-v0": 6080.0,
    "robofish/Track-v0": 5700.0,
}

# Observation group -> element labels (module docstring).
_NED = ("north_m", "east_m", "depth_m")
OBSERVATION_ELEMENTS = {
    "position": _NED,
    "euler": ("roll_rad", "pitch_rad", "yaw_rad"),
    "velocity": ("u_mps", "v_mps", "w_mps", "p_radps", "q_radps", "r_radps"),
    "joint_angles": ("theta2_rad", "theta3_rad", "theta4_rad", "theta5_rad"),
    "ballast": ("dl_x_m", "dl_y_m"),
    "fin_thrust": ("N",),
    "target_speed": ("mps",),
    "speed_error": ("mps",),
    "target_heading": ("rad",),
    "heading_error": ("rad",),
    "target_attitude": ("pitch_rad", "roll_rad"),
    "attitude_error": ("pitch_rad", "roll_rad"),
    "reference": _NED,
    "path_error": _NED,
    "path_error_body": ("forward_m", "starboard_m", "down_m"),
    "reference_velocity_body": ("forward_mps", "starboard_mps", "down_mps"),
}


def _names(observation_spec) -> tuple[str, ...]:
    out = []
    for key, spec in observation_spec.items():
        labels = OBSERVATION_ELEMENTS.get(key)
        n = int(np.prod(spec.shape))
        if labels is None or len(labels) != n:
            labels = tuple(str(i) for i in range(n))
        out.extend(f"{key}.{lab}" for lab in labels)
    return tuple(out)


class RobofishEnv(gymnasium.Env):
    """One robofish task as a native Gymnasium environment (module docstring: spaces, seeding, episodes).

    Args:
        task: a name of ``robofish_mj.tasks.ALL_TASKS``.
        task_kwargs: options of ``tasks.load`` (``random`` seeds the first episode when
            ``reset`` gets no seed).
        render_mode: None, "rgb_array" or "depth_array".
        width, height: frame size (pixels).
        camera: camera name of the model ("tracking", "chase", "top", "overview").

    Raises:
        ValueError: an unknown task, task option or render mode.
    """

    metadata = {"render_modes": ["rgb_array", "depth_array"], "render_fps": _STEPS_PER_S}

    def __init__(self, task: str = "swim", *, task_kwargs: dict | None = None, render_mode: str | None = None,
                 width: int = 480, height: int = 480, camera: str = "tracking") -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
                raise ValueError(f"{name} must be a positive number of pixels, got {v!r}")
        self._env = tasks.load(task, task_kwargs, {"time_limit": math.inf})  # Gymnasium's TimeLimit truncates
        self._closed = False
        self.task_name = task
        self.render_mode = render_mode
        self.width, self.height, self.camera = width, height, camera
        self.metadata = dict(self.metadata, render_fps=round(1.0 / self._env.control_timestep()))
        spec = self._env.action_spec()
        self._low, self._high = np.asarray(spec.minimum, float), np.asarray(spec.maximum, float)
        self.action_space = spaces.Box(-1.0, 1.0, shape=spec.shape, dtype=np.float32)
        ospec = self._env.observation_spec()
        self.observation_names = _names(ospec)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(len(self.observation_names),), dtype=np.float64)
        self._time_step = None
        self._autopilot = None

    # --- properties ------------------------------------------------------------------
    @property
    def dt(self) -> float:
        """Control time step (s): one action per 0.01 s."""
        return float(self._env.control_timestep())

    @property
    def dm_env(self):
        """The underlying dm-control environment (``robofish_mj.tasks.load``)."""
        return self._env

    @property
    def physics(self):
        """The task's :class:`robofish_mj.tasks.Physics`."""
        return self._env.physics

    # --- actions ---------------------------------------------------------------------
    def to_command(self, action) -> np.ndarray:
        """Normalised action in [-1, 1] -> the task's action units (clipped), float64."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape} (values in [-1, 1]), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite (values in [-1, 1]), got {a.tolist()}")
        return self._low + (np.clip(a, -1.0, 1.0) + 1.0) * 0.5 * (self._high - self._low)

    def from_command(self, command) -> np.ndarray:
        """The task's action units -> the normalised action in [-1, 1], float32."""
        c = np.clip(np.asarray(command, dtype=np.float64), self._low, self._high)
        return (2.0 * (c - self._low) / (self._high - self._low) - 1.0).astype(np.float32)

    # --- episode -----------------------------------------------------------------------
    def _flat(self, time_step) -> np.ndarray:
        return np.concatenate([np.asarray(v, np.float64).ravel() for v in time_step.observation.values()])

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the environment is closed; make a new one with gymnasium.make")

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; with ``seed``, reseed ``np_random`` and the task's random state from it."""
        super().reset(seed=seed)
        self._check_open()
        if seed is not None:
            self._env.task.random.seed(int(self.np_random.integers(2**32)))
        self._time_step = self._env.reset()
        self._autopilot = None
        return self._flat(self._time_step), {"time_s": float(self.physics.time())}

    def step(self, action):
        """Apply ``action`` for 0.01 s; (observation, reward, terminated, truncated, info)."""
        self._check_open()
        if self._time_step is None:
            raise RuntimeError("call reset() before step()")
        command = self.to_command(action)
        try:
            ts = self._env.step(command)
        except tasks.DivergenceError as exc:
            info = {"time_s": float(self.physics.time()), "diverged": str(exc)}
            return self._flat(self._time_step), 0.0, True, False, info
        self._time_step = ts
        return self._flat(ts), float(ts.reward), False, False, {"time_s": float(self.physics.time())}

    def autopilot_action(self) -> np.ndarray:
        """The normalised action the paper's autopilot would take now (``tasks.autopilot_policy``).

        Call it once per step, between ``reset`` / ``step`` and the next ``step``.
        Needs the default "command" actions.
        """
        self._check_open()
        if self._time_step is None:
            raise RuntimeError("call reset() before autopilot_action()")
        ts = self._time_step
        if self._autopilot is None:  # (re)starts the autopilot from the current state
            self._autopilot = AutopilotPolicy(self._env)
            ts = ts._replace(step_type=dm_env.StepType.FIRST)
        return self.from_command(self._autopilot(ts))

    # --- rendering and closing ---------------------------------------------------------
    def render(self):
        """A frame of ``render_mode`` from ``camera``: (H, W, 3) uint8 or (H, W) float32 depth (m); None without a mode."""
        self._check_open()
        if self.render_mode is None:
            gymnasium.logger.warn("render() without a render_mode: pass render_mode='rgb_array' to gymnasium.make")
            return None
        return self.physics.render(height=self.height, width=self.width, camera_id=self.camera,
                                   depth=self.render_mode == "depth_array")

    def close(self) -> None:
        """Release the hydrodynamics callback and the rendering context (idempotent)."""
        if getattr(self, "_closed", True):
            return
        self._closed = True
        self._env.close()
        self._env.physics.free()


class RobofishVectorEnv(VectorEnv):
    """``num_envs`` fish of one task stepped together (Gymnasium ``VectorEnv``, NEXT_STEP autoreset).

    Equivalent to ``num_envs`` :class:`RobofishEnv` (each in Gymnasium's TimeLimit of
    ``max_episode_steps``) reset with seeds ``seed + i``, to the bit: sub-env i that ended at
    step k returns its reset observation (reward 0, not terminated or truncated) at step k + 1
    (``metadata["autoreset_mode"]`` = ``AutoresetMode.NEXT_STEP``, as Gymnasium's
    ``SyncVectorEnv`` by default).

    Each ``step`` runs every fish's own env step (dm_control's ``Environment.step``: the task's
    ``before_step``, ``Physics.step`` of its 10 sub-steps in one MuJoCo call, the read-outs),
    one fish after another. A batch path that stepped the fish's physics together through
    ``mujoco.rollout`` on a thread pool was measured no faster (``benchmarks/README.md``,
    "Vector env: the batch path against N single envs": 0.88-1.12x the env steps/s of N single envs on 2 shared cores, on one thread
    or two: the rollout makes the same MuJoCo calls and the task code stays serial), so the
    fish are stepped as single envs are.

    Gymnasium's ``check_env`` takes single envs only (``RobofishEnv`` passes it); this
    class is tested against ``gymnasium.vector.SyncVectorEnv`` over ``RobofishEnv``.

    Args:
        num_envs: number of fish, >= 1.
        max_episode_steps: truncation after this many steps (None: never).
        **kwargs: those of :class:`RobofishEnv` (task, task_kwargs, render_mode, ...).
    """

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int | None = None, **kwargs) -> None:
        for gone in ("nthread", "batch"):
            if gone in kwargs:
                raise ValueError(f"RobofishVectorEnv has no {gone!r} option any more: its fish are stepped one "
                                 f"after another (a batch path measured no faster); drop {gone}=")
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (not isinstance(max_episode_steps, int) or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be None or an int >= 1, got {max_episode_steps!r}")
        self.envs = []
        try:
            for _ in range(num_envs):
                self.envs.append(RobofishEnv(**kwargs))
        except BaseException:
            for env in self.envs:
                env.close()
            raise
        first = self.envs[0]
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.render_mode = first.render_mode
        self.metadata = dict(first.metadata, autoreset_mode=AutoresetMode.NEXT_STEP)
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_names = first.observation_names
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._obs = np.zeros((num_envs,) + self.single_observation_space.shape)  # latest observation per fish

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Reset the fish; ``seed`` an int (fish i gets seed + i), a list of ints / None, or None.

        ``options["reset_mask"]`` (a (num_envs,) bool array, as Gymnasium's SyncVectorEnv) resets
        only those fish; the others return their latest observation and carry on.
        """
        if seed is None or isinstance(seed, int):
            super().reset(seed=seed)  # the vector env's own np_random (Gymnasium's VectorEnv)
            seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds, got {len(seeds)}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (self.num_envs,)
                  and mask.any()):
            raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},) with a True, "
                             f"got {mask!r}")
        infos = {}
        for i, (env, s) in enumerate(zip(self.envs, seeds)):
            if mask[i]:
                self._obs[i], info = env.reset(seed=s, options=options or None)
                infos = self._add_info(infos, info, i)
        self._steps[mask] = 0
        self._autoreset[mask] = False
        return self._obs.copy(), infos

    def step(self, actions):
        """Step every fish with its row of ``actions`` (num_envs, 4); arrays of num_envs per output.

        Every row is checked (shape, finite) before any fish moves: a ValueError leaves all as they were.
        """
        a = np.asarray(actions)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {a.shape}")
        n = self.num_envs
        live = [i for i in range(n) if not self._autoreset[i]]
        for i in live:
            self.envs[i]._check_open()
            if self.envs[i]._time_step is None:
                raise RuntimeError("call reset() before step()")
        commands = {i: self.envs[i].to_command(a[i]) for i in live}  # raises before anything moves
        obs = np.empty((n,) + self.single_observation_space.shape)
        rewards = np.zeros(n)
        terminated, truncated = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        infos_list: list = [None] * n
        for i in live:
            env = self.envs[i]
            dm, ph = env.dm_env, env.physics
            if dm._reset_next_step:  # dm_control's step would reset instead: its own path
                obs[i], rewards[i], terminated[i], truncated[i], infos_list[i] = env.step(a[i])
                continue
            dm.task.before_step(commands[i], ph)
            error = None
            try:
                ph.step(dm._n_sub_steps)
            except tasks.DivergenceError as exc:
                error = exc
            obs[i], rewards[i], terminated[i], truncated[i], infos_list[i] = self._finish_step(env, error)
        for i in range(n):
            if self._autoreset[i]:
                obs[i], infos_list[i] = self.envs[i].reset()
                self._steps[i] = 0
            else:
                self._steps[i] += 1
                if self.max_episode_steps is not None and self._steps[i] >= self.max_episode_steps:
                    truncated[i] = True
        infos = {}
        for i, info in enumerate(infos_list):
            infos = self._add_info(infos, info, i)
        self._autoreset = terminated | truncated
        self._obs[:] = obs
        return obs, rewards, terminated, truncated, infos

    @staticmethod
    def _finish_step(env: RobofishEnv, error) -> tuple:
        """The rest of dm_control's ``Environment.step`` after the physics, then what ``RobofishEnv.step`` returns."""
        dm, physics = env.dm_env, env.physics
        if error is not None:
            info = {"time_s": float(physics.time()), "diverged": str(error)}
            return env._flat(env._time_step), 0.0, True, False, info
        task = dm.task
        task.after_step(physics)
        reward = task.get_reward(physics)
        observation = task.get_observation(physics)
        if dm._flat_observation:
            observation = dm_control_env.flatten_observation(observation)
        dm._step_count += 1
        discount = 1.0 if dm._step_count >= dm._step_limit else task.get_termination(physics)
        if discount is not None:
            dm._reset_next_step = True
            ts = dm_env.TimeStep(dm_env.StepType.LAST, reward, discount, observation)
        else:
            ts = dm_env.TimeStep(dm_env.StepType.MID, reward, 1.0, observation)
        env._time_step = ts
        return env._flat(ts), float(ts.reward), False, False, {"time_s": float(physics.time())}

    def render(self):
        """One frame per fish (tuple), or None without a render_mode."""
        if self.render_mode is None:
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs) -> None:
        for env in getattr(self, "envs", ()):
            env.close()


def register() -> None:
    """Register every id of ``IDS`` with ``gymnasium.register`` (done on import; idempotent)."""
    for env_id, (task, time_limit) in IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(id=env_id, entry_point=f"{__name__}:RobofishEnv",
                           vector_entry_point=f"{__name__}:RobofishVectorEnv",
                           max_episode_steps=round(time_limit * _STEPS_PER_S),
                           reward_threshold=REWARD_THRESHOLDS.get(env_id), kwargs={"task": task})


register()
