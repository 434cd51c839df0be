"""Feedback filters of the closed loop: the beat-averaged attitude.

NumPy only (no mujoco). Angles in rad, time in s.
"""

from __future__ import annotations

import numpy as np

from .core import remainder_2pi, ring_mean, ring_push, unwrap_turns

__all__ = ["AttitudeFilter", "BEAT_WINDOW"]

BEAT_WINDOW = 0.35  # s, one tail beat at 2.857 Hz (D10)


class AttitudeFilter:
    """Moving means of roll, pitch and unwrapped yaw over per-axis windows, sampled every T_s.

    The tail beat wiggles the head by about +-14 deg in yaw at 2.857 Hz; fed back raw,
    the yaw loop chases it (the speed feedback is averaged the same way:
    docs/decisions.md, "Control channels"). A window of 0 s passes the raw value.

    Args:
        windows_s: (roll, pitch, yaw) averaging windows (s).
        sample_time: T_s (s).
    """

    def __init__(self, windows_s=(0.0, 0.0, BEAT_WINDOW), sample_time: float = 0.01) -> None:
        self._nwin = np.array([max(1, int(round(w / sample_time))) for w in windows_s], dtype=np.int64)
        self._buf = np.zeros((int(self._nwin.max()), 3))
        self.reset()

    def reset(self, yaw: float = 0.0) -> None:
        """Forget the history; ``yaw`` (rad) is the heading the unwrapping starts from."""
        self._count = 0
        self._yaw_prev = float(yaw)
        self._yaw_turns = 0.0

    def __call__(self, euler) -> np.ndarray:
        """Filtered (roll, pitch, yaw) (rad), yaw wrapped to (-pi, pi]; advances the filter."""
        roll, pitch, yaw = (float(x) for x in euler)
        yaw_c, self._yaw_turns = unwrap_turns(yaw, self._yaw_prev, self._yaw_turns)
        self._yaw_prev = yaw
        self._count = ring_push(self._buf, self._count, (roll, pitch, yaw_c))
        n = self._nwin
        return np.array([ring_mean(self._buf, self._count, 0, n[0]), ring_mean(self._buf, self._count, 1, n[1]),
                         remainder_2pi(ring_mean(self._buf, self._count, 2, n[2]))])

    def state(self) -> tuple:
        """(buffer (n, 3), count, yaw_prev, yaw_turns, windows (3,)): the filter's memory, for the native loop."""
        return self._buf, self._count, self._yaw_prev, self._yaw_turns, self._nwin

    def restore(self, count: int, yaw_prev: float, yaw_turns: float) -> None:
        """Take back the memory after the native loop advanced the buffer (in place)."""
        self._count, self._yaw_prev, self._yaw_turns = int(count), float(yaw_prev), float(yaw_turns)
