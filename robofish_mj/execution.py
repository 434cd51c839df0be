"""Execution backends: where the open-loop swims of a sweep or an optimisation run.

A *job* is one open-loop swim from rest (:class:`Job`: a FishParams, its gait
and amplitude scale); every backend runs a list of jobs through the same
function, :func:`evaluate`: :func:`robofish_mj.openloop.simulate_batch` with
``errors="record"`` for ``local`` and ``ray``, which therefore give the same
numbers for the same jobs, bit for bit (each fish is integrated on its own;
chunking, threads and processes do not change it), or another batch function
with its interface (``warp``: float32, close to the C path but not equal).

Backends:
    local  today's threads: chunks of jobs through ``mujoco.rollout`` on all
           cores of this machine; no extra dependency.
    ray    Ray tasks, one chunk of jobs per task, each task pinned to
           ``num_cpus=1`` with a one-thread rollout. ``ray.init()`` joins the
           cluster at ``RAY_ADDRESS`` when it is set (or the latest ``ray start``
           on this machine), and otherwise starts a local one, so the same
           command runs on a laptop and on a cluster. The hydrodynamics
           callback is a per-process MuJoCo global: each worker installs its own
           (``hydro.installed`` inside :func:`evaluate`). Needs
           ``pip install 'robofish-mj[cluster]'``.
    warp   every job a world of one MuJoCo Warp batch (``robofish_mj.warp``), on
           ``cuda`` when Warp finds a GPU, else on Warp's CPU device; float32,
           checked against the C path in tests/test_warp.py. Needs
           ``pip install 'robofish-mj[gpu]'``.

The interface (how another backend, e.g. a GPU batch, plugs in):

    class MyBackend:
        name = "mine"
        workers: int                     # parallel workers, for reports
        def run(self, jobs, *, duration, record_every=5, progress=None) -> list[dict]: ...
        def close(self) -> None: ...

    execution.register("mine", MyBackend)   # factory(**options) -> backend

``run`` returns one dict per job, in order: the keys of
``openloop.FishRun.summary`` (SI units: surge_speed_mps, cost_of_transport,
max_abs_roll_deg, head_yaw_rms_deg, max_abs_joint_deg, ...) plus ``"error"``
(None, or why that fish failed, its metrics then NaN); ``progress(n_done)``
is called as jobs finish. :func:`create` builds a backend by name and
``options`` it does not know are an error; backends are context managers
(``with execution.create("ray") as b: ...``). ``BACKENDS`` lists the names.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass
from typing import Callable, Protocol, Sequence

from .params import FishParams

__all__ = ["Job", "Backend", "LocalBackend", "RayBackend", "BACKENDS", "register", "create", "evaluate", "CLUSTER_HINT"]

CLUSTER_HINT = "pip install 'robofish-mj[cluster]'"


@dataclass(frozen=True)
class Job:
    """One open-loop swim from rest: the fish (its gait inside), gait name and amplitude scale (-)."""

    params: FishParams
    gait: str = "forward"
    amplitude_scale: float = 1.0


class Backend(Protocol):
    """Runs jobs; see the module docstring for the contract."""

    name: str
    workers: int

    def run(self, jobs: Sequence[Job], *, duration: float, record_every: int = 5,
            progress: Callable[[int], None] | None = None) -> list[dict]: ...

    def close(self) -> None: ...


def evaluate(jobs: Sequence[Job], *, duration: float, record_every: int = 5, nthread: int | None = None,
             native: bool = True, simulate: Callable | None = None) -> list[dict]:
    """Swim ``jobs`` in one batch (``openloop.simulate_batch``, errors recorded); one summary dict per job.

    A job whose params cannot be built into a model (``model.derive`` raises
    ValueError, e.g. link lengths that leave no room for the hull's centre of
    gravity) gets that message as its ``error`` and NaN metrics; the others run.
    ``simulate`` replaces ``openloop.simulate_batch`` (and its ``nthread``/``native``) by another
    batch function with its other keywords, e.g. ``robofish_mj.warp.simulate``.

    Returns:
        len(jobs) dicts: ``openloop.FishRun.summary`` plus "error" (str or None).
    """
    from . import openloop
    from . import model as fishmodel

    out: list[dict | None] = [None] * len(jobs)
    ok = []
    for i, job in enumerate(jobs):
        try:
            fishmodel.derive(job.params)
        except ValueError as exc:
            out[i] = dict(openloop.failed_summary(), error=str(exc))
            continue
        ok.append(i)
    if ok:
        run_batch = simulate or functools.partial(openloop.simulate_batch, nthread=nthread, native=native)
        runs = run_batch(
            [jobs[i].params for i in ok], gaits=[jobs[i].gait for i in ok],
            amplitude_scales=[jobs[i].amplitude_scale for i in ok], duration=duration,
            record_every=record_every, errors="record",
        )
        for i, r in zip(ok, runs):
            out[i] = dict(r.summary, error=r.error)
    return out  # type: ignore[return-value]


def _chunks(n: int, size: int) -> list[range]:
    return [range(i, min(i + size, n)) for i in range(0, n, size)]


class _Closing:
    """Context-manager support for backends (``close`` on exit)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LocalBackend(_Closing):
    """Threads on this machine: chunks of ``chunk`` jobs, each one ``mujoco.rollout`` over ``threads`` threads.

    Args:
        threads: rollout threads (default: all cores).
        chunk: jobs per batch (bounds the memory of the rollout states).
        native: as for ``hydro.installed``.
    """

    name = "local"

    def __init__(self, *, threads: int | None = None, chunk: int = 64, native: bool = True):
        if not (isinstance(chunk, int) and chunk >= 1):
            raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
        self.threads, self.chunk, self.native = threads, chunk, native
        self.workers = threads or os.cpu_count() or 1

    def run(self, jobs, *, duration, record_every=5, progress=None):
        out: list[dict] = []
        for part in _chunks(len(jobs), self.chunk):
            out.extend(evaluate([jobs[i] for i in part], duration=duration, record_every=record_every,
                                nthread=self.threads, native=self.native))
            if progress is not None:
                progress(len(out))
        return out

    def close(self) -> None:
        pass


def _import_ray():
    """The ray module, or ImportError naming the extra that installs it."""
    try:
        import ray
    except ImportError:
        raise ImportError(f"--backend ray needs Ray, which is not installed: {CLUSTER_HINT}") from None
    return ray


def _ray_evaluate(jobs, duration, record_every, native):
    """The body of one Ray task: one chunk on one CPU (one rollout thread), in the worker's process."""
    return evaluate(jobs, duration=duration, record_every=record_every, nthread=1, native=native)


class RayBackend(_Closing):
    """Ray tasks, one chunk of jobs per task, each on one CPU.

    Joins a running Ray (``ray.is_initialized()``: left running on close), else
    ``ray.init()`` (RAY_ADDRESS, the latest local ``ray start``, or a new local
    cluster; shut down on close if this backend started it).

    Args:
        chunk: jobs per task (default: spread the jobs over about 4 tasks per
            cluster CPU, at most 16 a task).
        native: as for ``hydro.installed``.

    Raises:
        ImportError: Ray is not installed (the message names the extra).
    """

    name = "ray"

    def __init__(self, *, chunk: int | None = None, native: bool = True):
        if chunk is not None and not (isinstance(chunk, int) and chunk >= 1):
            raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
        self._ray = ray = _import_ray()
        self._started = not ray.is_initialized()
        if self._started:
            ray.init(logging_level="ERROR", log_to_driver=False)
        self.chunk, self.native = chunk, native
        self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        # a task on one CPU; Ray sets OMP_NUM_THREADS to the task's CPUs, the rollout runs on one thread
        self._task = ray.remote(num_cpus=1)(_ray_evaluate)

    def run(self, jobs, *, duration, record_every=5, progress=None):
        ray = self._ray
        size = self.chunk or max(1, min(16, math.ceil(len(jobs) / (4 * self.workers))))
        parts = _chunks(len(jobs), size)
        refs = [self._task.remote([jobs[i] for i in part], duration, record_every, self.native) for part in parts]
        index = {ref: k for k, ref in enumerate(refs)}
        results: list = [None] * len(parts)
        pending, done = list(refs), 0
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                k = index[ref]
                results[k] = ray.get(ref)
                done += len(parts[k])
            if progress is not None:
                progress(done)
        return [s for part in results for s in part]

    def close(self) -> None:
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
        self._started = False


class WarpBackend(_Closing):
    """``warp``: all jobs of a ``run`` as worlds of MuJoCo Warp batches (:func:`robofish_mj.warp.batch.simulate`).

    One device (``workers`` = 1): ``cuda`` when Warp finds a GPU, else Warp's ``cpu``
    device. Same contract and same summaries as the other backends (:func:`evaluate`).

    Args:
        device: Warp device ("cuda", "cuda:N", "cpu"; default: cuda if present, else cpu).

    Raises:
        ImportError: mujoco-warp or warp-lang is missing (the message names ``pip install 'robofish-mj[gpu]'``).
    """

    name = "warp"
    workers = 1

    def __init__(self, *, device: str | None = None):
        from .warp import require

        require()
        import warp as wp

        # Warp's banner and kernel-load lines would mix into the command's stdout (--json)
        wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)
        from .warp.batch import default_device, simulate

        self.device = device or default_device()
        self._simulate = functools.partial(simulate, device=self.device)

    def run(self, jobs, *, duration, record_every=5, progress=None):
        out = evaluate(jobs, duration=duration, record_every=record_every, simulate=self._simulate)
        if progress is not None:
            progress(len(out))
        return out

    def close(self) -> None:
        pass


BACKENDS: dict[str, Callable[..., Backend]] = {"local": LocalBackend, "ray": RayBackend, "warp": WarpBackend}


def register(name: str, factory: Callable[..., Backend]) -> None:
    """Add a backend: ``factory(**options)`` returns an object with ``run`` and ``close`` (module doc)."""
    if not (isinstance(name, str) and name.isidentifier()):
        raise ValueError(f"backend name must be an identifier, got {name!r}")
    BACKENDS[name] = factory


def create(name: str, **options) -> Backend:
    """The backend called ``name`` (BACKENDS), built with ``options`` that are not None.

    Raises:
        ValueError: unknown name.
        ImportError: the backend's dependency is missing (message says what to install).
    """
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}; got {name!r}")
    return BACKENDS[name](**{k: v for k, v in options.items() if v is not None})
