"""``heading``: turn to and hold a heading (Table 1's yaw step, D15).

From rest at the origin heading north (plus noise); the autopilot's reference
run swims at 0.2 m/s meanwhile (D15). The reward is 1 while the yaw is within
+-5 deg of the target: the tail beat alone swings the head by up to +-14 deg
at 2.857 Hz, so a tighter band is met only at the beat's zero crossings.
With no ``heading`` option every episode draws its target from the task's
random state, uniform in [-pi, pi).
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np


from ..control.core import wrap_scalar
from ..params import FishParams
from .base import SUITE, FishTask, make_environment, tolerance
from .swim import _noise, check_speed

__all__ = ["Heading", "heading", "DEFAULT_HEADING", "TIME_LIMIT"]

DEFAULT_HEADING = math.radians(30.0)  # rad, NED yaw (clockwise from north seen from above), D15's step
CRUISE_SPEED = 0.2  # m/s, speed held during the turn (D15)
TIME_LIMIT = 40.0  # s (D15)
HEADING_BOUND = math.radians(5.0)  # rad, full-reward half-band
HEADING_MARGIN = math.radians(30.0)  # rad, reward falls to 0.1 this far outside the band


class Heading(FishTask):
    """Turn to ``heading`` (rad, NED; None: drawn every episode in [-pi, pi)) and hold it.

    Observations add target_heading (rad) and heading_error = wrap(target - yaw) (rad).
    ``speed`` (m/s) is the cruise speed of the autopilot policy; the reward does not use it.
    """

    def __init__(self, *, heading: float | None = None, speed: float = CRUISE_SPEED, **kwargs) -> None:
        if heading is not None and (not isinstance(heading, (int, float)) or not abs(float(heading)) <= math.pi):
            raise ValueError(f"heading must be an angle in [-pi, pi] rad, got {heading!r}")
        self.random_target = heading is None
        self.target_heading = DEFAULT_HEADING if heading is None else float(heading)
        self.target_speed = check_speed("speed", speed)
        super().__init__(**kwargs)

    def initialize_episode(self, physics) -> None:
        """A new random target (with ``heading=None``), then the common start."""
        if self.random_target:
            self.target_heading = float(self.random.uniform(-math.pi, math.pi))
        super().initialize_episode(physics)

    def heading_error(self, physics) -> float:
        """wrap(target heading - yaw) (rad), once per read-out (``per_readout``)."""
        return self.per_readout(physics, self._heading_error)

    def _heading_error(self, physics, r) -> float:
        return wrap_scalar(self.target_heading - float(r.euler[2]))  # guidance.wrap_angle's law

    def task_observations(self, physics) -> OrderedDict:
        out = OrderedDict()
        out["target_heading"] = np.array([self.target_heading])
        out["heading_error"] = np.array([self.heading_error(physics)])
        return out

    def get_reward(self, physics) -> float:
        return float(tolerance(self.heading_error(physics), bounds=(-HEADING_BOUND, HEADING_BOUND),
                               margin=HEADING_MARGIN, value_at_margin=0.1))


@SUITE.add("setpoint")
def heading(*, heading: float | None = None, speed: float = CRUISE_SPEED, action: str = "command", random=None,
            params: FishParams | None = None, position_noise: float | None = None,
            heading_noise: float | None = None, environment_kwargs=None):
    """Turn from north to ``heading`` (rad; default: a random target every episode); 40 s by default.

    ``speed`` (m/s) is the autopilot policy's cruise speed meanwhile.
    """
    task = Heading(heading=heading, speed=speed, action=action, random=random,
                   **_noise(position_noise, heading_noise))
    return make_environment(task, params=params, time_limit=TIME_LIMIT, environment_kwargs=environment_kwargs)
