"""numba kernels: the compiled fast paths, each checked against its Python reference.

* ``_ffi`` -- what the kernels share: intrinsics (raw memory, calls into libmujoco through
  addresses), process symbols, mjData field offsets, cache stamps.
* ``hydro_kernel`` -- the passive-force kernel (buoyancy, fin, added mass: the cores of
  ``robofish_mj.hydro_core`` compiled) and the native callback's registry, which
  ``robofish_mj.hydro.installed`` edits through :func:`register` / :func:`unregister`.
* ``block`` -- a dm-control task's control step in one call: :func:`~robofish_mj.native.block.step_rows`
  (a ctrl row, then one MuJoCo step, for each row, and the state check),
  :func:`~robofish_mj.native.block.read_state` (the common read-outs in NED) and
  :func:`~robofish_mj.native.block.step_read` (the two in one call: a control step and its read-outs).
* ``loop_kernel`` -- the compiled closed loop (:func:`~robofish_mj.native.loop_kernel.run_samples`,
  its record columns and parameter layouts).

This package imports ``_ffi`` and ``hydro_kernel`` only, so installing the hydrodynamics loads
no more than it needs; ``block`` and ``loop_kernel`` are imported by the modules that use them
(``from robofish_mj.native import loop_kernel``). numba is optional: without it
:func:`available` is False and :data:`numba` is None.
"""

from __future__ import annotations

from ._ffi import available, drop_stale_cache, numba, require
from .hydro_kernel import CAPACITY, callback, callback_address, kernel_args, register, set_fallback, unregister

__all__ = [
    "available",
    "require",
    "numba",
    "drop_stale_cache",
    "CAPACITY",
    "callback",
    "callback_address",
    "kernel_args",
    "register",
    "unregister",
    "set_fallback",
]
