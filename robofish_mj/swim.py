"""Open-loop swimming on the MuJoCo model: the run behind ``robofish swim``.

``simulate`` builds the model from params, installs the hydrodynamics, drives
the tail with a gait (robofish_mj.gait) and returns a
:class:`robofish_mj.trajectory.Trajectory` in the paper's NED frames.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from . import gait as gaits
from . import model as fishmodel
from . import taildrive
from .params import DEFAULT, FishParams, check_range
from .plant import DivergenceError, Plant  # DivergenceError: what a swim raises, importable from here
from .trajectory import Trajectory

__all__ = [
    "GAITS",
    "OpenLoop",
    "open_loop_controls",
    "simulate",
    "tail_controls",
    "DivergenceError",
]

GAITS = gaits.PATTERNS + tuple(gaits.SHAPED) + gaits.SCHEDULES


def tail_controls(t, params: FishParams, pattern: str, *, amplitude_scale: float = 1.0, bias: float | None = None):
    """Actuator controls of the tail drive at time(s) t at the gait's own frequency: (servo (…,3), motor (…,3)).

    ``pattern`` is one of gait.PATTERNS or a shaped gait (``wave``: the fitted
    body wave, servo drive only). The unused drive gets zeros. ``bias``
    defaults to the pattern's turning bias (rad). The drive is
    :func:`robofish_mj.taildrive.tail_drive` at phase 2 pi f t.
    """
    check_range("amplitude_scale", amplitude_scale, 0.0, 5.0)
    pname = gaits.SHAPED.get(pattern, (pattern, "sine"))[0]
    b = gaits.pattern_drive(pname, params.gait)[1] if bias is None else bias
    check_range("bias", b, -math.pi / 2, math.pi / 2, unit="rad")
    drive = taildrive.tail_drive(params, pattern)
    t = np.asarray(t, dtype=float)
    omega = 2.0 * math.pi * params.gait.frequency
    ctrl = drive.controls(omega * t, omega, t, amplitude_scale, b)
    return ctrl[..., :3], ctrl[..., 3:]


def open_loop_controls(params: FishParams, gait: str, t, *, amplitude_scale: float = 1.0):
    """Servo and motor controls, each (n, 3), of an open-loop gait at times t (s), shape (n,).

    ``gait`` is a pattern, a shaped gait (``wave``) or ``paper`` (D14 schedule);
    ``amplitude_scale`` multiplies the tail-beat amplitude (-).
    """
    if gait not in GAITS:
        raise ValueError(f"gait must be one of {', '.join(GAITS)}; got {gait!r}")
    t = np.asarray(t, dtype=float)
    kw = {"amplitude_scale": amplitude_scale}
    if gait != "paper":
        return tail_controls(t, params, gait, **kw)
    servo, motor = np.zeros(t.shape + (3,)), np.zeros(t.shape + (3,))
    patterns = np.array([gaits.paper_schedule(float(tt)) for tt in t])
    for pat in gaits.PATTERNS:
        mask = patterns == pat
        if mask.any():
            servo[mask], motor[mask] = tail_controls(t[mask], params, pat, **kw)
    # Blend each switch (e.g. +15 deg -> -15 deg of bias at 50 s) over the gait's ramp time, so
    # the servos are not slammed (an instant switch gave a 0.75 N thrust spike).
    rt = params.gait.ramp_time
    for (ts, _), (_, old) in zip(gaits.PAPER_SCHEDULE[1:], gaits.PAPER_SCHEDULE[:-1]):
        sel = (t >= ts) & (t < ts + rt)
        if rt > 0 and sel.any():
            w = gaits.ramp(t[sel] - ts, rt)[0][:, None]
            s_old, m_old = tail_controls(t[sel], params, old, **kw)
            servo[sel] = (1.0 - w) * s_old + w * servo[sel]
            motor[sel] = (1.0 - w) * m_old + w * motor[sel]
    return servo, motor


class OpenLoop:
    """An open-loop swim from rest, stepped one physics step at a time.

    Use as a context manager (it installs the hydrodynamics for its model).
    ``step()`` advances one step; ``advance_to(t)`` steps until simulated time t;
    functions in ``on_step`` are called after every step with this object, so a
    recorder and a video writer can share one run.

    Attributes:
        model, data: the MjModel and MjData.
        hydro: the installed :class:`robofish_mj.hydro.Hydro` (inside the block).
        nstep: steps in ``duration``.  i: steps done.
    """

    def __init__(self, params: FishParams | None = None, *, gait: str = "forward", duration: float = 20.0):
        self.params = p = params or DEFAULT
        if gait not in GAITS:
            raise ValueError(f"gait must be one of {', '.join(GAITS)}; got {gait!r}")
        self.gait = gait
        self.duration = check_range("duration", duration, 0.0, 3600.0, lo_open=True, unit="s")
        self.plant = Plant(p)
        self.model, self.data = self.plant.model, self.plant.data
        self.reader = self.plant.state
        self.dt = self.plant.dt
        self.nstep = int(round(self.duration / self.dt))
        # control held over each step, evaluated at its end
        self.servo, self.motor = open_loop_controls(p, gait, (np.arange(self.nstep) + 1) * self.dt)
        self._servo_ids, self._motor_ids = list(self.reader.ids.servos), list(self.reader.ids.motors)
        self.i = 0
        self.on_step: list[Callable[["OpenLoop"], None]] = []
        self.hydro = None

    def __enter__(self) -> "OpenLoop":
        self.hydro = self.plant.__enter__().hydro
        self.plant.forward()
        return self

    def __exit__(self, *exc) -> None:
        self.plant.__exit__(*exc)

    @property
    def done(self) -> bool:
        return self.i >= self.nstep

    def step(self) -> None:
        """One physics step with the gait's controls; raises DivergenceError on blow-up."""
        d = self.data
        d.ctrl[self._servo_ids] = self.servo[self.i]
        d.ctrl[self._motor_ids] = self.motor[self.i]
        self.plant.step()
        self.i += 1
        if self.i == self.nstep:
            self.plant.check()
        for f in self.on_step:
            f(self)

    def advance_to(self, t: float) -> None:
        """Step until simulated time t (s) or the end of the run."""
        while self.i < self.nstep and self.data.time < t - 0.5 * self.dt:
            self.step()

    def finish(self) -> None:
        """Step to the end of the run."""
        while self.i < self.nstep:
            self.step()


class _Recorder:
    """Samples an OpenLoop into arrays every ``every`` steps."""

    def __init__(self, run: OpenLoop, every: int, progress):
        n = run.nstep // every + 1
        self.every, self.progress, self.k = every, progress, 0
        self.rec = {k: np.zeros((n,) + shape) for k, shape in (
            ("t", ()), ("pos", (3,)), ("eul", (3,)), ("vel", (6,)), ("q", (4,)), ("thrust", ()), ("tip", (3,)), ("bal", (2,)))}

    def sample(self, run: OpenLoop) -> None:
        r, d, rd, k = self.rec, run.data, run.reader, self.k
        r["t"][k] = d.time
        r["pos"][k] = rd.position_ned(d)
        r["eul"][k] = rd.euler_ned(d)
        r["vel"][k] = rd.velocity_body(d)
        r["q"][k] = rd.joint_angles(d)
        r["thrust"][k] = run.hydro.last[6]
        r["tip"][k] = rd.tail_tip_ned(d)
        r["bal"][k] = rd.ballast(d)
        self.k += 1

    def __call__(self, run: OpenLoop) -> None:
        if run.i % self.every == 0:
            self.sample(run)
            if self.progress is not None and run.i % 1000 == 0:
                self.progress(run.data.time)

    def trajectory(self, run: OpenLoop, wall: float) -> Trajectory:
        r, k = self.rec, self.k
        r["eul"][:k, 2] = np.unwrap(r["eul"][:k, 2])
        return Trajectory(
            t=r["t"][:k], position_ned=r["pos"][:k], euler_ned=r["eul"][:k], velocity_body=r["vel"][:k],
            joint_angles=r["q"][:k], fin_thrust=r["thrust"][:k], tail_tip_ned=r["tip"][:k],
            frequency=run.params.gait.frequency, wall_time_s=wall, model="mujoco",
            extra={"ballast": r["bal"][:k], "limiter_active_fraction": run.hydro.limiter_active_fraction()},
            **fishmodel.snout_geometry(run.params),
        )


def simulate(
    params: FishParams | None = None,
    *,
    gait: str = "forward",
    duration: float = 20.0,
    progress: Callable[[float], None] | None = None,
    record_every: int = 1,
    driver: Callable[[OpenLoop], None] | None = None,
) -> Trajectory:
    """Swim open loop from rest and record the run.

    Args:
        params: the fish (default DEFAULT); ``params.servo.drive`` picks servo or raw torque.
        gait: "none", "forward", "ccw", "cw", "wave" or "paper" (the 80 s schedule of Fig. 11, D14).
        duration: simulated time (s), 0 < duration <= 3600.
        progress: called with the simulated time (s) now and then.
        record_every: keep every k-th step in the trajectory.
        driver: ``driver(run)`` steps the :class:`OpenLoop` (e.g. a video writer
            calling ``run.advance_to``); the rest of the run is stepped afterwards.

    Returns:
        Trajectory (model="mujoco"); ``extra`` holds "ballast" (n, 2).

    Raises:
        ValueError: unknown gait or bad duration.
        DivergenceError: if the state blows up.
    """
    if int(record_every) < 1:
        raise ValueError(f"record_every must be an integer >= 1, got {record_every!r}")
    run = OpenLoop(params, gait=gait, duration=duration)
    rec = _Recorder(run, int(record_every), progress)
    wall0 = time.perf_counter()
    with run:
        rec.sample(run)
        run.on_step.append(rec)
        if driver is not None:
            driver(run)
        run.finish()
    return rec.trajectory(run, time.perf_counter() - wall0)
