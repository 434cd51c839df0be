"""``--backend warp``: the execution backend (robofish_mj.execution) that swims every job in one MuJoCo Warp batch."""

from __future__ import annotations

import functools

from .. import execution
from . import require

__all__ = ["WarpBackend"]


class WarpBackend(execution._Closing):
    """All jobs of a ``run`` as worlds of MuJoCo Warp batches (:func:`robofish_mj.warp.batch.simulate`).

    One device (``workers`` = 1): ``cuda`` when Warp finds a GPU, else Warp's ``cpu``
    device. Same contract and same summaries as the other backends (``execution.evaluate``).

    Args:
        device: Warp device ("cuda", "cuda:N", "cpu"; default: cuda if present, else cpu).

    Raises:
        ImportError: mujoco-warp or warp-lang is missing (the message names ``pip install 'robofish-mj[gpu]'``).
    """

    name = "warp"
    workers = 1

    def __init__(self, *, device: str | None = None):
        require()
        import warp as wp

        # Warp's banner and kernel-load lines would mix into the command's stdout (--json)
        wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)
        from .batch import default_device, simulate

        self.device = device or default_device()
        self._simulate = functools.partial(simulate, device=self.device)

    def run(self, jobs, *, duration, record_every=5, progress=None):
        out = execution.evaluate(jobs, duration=duration, record_every=record_every, simulate=self._simulate)
        if progress is not None:
            progress(len(out))
        return out

    def close(self) -> None:
        pass
