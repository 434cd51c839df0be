"""Deprecated name of :mod:`robofish_mj.openloop` (the open-loop swims), kept so old imports work."""

from __future__ import annotations

import warnings

from . import model, openloop, plant

__all__: list[str] = []

# names swim had that live elsewhere now: the read-outs and checks in plant, the frames in model
_MOVED = {name: plant for name in ("FishState", "check_finite", "check_advanced", "warning_names",
                                   "describe_warnings", "MAX_QVEL", "WARNING_CAUSES")}
_MOVED["euler_zyx"] = model


def __getattr__(name: str):
    home = _MOVED.get(name, openloop if name in openloop.__all__ else None)
    if home is None:
        raise AttributeError(f"module 'robofish_mj.swim' has no attribute {name!r}")
    warnings.warn(f"robofish_mj.swim.{name} moved to {home.__name__}.{name}", DeprecationWarning, stacklevel=2)
    return getattr(home, name)
