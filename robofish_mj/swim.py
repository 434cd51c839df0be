"""Deprecated name of :mod:`robofish_mj.openloop` (the open-loop swims), kept so old imports work."""

from __future__ import annotations

import warnings

from . import openloop

__all__: list[str] = []


def __getattr__(name: str):
    if name in openloop.__all__:
        warnings.warn(f"robofish_mj.swim.{name} moved to robofish_mj.openloop.{name}", DeprecationWarning,
                      stacklevel=2)
        return getattr(openloop, name)
    raise AttributeError(f"module 'robofish_mj.swim' has no attribute {name!r}")
