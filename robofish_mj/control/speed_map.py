"""The speed map: the open-loop speed drive for a surge speed, measured on the default MuJoCo plant.

NumPy only (no mujoco). A calibration, not a law: the table below was measured with the
MuJoCo fish and holds for the default parameters only. It seeds the autopilot's initial
command (u(-1)) so that a run started at a speed keeps it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["speed_to_drive"]

# Measured on the default plant: steady beat-averaged u (m/s) against the speed drive (frequency first,
# taildrive.split_drive: 2.4 Hz at 0.25-0.75, 2.86 / 4.29 / 5.71 / 7.14 Hz at 1-2.5), 30 s from rest,
# yaw / pitch / roll held at 0 by the autopilot, mean over 18-30 s.
_DRIVE_TABLE = ((0.0, 0.0406, 0.0877, 0.1295, 0.1829, 0.3031, 0.4030, 0.4342),
                (0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5))


def speed_to_drive(v: float) -> float:
    """Speed drive that gives roughly steady surge speed v (m/s) on the default plant (measured table)."""
    return float(np.interp(v, *_DRIVE_TABLE))
