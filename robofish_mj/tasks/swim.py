"""``swim``: hold a commanded forward speed (Table 1's speed step, D15).

The fish starts at rest at the origin heading north (plus the seeded noise);
the reward is 1 while the surge speed u is within +-0.02 m/s of the target.
With no ``speed`` option every episode draws its target from the task's
random state, uniform in ``SPEED_RANGE`` (Table 1's 0.1-0.4 m/s).
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from ..params import FishParams
from .base import SUITE, FishTask, make_environment, tolerance

__all__ = ["Swim", "swim", "DEFAULT_SPEED", "SPEED_RANGE", "TIME_LIMIT"]

DEFAULT_SPEED = 0.2  # m/s, the autopilot's reference speed (D15's yaw-run speed)
SPEED_RANGE = (0.1, 0.4)  # m/s, random targets (Table 1's speed steps)
MAX_SPEED = 0.45  # m/s, v_ref saturation (D12)
TIME_LIMIT = 40.0  # s, Table 1 runs (D15)
SPEED_BOUND = 0.02  # m/s, half-width of the full-reward band


def check_speed(name: str, v) -> float:
    """A set-point speed in (0, 0.45] m/s, as float."""
    if not isinstance(v, (int, float)) or not 0.0 < float(v) <= MAX_SPEED:
        raise ValueError(f"{name} must be a speed in (0, {MAX_SPEED}] m/s, got {v!r}")
    return float(v)


class Swim(FishTask):
    """Hold surge speed ``speed`` (m/s; None: drawn every episode in ``SPEED_RANGE``).

    Observations add target_speed and speed_error = target - u (m/s).
    """

    def __init__(self, *, speed: float | None = None, **kwargs) -> None:
        self.random_target = speed is None
        self.target_speed = DEFAULT_SPEED if speed is None else check_speed("speed", speed)
        super().__init__(**kwargs)

    def initialize_episode(self, physics) -> None:
        """A new random target (with ``speed=None``), then the common start."""
        if self.random_target:
            self.target_speed = float(self.random.uniform(*SPEED_RANGE))
        super().initialize_episode(physics)

    def task_observations(self, physics) -> OrderedDict:
        u = float(self.readout(physics).velocity[0])
        out = OrderedDict()  # filled item by item: OrderedDict(**kwargs) costs twice as much
        out["target_speed"] = np.array([self.target_speed])
        out["speed_error"] = np.array([self.target_speed - u])
        return out

    def get_reward(self, physics) -> float:
        v = self.target_speed
        u = float(self.readout(physics).velocity[0])
        return tolerance(u, bounds=(v - SPEED_BOUND, v + SPEED_BOUND), margin=max(0.5 * v, 0.05), value_at_margin=0.1)


@SUITE.add("setpoint")
def swim(*, speed: float | None = None, action: str = "command", random=None, params: FishParams | None = None,
         position_noise: float | None = None, heading_noise: float | None = None, environment_kwargs=None):
    """Swim from rest and hold ``speed`` (m/s; default: a random target every episode); 40 s by default."""
    task = Swim(speed=speed, action=action, random=random, **_noise(position_noise, heading_noise))
    return make_environment(task, params=params, time_limit=TIME_LIMIT, environment_kwargs=environment_kwargs)


def _noise(position_noise, heading_noise) -> dict:
    out = {}
    if position_noise is not None:
        out["position_noise"] = position_noise
    if heading_noise is not None:
        out["heading_noise"] = heading_noise
    return out
