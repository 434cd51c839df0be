"""``track_p1``, ``track_p2``, ``track``: follow a 3-D path (Table 3, D12, D13).

The fish starts on the path's first point, heading along its initial tangent
(``Path.initial_heading``), at the reference speed |path velocity(0)| (capped
at v_max = 0.45 m/s, D12), plus the seeded noise; the gait has no start-up ramp
(as ``experiments.run_track``). Observations add the reference point path(t)
(``reference``, NED, m), the path error = reference - position in NED
(``path_error``, m) and in the body frame (``path_error_body``: forward,
starboard, down, m), and the reference velocity in the body frame
(``reference_velocity_body``, m/s). Reward: 1 within 5 cm of the reference
point, falling to 0.1 at 0.5 m.

``track`` with no options draws a new smooth random path every episode from
the task's random state (``control.paths.random_path``: speeds, turns, slopes
and depths within the envelope P1 and P2 span; task_kwargs["duration"] sets
its length, default 60 s); the same seed gives the same paths. Or it takes
task_kwargs["path"]: a CSV file (columns t,x,y,z, NED m; see
``control.paths.from_csv``), "p1" / "p2", a ``control.paths.Path``, or a
callable f(t) -> (x, y, z) NED (m) together with task_kwargs["duration"] (s).
The time limit defaults to the path's duration.
"""

from __future__ import annotations

import bisect
import math
import os
from collections import OrderedDict

import numpy as np

from .. import native as _native
from ..control import paths
from ..params import DEFAULT, FishParams
from ..plant import step_times
from .base import SUITE, FishTask, make_environment, substeps, tolerance
from .swim import MAX_SPEED, _noise

__all__ = ["Track", "track", "track_p1", "track_p2", "resolve_path"]

ERROR_BOUND = 0.05  # m, full-reward radius around the reference point
ERROR_MARGIN = 0.5  # m
TABLE_STEPS = 256  # control steps one table of path points covers (Track._path_at)


def _errors_core(ref, vel, position, rotation, out) -> None:
    """out (13,) = [e = reference - position, R^T e, R^T vel, reference, |e|] (NED m, m, m/s, m, m) with
    R (3, 3) body-to-earth: R^T takes earth NED to body axes (forward, starboard, down).

    Every sum runs in index order, so the compiled kernel (``_errors_kernel``) and this function give the
    same bits. numpy's ``e.dot(R)`` and ``np.linalg.norm`` give them too where the BLAS sums in that order
    (the OpenBLAS kernel on the machine this was measured on), else within an ulp.
    """
    for i in range(3):
        out[i] = ref[i] - position[i]
        out[9 + i] = ref[i]
    for j in range(3):
        out[3 + j] = out[0] * rotation[0, j] + out[1] * rotation[1, j] + out[2] * rotation[2, j]
        out[6 + j] = vel[0] * rotation[0, j] + vel[1] * rotation[1, j] + vel[2] * rotation[2, j]
    out[12] = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2])


# one call per control step: compiled where numba imports, else the same function in Python
_errors_kernel = _native.numba.njit(cache=True)(_errors_core) if _native.numba is not None else _errors_core


class _PathTable:
    """path(t) at a run of control-step times (``Track._path_at``), kept as Python floats and row views
    for lookups without numpy scalars: times (K,) s, start / end = its first and last, pos and vel
    the K read-only rows (NED m, m/s), last = the index read last."""

    __slots__ = ("path", "times", "start", "end", "pos", "vel", "last")

    def __init__(self, path, times: np.ndarray, pos: np.ndarray, vel: np.ndarray) -> None:
        self.path = path
        self.times = times.tolist()
        self.start, self.end = self.times[0], self.times[-1]
        self.pos, self.vel = list(pos), list(vel)  # views of read-only arrays: read-only
        self.last = 0


def _check_duration(duration) -> float:
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not math.isfinite(duration) \
            or duration <= 0:
        raise ValueError(f"task_kwargs['duration'] must be a number of seconds > 0, got {duration!r}")
    return float(duration)


def resolve_path(path, duration=None) -> paths.Path | None:
    """A :class:`control.paths.Path` from what ``track`` accepts (see the module docstring).

    None for ``path=None``: the task draws a random path every episode.

    Raises:
        ValueError: a malformed path, a callable without a duration,
            or a duration given for a path that has its own.
        FileNotFoundError: a CSV file that does not exist.
    """
    hint = ("task_kwargs['path'] must be a CSV file (columns t,x,y,z, NED m), 'p1', 'p2', a "
            "robofish_mj.control.paths.Path, or a callable f(t) -> (x, y, z) NED m with task_kwargs['duration'] (s); "
            "leave it out for a random path every episode")
    if path is None:
        if duration is not None:
            _check_duration(duration)
        return None
    if isinstance(path, paths.Path) or isinstance(path, (str, os.PathLike)):
        if duration is not None:
            raise ValueError(f"task_kwargs['duration'] is only for a callable path; {path!r} has its own duration")
        return paths.get_path(path)
    if callable(path):
        if duration is None:
            raise ValueError(f"a callable path needs task_kwargs['duration'] (s, > 0); {hint}")
        p = paths.from_callable(path, _check_duration(duration), name=getattr(path, "__name__", "callable"))
        p0 = p.position(0.0)
        if not np.all(np.isfinite(p0)):
            raise ValueError(f"path function {p.name!r} is not finite at t = 0: {p0.tolist()}")
        return p
    raise ValueError(f"{hint}; got {type(path).__name__} {path!r}")


class Track(FishTask):
    """Follow ``path`` (a :class:`control.paths.Path`), or a new random path every episode.

    Args:
        path: the path; None draws ``control.paths.random_path(self.random, duration=duration)``
            at every episode start (before the initial-state noise).
        duration: length of the random paths (s); only with ``path=None``.
    """

    def __init__(self, *, path: paths.Path | None, duration: float = paths.RANDOM_PATH_DURATION, **kwargs) -> None:
        if path is not None and not isinstance(path, paths.Path):
            raise ValueError(f"path must be a robofish_mj.control.paths.Path or None, got {type(path).__name__}")
        self.random_paths = path is None
        self.duration = float(duration) if path is None else path.duration  # s
        self._table = None  # _PathTable of the coming control steps
        self._path_memo = None  # (path, t, position, velocity) of the last time evaluated off the table
        super().__init__(**kwargs)
        self.path = path if path is not None else paths.random_path(self.random, duration=self.duration)

    def initialize_episode(self, physics) -> None:
        """A new random path (with ``path=None``), then the common start on its first point."""
        if self.random_paths:
            self.path = paths.random_path(self.random, duration=self.duration)
        self._table = None
        super().initialize_episode(physics)

    def initial_pose(self, physics):
        head = self.path.initial_heading()
        v0 = min(float(np.linalg.norm(self.path.velocity(0.0))), MAX_SPEED)
        return self.path.position(0.0), head.yaw, head.pitch, v0

    def reference(self, physics) -> np.ndarray:
        """path(t) at the physics time (NED, m), (3,)."""
        return self._path_at(physics)[0].copy()

    def _path_at(self, physics) -> tuple[np.ndarray, np.ndarray]:
        """(path.position(t), path.velocity(t)) at the physics time t (NED, m and m/s; read-only).

        Read from a table of the coming control steps' times up to the path's duration: MuJoCo's
        own sums of dt (``plant.step_times``), so the same floats d.time will hold, with the path
        evaluated once for all of them (equal to evaluating it at each time to round-off). A time
        inside the table's span but not on it (another control step) is evaluated alone, once per
        time; a time outside the span starts a new table there.
        """
        t = physics.mj_data.time
        tab = self._table
        if tab is not None and tab.path is self.path and tab.start <= t <= tab.end:
            times, last = tab.times, tab.last
            if times[last] != t:  # a new control step's time (not one read again)
                i = last + 1
                if not (i < len(times) and times[i] == t):
                    i = bisect.bisect_left(times, t)
                    if not (i < len(times) and times[i] == t):
                        return self._path_alone(t)
                tab.last = last = i
            return tab.pos[last], tab.vel[last]
        dt = physics.mj_model.opt.timestep
        n = substeps(dt)
        times = step_times(t, dt, TABLE_STEPS * n)[::n]
        times = times[times <= max(t, self.path.duration)]  # no time the path is not asked for anyway
        tab = self._table = _PathTable(self.path, times, *self._evaluate(times))
        return tab.pos[0], tab.vel[0]

    def _path_alone(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(path.position(t), path.velocity(t)), read-only, kept for the last t."""
        memo = self._path_memo
        if memo is None or memo[0] is not self.path or memo[1] != t:
            memo = self._path_memo = (self.path, t, *self._evaluate(t))
        return memo[2], memo[3]

    def _evaluate(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(path.position(t), path.velocity(t)) at a time or an array of times, read-only."""
        pos, vel = self.path.position(t), self.path.velocity(t)
        pos.setflags(write=False)
        vel.setflags(write=False)
        return pos, vel

    def path_error(self, physics) -> np.ndarray:
        """reference - position (NED, m), (3,)."""
        return self._errors(physics)[0:3].copy()

    def _errors(self, physics) -> np.ndarray:
        """[path error = reference - position, the same in the body frame, the reference velocity in
        the body frame, reference, the error's norm] (NED m, m, m/s, m, m), (13,), once per control step
        (``per_readout``): a fresh array each control step, whose views ``task_observations`` hands out
        as the observation (it runs last in the step: edit neither before)."""
        return self.per_readout(physics, self._path_errors)

    def _path_errors(self, physics, r) -> np.ndarray:
        ref, vel = self._path_at(physics)
        out = np.empty(13)
        _errors_kernel(ref, vel, r.position, r.rotation, out)
        return out

    def task_observations(self, physics) -> OrderedDict:
        e = self._errors(physics)  # this control step's own array (see _errors)
        out = OrderedDict()
        out["reference"] = e[9:12]
        out["path_error"] = e[0:3]
        out["path_error_body"] = e[3:6]
        out["reference_velocity_body"] = e[6:9]
        return out

    def get_reward(self, physics) -> float:
        if getattr(self.path_error, "__func__", None) is _TRACK_PATH_ERROR:  # the norm computed with the error
            e = float(self._errors(physics)[12])
        else:  # an override's error (a subclass's, or one set on the instance)
            err = np.asarray(self.path_error(physics), dtype=float)
            e = math.sqrt(err.dot(err))  # np.linalg.norm's sum of squares
        return tolerance(e, bounds=(0.0, ERROR_BOUND), margin=ERROR_MARGIN, value_at_margin=0.1)


_TRACK_PATH_ERROR = Track.path_error  # the reward reads the norm _errors computed with it


def _track_env(pth: paths.Path | None, *, action, random, params, position_noise, heading_noise, environment_kwargs,
               duration: float | None = None):
    p = (params or DEFAULT)
    if not isinstance(p, FishParams):
        raise ValueError(f"params must be a robofish_mj.params.FishParams, got {type(p).__name__}")
    p = p.replace(gait__ramp_time=0.0)  # starts at reference speed: no start-up ramp (experiments.run_track)
    length = pth.duration if pth is not None else (duration or paths.RANDOM_PATH_DURATION)
    task = Track(path=pth, duration=length, action=action, random=random, **_noise(position_noise, heading_noise))
    return make_environment(task, params=p, time_limit=length, environment_kwargs=environment_kwargs)


@SUITE.add("tracking")
def track_p1(*, action: str = "command", random=None, params: FishParams | None = None,
             position_noise: float | None = None, heading_noise: float | None = None, environment_kwargs=None):
    """P1, the descending sinusoid (D13); 60 s by default."""
    return _track_env(paths.p1(), action=action, random=random, params=params, position_noise=position_noise,
                      heading_noise=heading_noise, environment_kwargs=environment_kwargs)


@SUITE.add("tracking")
def track_p2(*, action: str = "command", random=None, params: FishParams | None = None,
             position_noise: float | None = None, heading_noise: float | None = None, environment_kwargs=None):
    """P2, the descending helix (D13); 64 s by default."""
    return _track_env(paths.p2(), action=action, random=random, params=params, position_noise=position_noise,
                      heading_noise=heading_noise, environment_kwargs=environment_kwargs)


@SUITE.add("tracking")
def track(*, path=None, duration: float | None = None, action: str = "command", random=None,
          params: FishParams | None = None, position_noise: float | None = None,
          heading_noise: float | None = None, environment_kwargs=None):
    """A random path every episode, or a user path (see the module docstring); the path's duration by default."""
    return _track_env(resolve_path(path, duration), action=action, random=random, params=params,
                      position_noise=position_noise, heading_noise=heading_noise,
                      environment_kwargs=environment_kwargs, duration=duration)
