"""Gymnasium environments over the robofish tasks (modelled on Gymnasium's MuJoCo envs, Swimmer-v5).

    import gymnasium as gym
    import robofish_mj.gym  # noqa: F401 - registers the ids below
    env = gym.make("robofish/Heading-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    env.close()  # releases the hydrodynamics callback

``gym.make("robofish_mj.gym:robofish/Track-v0")`` imports and registers in one go.

Ids (``IDS``; one per task of ``robofish_mj.tasks``, options as in ``tasks.load``):

======================  ==========  ================  ===============================================
id                      task        max_episode_steps  what a new episode draws
======================  ==========  ================  ===============================================
robofish/Swim-v0        swim        4000 (40 s)       target speed, uniform in [0.1, 0.4] m/s
robofish/Heading-v0     heading     4000 (40 s)       target heading, uniform in [-pi, pi) rad
robofish/Dive-v0        dive        4000 (40 s)       target pitch and roll, each in +-20 deg
robofish/TrackP1-v0     track_p1    6000 (60 s)       - (the paper's P1)
robofish/TrackP2-v0     track_p2    6400 (64 s)       - (the paper's P2)
robofish/Track-v0       track       6000 (60 s)       a smooth random 3-D path (control.paths.random_path)
======================  ==========  ================  ===============================================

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

Vector envs: ``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``
gives a :class:`RobofishVectorEnv` (N fish, one process, Gymnasium's NEXT_STEP
autoreset), the same as N single envs seeded ``seed + i``.
"""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless, as robofish_mj.tasks

import dm_env
import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import tasks
from .control import paths
from .tasks import dive, heading, swim
from .tasks.policy import AutopilotPolicy

__all__ = ["IDS", "OBSERVATION_ELEMENTS", "RobofishEnv", "RobofishVectorEnv", "register"]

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
    ``max_episode_steps``) reset with seeds ``seed + i``: sub-env i that ended at
    step k returns its reset observation (reward 0, not terminated or truncated) at step k + 1.

    Args:
        num_envs: number of fish, >= 1.
        max_episode_steps: truncation after this many steps (None: never).
        **kwargs: those of :class:`RobofishEnv` (task, task_kwargs, render_mode, ...).
    """

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int | None = None, **kwargs) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (not isinstance(max_episode_steps, int) or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be None or an int >= 1, got {max_episode_steps!r}")
        self.envs = [RobofishEnv(**kwargs) for _ in range(num_envs)]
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

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Reset every fish; ``seed`` an int (fish i gets seed + i), a list of ints / None, or None."""
        super().reset(seed=seed)
        if seed is None or isinstance(seed, int):
            seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds, got {len(seeds)}")
        obs, infos = [], {}
        for i, (env, s) in enumerate(zip(self.envs, seeds)):
            o, info = env.reset(seed=s, options=options)
            obs.append(o)
            infos = self._add_info(infos, info, i)
        self._steps[:] = 0
        self._autoreset[:] = False
        return np.stack(obs), infos

    def step(self, actions):
        """Step every fish with its row of ``actions`` (num_envs, 4); arrays of num_envs per output."""
        a = np.asarray(actions)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {a.shape}")
        n = self.num_envs
        obs = np.empty((n,) + self.single_observation_space.shape)
        rewards = np.zeros(n)
        terminated, truncated = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        infos = {}
        for i, env in enumerate(self.envs):
            if self._autoreset[i]:
                obs[i], info = env.reset()
                self._steps[i] = 0
            else:
                obs[i], rewards[i], terminated[i], truncated[i], info = env.step(a[i])
                self._steps[i] += 1
                if self.max_episode_steps is not None and self._steps[i] >= self.max_episode_steps:
                    truncated[i] = True
            infos = self._add_info(infos, info, i)
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, infos

    def render(self):
        """One frame per fish (tuple), or None without a render_mode."""
        if self.render_mode is None:
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs) -> None:
        for env in self.envs:
            env.close()


def register() -> None:
    """Register every id of ``IDS`` with ``gymnasium.register`` (done on import; idempotent)."""
    for env_id, (task, time_limit) in IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(id=env_id, entry_point=f"{__name__}:RobofishEnv",
                           vector_entry_point=f"{__name__}:RobofishVectorEnv",
                           max_episode_steps=round(time_limit * _STEPS_PER_S), kwargs={"task": task})


register()
