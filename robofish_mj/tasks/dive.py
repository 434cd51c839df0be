"""``dive``: reach pitch and roll targets with the ballast masses (Table 2, D16, D17).

From rest at the origin heading north (plus noise). The autopilot's reference
run cruises slowly (0.1 m/s; Table 2's runs in ``experiments`` swim at
``TILT_STEP_SPEED``, 0.2 m/s): at hover the pitch pendulum is almost undamped. Reward: the product of two tolerances, 1
while pitch and roll are both within +-2 deg of their targets. A target left
out (``pitch`` / ``roll`` None, the default) is drawn every episode from the
task's random state, uniform in +-``RANDOM_TILT`` (20 deg, Table 2's largest).
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np

from ..control.core import wrap_scalar
from ..params import FishParams
from .base import SUITE, FishTask, make_environment, tolerance
from .swim import _noise, check_speed

__all__ = ["Dive", "dive", "DEFAULT_PITCH", "DEFAULT_ROLL", "RANDOM_TILT", "TIME_LIMIT"]

DEFAULT_PITCH = math.radians(-15.0)  # rad, NED: negative = nose down (Table 2's pitch step)
DEFAULT_ROLL = math.radians(10.0)  # rad, positive = starboard down
RANDOM_TILT = math.radians(20.0)  # rad, random targets are uniform in +-RANDOM_TILT (Table 2: roll 20 deg)
CRUISE_SPEED = 0.1  # m/s, slow swim while tilting (slower than experiments.TILT_STEP_SPEED, 0.2 m/s)
TILT_LIMIT = math.radians(45.0)  # rad, largest target
TIME_LIMIT = 40.0  # s
TILT_BOUND = math.radians(2.0)  # rad, full-reward half-band
TILT_MARGIN = math.radians(15.0)  # rad
_TILT_REWARD = ((-TILT_BOUND, TILT_BOUND), TILT_MARGIN, 0.1)  # tolerance's bounds, margin, value_at_margin


class Dive(FishTask):
    """Reach ``pitch`` and ``roll`` (rad; None: drawn every episode in +-``RANDOM_TILT``).

    Observations add target_attitude [pitch, roll] (rad) and attitude_error =
    target - [pitch, roll] (rad). ``speed`` (m/s) is the autopilot policy's
    cruise speed; the reward does not use it.
    """

    def __init__(self, *, pitch: float | None = None, roll: float | None = None, speed: float = CRUISE_SPEED,
                 **kwargs) -> None:
        for name, v in (("pitch", pitch), ("roll", roll)):
            if v is not None and (not isinstance(v, (int, float)) or not abs(float(v)) <= TILT_LIMIT):
                raise ValueError(f"{name} must be an angle within +-{TILT_LIMIT:.4f} rad (45 deg), got {v!r}")
        self.random_pitch, self.random_roll = pitch is None, roll is None
        self.target_pitch = DEFAULT_PITCH if pitch is None else float(pitch)
        self.target_roll = DEFAULT_ROLL if roll is None else float(roll)
        self.target_speed = check_speed("speed", speed)
        super().__init__(**kwargs)

    def initialize_episode(self, physics) -> None:
        """New random targets (those left None), then the common start."""
        if self.random_pitch:
            self.target_pitch = float(self.random.uniform(-RANDOM_TILT, RANDOM_TILT))
        if self.random_roll:
            self.target_roll = float(self.random.uniform(-RANDOM_TILT, RANDOM_TILT))
        super().initialize_episode(physics)

    def attitude_error(self, physics) -> list[float]:
        """[target pitch - pitch, wrap(target roll - roll)] (rad), once per control step (``per_readout``)."""
        return list(self.per_readout(physics, self._attitude_error))

    def _attitude_error(self, physics, r) -> tuple[float, float]:
        roll, pitch, _ = r.euler.tolist()
        return self.target_pitch - pitch, wrap_scalar(self.target_roll - roll)  # guidance.wrap_angle's law

    def task_observations(self, physics) -> OrderedDict:
        out = OrderedDict()
        out["target_attitude"] = np.array([self.target_pitch, self.target_roll])
        out["attitude_error"] = np.array(self.attitude_error(physics))
        return out

    def get_reward(self, physics) -> float:
        ep, er = self.attitude_error(physics)
        return tolerance(ep, *_TILT_REWARD) * tolerance(er, *_TILT_REWARD)


@SUITE.add("setpoint")
def dive(*, pitch: float | None = None, roll: float | None = None, speed: float = CRUISE_SPEED,
         action: str = "command", random=None, params: FishParams | None = None,
         position_noise: float | None = None, heading_noise: float | None = None, environment_kwargs=None):
    """Tilt to ``pitch`` / ``roll`` (rad; default: random targets every episode) with the ballast; 40 s by default."""
    task = Dive(pitch=pitch, roll=roll, speed=speed, action=action, random=random,
                **_noise(position_noise, heading_noise))
    return make_environment(task, params=params, time_limit=TIME_LIMIT, environment_kwargs=environment_kwargs)
