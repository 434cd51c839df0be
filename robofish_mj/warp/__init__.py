"""MuJoCo Warp batch backend: thousands of open-loop fish stepped at once, on CUDA or Warp's CPU device.

``robofish_mj.warp.simulate`` has the interface of :func:`robofish_mj.openloop.simulate_batch`
and returns the same :class:`robofish_mj.openloop.FishRun` records; the hydrodynamics
run as Warp kernels installed as MuJoCo Warp's per-model passive callback
(:mod:`robofish_mj.warp.hydro_kernel`). Needs the optional extra:
``pip install 'robofish-mj[gpu]'`` (mujoco-warp, warp-lang). Importing this
package does not import Warp; :func:`require` says whether it can run.
"""

from __future__ import annotations

__all__ = ["GPU_HINT", "available", "require", "simulate"]

GPU_HINT = "pip install 'robofish-mj[gpu]'"


def available() -> bool:
    """True if mujoco_warp and warp import."""
    try:
        require()
    except ImportError:
        return False
    return True


def require() -> None:
    """Raise ImportError naming the pip extra if mujoco_warp or warp is missing."""
    try:
        import warp  # noqa: F401
        import mujoco_warp  # noqa: F401
    except ImportError as exc:
        raise ImportError(f"the Warp backend needs mujoco-warp and warp-lang ({exc.name} is missing): {GPU_HINT}") from None


def simulate(*args, **kwargs):
    """:func:`robofish_mj.warp.batch.simulate` (imports Warp on first use)."""
    require()
    from .batch import simulate as _simulate

    return _simulate(*args, **kwargs)
