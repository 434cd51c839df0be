"""Deprecated name of the batch half of :mod:`robofish_mj.openloop`, kept so old imports work.

``batch.simulate`` is ``openloop.simulate_batch`` and ``batch.open_loop_controls`` is
``openloop.control_rows``; every other name is the same in ``openloop``.
"""

from __future__ import annotations

import warnings

from . import openloop

__all__: list[str] = []

_RENAMED = {"simulate": "simulate_batch", "open_loop_controls": "control_rows"}
_SAME = ("FishRun", "fish_mass", "head_yaw_rms_deg", "max_abs_joint_deg", "failed_summary", "FAILED_KEYS",
         "batch_inputs")


def __getattr__(name: str):
    if name in _RENAMED or name in _SAME:
        new = _RENAMED.get(name, name)
        warnings.warn(f"robofish_mj.batch.{name} moved to robofish_mj.openloop.{new}", DeprecationWarning,
                      stacklevel=2)
        return getattr(openloop, new)
    raise AttributeError(f"module 'robofish_mj.batch' has no attribute {name!r}")
