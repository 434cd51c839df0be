"""Step tests, stairs and tracking runs of the closed loop, and their results (the paper's Tables 1-3).

Runs (D13, D15-D17):

* :func:`run_step_test` - one set-point step, psi(0) = 0; the record's t = 0 is the step.
  speed: from the steady state of the Table 1 set point before it (TABLE1_SPEED_CHAIN,
  0 -> 0.1 -> 0.2 -> 0.3 -> 0.4 m/s): at rest with the drive at 0 for the first, else a
  WARMUP_S closed-loop hold of the previous set point (not in the record); the step changes the
  set point only, the controllers' memory and command carry over. yaw: from rest, the speed loop
  holding v_ref = 0.2 m/s from the open-loop drive for it (D15). pitch / roll: from steady swimming
  at TILT_STEP_SPEED (0.2 m/s; the same warm-up, attitude level; ``tilt_speed=0`` = hover, tail
  still). Measured: at hover the pitch pendulum is almost undamped and no gain set settled
  (overshoot 40-250 %); swimming adds hydrodynamic damping. Ideal ballast (D17): the ballast
  command is not rate limited (the slide still has its ~25 ms position-servo lag); rate-limited:
  0.02 m/s.
* :func:`run_tilt_step` - roll and pitch stepped together (Table 2's step, 20 and -15 deg), from
  steady swimming at TILT_TOGETHER_SPEED; :func:`run_stairs` - Table 2's stairs (D16).
* :func:`run_track` - path tracking; the fish starts on the path's first point, aligned with its
  initial tangent, at the reference speed. ``guidance="ours"`` (default,
  :func:`~robofish_mj.control.tracking.track_config`: look-ahead steering, path speed fed forward) or
  ``"paper"`` (Eq. 23 as the paper states it).

Settling band (documented choice): 2 % of the step, for angles at least ANGLE_BAND_FLOOR_DEG
(0.5 deg), on the one-beat mean (:func:`beat_mean`: the mean over one tail beat of the commanded
frequency, centred) for the swimming runs, because the tail-beat ripple alone exceeds a 2 % band
of small steps; pitch/roll at hover use the raw signal. Overshoot (``overshoot_pct``) is taken on
the same signal as settling; ``overshoot_raw_pct`` is on the raw one (speed ripple alone is a few
per cent of a 0.1 m/s step). The band used is reported in ``StepResult.settling_band``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .closedloop import ClosedLoop
from .control import metrics
from .control.autopilot import AutopilotConfig, Command
from .control.filters import BEAT_WINDOW
from .control.paths import Path, get_path
from .control.speed_map import speed_to_drive
from .control.tracking import guidance_config
from .params import DEFAULT, FishParams, check_range
from .trajectory import Trajectory, moving_mean

__all__ = ["StepResult", "TrackResult", "run_step_test", "run_track", "STEP_CHANNELS", "beat_average", "beat_mean",
           "table1_initial_speed", "TABLE1_SPEED_CHAIN", "run_tilt_step", "TiltStepResult", "run_stairs",
           "StairsResult"]

STEP_CHANNELS = ("speed", "yaw", "pitch", "roll")
YAW_STEP_SPEED = 0.2  # m/s, D15
# m/s, swim speed of the pitch / roll steps: swimming damps the pitch pendulum, which never settles at hover;
# at 0.1 m/s the beat sits at its 2.4 Hz floor, near the roll pendulum's 1.75 Hz, and roll does not settle.
TILT_STEP_SPEED = {"pitch": 0.2, "roll": 0.2}
TILT_TOGETHER_SPEED = 0.2  # m/s, swim speed of roll and pitch stepped together (run_tilt_step) and of the stairs
ANGLE_BAND_FLOOR_DEG = 0.5  # deg, smallest settling half-band for the angle channels
WARMUP_S = 20.0  # s, closed-loop hold of the starting state before a speed or tilt step (not in the record)
TABLE1_SPEED_CHAIN = (0.0, 0.1, 0.2, 0.3, 0.4)  # m/s: Table 1's speeds; each step starts from the one before


# --- step tests ----------------------------------------------------------------------

def beat_average(t: np.ndarray, y: np.ndarray, window: float = BEAT_WINDOW) -> np.ndarray:
    """Centred moving mean of y over ``window`` seconds (:func:`robofish_mj.trajectory.moving_mean`)."""
    return moving_mean(t, y, window)


def beat_mean(t: np.ndarray, y: np.ndarray, frequency_Hz: np.ndarray) -> np.ndarray:
    """Centred mean of y (n,) over one tail beat of the commanded frequency f(t) (Hz, (n,), e.g. ``traj.extra["drive"][:, 0]``).

    The beat phase is phi(t) = int f dt (turns); sample i's value is the time mean of y over the stretch
    where phi lies within half a turn of phi(t_i), so the beat and its harmonics cancel at any frequency,
    also while it changes (a fixed window of 0.35 s, one beat at 2.857 Hz, keeps 8 % of a 3.1 Hz beat).
    Near the ends the one-beat window is shifted inside the record; a record shorter than one beat gives
    its mean everywhere.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.size < 2:
        return y.copy()
    f = np.maximum(np.asarray(frequency_Hz, dtype=float), 1e-3)
    dt = np.diff(t)
    phi = np.concatenate(([0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * dt)))  # turns
    area = np.concatenate(([0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * dt)))  # int y dt
    if phi[-1] <= 1.0:
        return np.full_like(y, area[-1] / (t[-1] - t[0]))
    lo = np.clip(phi - 0.5, phi[0], phi[-1] - 1.0)
    hi = lo + 1.0
    t_lo, t_hi = np.interp(lo, phi, t), np.interp(hi, phi, t)
    return (np.interp(t_hi, t, area) - np.interp(t_lo, t, area)) / (t_hi - t_lo)


@dataclass
class StepResult:
    """One step response (speed in m/s; yaw/pitch/roll in degrees), t from 0 s at the step.

    Attributes:
        channel, setpoint, initial: the step (units as above).
        t, y: time (s) and raw response; y_avg: beat-averaged response.
        overshoot_pct: % of the step on ``settling_signal`` (the one-beat mean when swimming);
            overshoot_raw_pct: the same on the raw signal.
        settling_time_s: 2 % settling (None = never settled), on ``settling_signal``.
        reach_time_s: when ``settling_signal`` first reaches the set point (None = never).
        warmup: the last 5 s before the step, one-beat means (empty without a warm-up): warmup_s,
            speed_mean_mps, speed_span_mps, roll_mean_deg, pitch_mean_deg, yaw_mean_deg, speed_drive.
        settling_band: band half-width used (units of y); settling_band_pct: that as % of the step.
        steady_state_error: mean(setpoint - y) over the last 5 s.
        peak_deviation: max |y - setpoint| (for a zero step).
    """

    channel: str
    setpoint: float
    initial: float
    t: np.ndarray
    y: np.ndarray
    y_avg: np.ndarray
    overshoot_pct: float | None
    overshoot_raw_pct: float | None
    settling_time_s: float | None
    settling_band: float
    settling_band_pct: float | None
    settling_signal: str
    steady_state_error: float
    peak_deviation: float
    ideal_ballast: bool
    sim_time_s: float
    wall_time_s: float
    reach_time_s: float | None = None
    warmup: dict = field(default_factory=dict)
    record: Trajectory | None = field(repr=False, default=None)  # the run from the step on (t from 0 s)
    physics: dict = field(default_factory=dict)  # closed_loop_physics(): recoil, limiter, joint range

    def summary(self) -> dict:
        return {**self.physics,
            "channel": self.channel, "setpoint": self.setpoint, "initial": self.initial,
            "overshoot_pct": self.overshoot_pct, "reach_time_s": self.reach_time_s, "warmup": self.warmup,
            "overshoot_raw_pct": self.overshoot_raw_pct,
            "settling_time_s": self.settling_time_s, "settling_band_pct": self.settling_band_pct,
            "settling_band": self.settling_band, "settling_signal": self.settling_signal,
            "steady_state_error": self.steady_state_error, "peak_deviation": self.peak_deviation,
            "ideal_ballast": self.ideal_ballast, "sim_time_s": self.sim_time_s, "wall_time_s": self.wall_time_s,
        }


def closed_loop_physics(loop: ClosedLoop, rec: Trajectory) -> dict:
    """What a closed-loop run did to the fish: the recoil amplitudes (:meth:`ClosedLoop.recoil`),
    the fin-force limiter's activity and the largest driven-joint angle (deg)."""
    joints = rec.joint_angles[:, :3]
    return {**loop.recoil(rec), "limiter_active_fraction": rec.extra["limiter_active_fraction"],
            "max_abs_joint_deg": float(np.degrees(np.max(np.abs(joints)))) if joints.size else math.nan}


def table1_initial_speed(value: float) -> float:
    """The speed (m/s) a Table 1 speed step to ``value`` starts from: the set point before it in
    TABLE1_SPEED_CHAIN (0 -> 0.1 -> 0.2 -> 0.3 -> 0.4 m/s), i.e. the largest chain value below ``value``."""
    below = [v for v in TABLE1_SPEED_CHAIN if v < value - 1e-12]
    return max(below) if below else 0.0


def _step_result(loop: ClosedLoop, rec: Trajectory, t_step: float, channel: str, value: float, initial: float, *,
                 averaged: bool, ideal_ballast: bool, warmup: dict) -> StepResult:
    """The step metrics of ``channel`` from a run's record whose set point stepped at ``t_step`` (s).

    The beat mean is taken over the whole run, so that it is centred at the step too; the result
    keeps the rows from the step on, with t from 0 s.
    """
    t_all = rec.t
    y_all = rec.velocity_body[:, 0] if channel == "speed" else np.degrees(
        rec.euler_ned[:, {"roll": 0, "pitch": 1, "yaw": 2}[channel]])
    avg_all = beat_mean(t_all, y_all, rec.extra["drive"][:, 0])
    keep = t_all >= t_step - 1e-9
    if t_step > 0.0:
        rec = rec.select(keep)
        rec.t = rec.t - t_step
    t, y, y_avg = rec.t, y_all[keep], avg_all[keep]
    step = value - initial
    sig = y_avg if averaged else y
    # 2 % of the step; for angles at least ANGLE_BAND_FLOOR_DEG.
    if channel == "speed":
        band = 0.02 * abs(step) if step != 0.0 else 0.005
    else:
        band = max(0.02 * abs(step), ANGLE_BAND_FLOOR_DEG)
    if step != 0.0:
        os_pct = metrics.overshoot(sig, setpoint=value, initial=initial)
        os_raw = metrics.overshoot(y, setpoint=value, initial=initial)
        band_pct = 100.0 * band / abs(step)
        beyond = np.sign(step) * (sig - value) >= 0.0
        reach = float(t[np.argmax(beyond)]) if np.any(beyond) else None
    else:
        os_pct = os_raw = band_pct = reach = None
    ts = metrics.settling_time(t, sig, setpoint=value, band_abs=band)
    return StepResult(
        channel=channel, setpoint=value, initial=initial, t=t, y=y, y_avg=y_avg, overshoot_pct=os_pct,
        overshoot_raw_pct=os_raw, settling_time_s=ts, settling_band=band, settling_band_pct=band_pct,
        settling_signal="beat-averaged" if averaged else "raw",
        steady_state_error=metrics.steady_state_error(t, sig, setpoint=value, window=5.0),
        peak_deviation=metrics.peak_deviation(sig, setpoint=value), ideal_ballast=ideal_ballast,
        sim_time_s=float(t[-1]), wall_time_s=rec.wall_time_s, reach_time_s=reach, warmup=warmup, record=rec,
        physics=closed_loop_physics(loop, rec),
    )


def _run_with_warmup(loop: ClosedLoop, setpoints: dict, before: dict, warmup_s: float, duration: float,
                     record_every: int, progress: Callable[[float], None] | None) -> tuple[Trajectory, dict]:
    """Hold ``before`` (set points, SI) for ``warmup_s`` s under closed loop, then ``setpoints`` for
    ``duration`` s, in one run: the controllers' memory and command carry over the step.

    Returns the whole record and the warm-up's last 5 s, beat-averaged: {"warmup_s", "speed_mean_mps",
    "speed_span_mps", "roll_mean_deg", "pitch_mean_deg", "yaw_mean_deg", "speed_drive"} (the drive at the
    step), empty without a warm-up. ``progress`` gets the run's time scaled to ``duration``.
    """
    ap = loop.autopilot
    if warmup_s > 0.0:
        ap.hold(**{k: (lambda t, a=before[k], b=v: a if t < warmup_s - 1e-9 else b) for k, v in setpoints.items()})
    else:
        ap.hold(**setpoints)
    total = warmup_s + duration
    cb = None if progress is None else (lambda t: progress(t * duration / total))
    rec = loop.run(total, record_every=record_every, progress=cb)
    info: dict = {}
    if warmup_s > 0.0:
        t, f = rec.t, rec.extra["drive"][:, 0]
        last = (t >= warmup_s - 5.0) & (t < warmup_s - 1e-9)
        u = beat_mean(t, rec.velocity_body[:, 0], f)[last]
        att = [float(np.degrees(np.mean(beat_mean(t, rec.euler_ned[:, j], f)[last]))) for j in range(3)]
        i_step = int(np.argmax(t >= warmup_s - 1e-9))
        info = {"warmup_s": warmup_s, "speed_mean_mps": float(np.mean(u)), "speed_span_mps": float(np.ptp(u)),
                "roll_mean_deg": att[0], "pitch_mean_deg": att[1], "yaw_mean_deg": att[2],
                "speed_drive": float(rec.extra["command"][i_step, 0])}
    return rec, info


def run_step_test(channel: str, value: float, *, duration: float = 40.0, ideal_ballast: bool = False,
                  params: FishParams | None = None, config: AutopilotConfig | None = None,
                  record_every: int = 10, progress: Callable[[float], None] | None = None,
                  tilt_speed: float | None = None, initial_speed: float | None = None,
                  warmup_s: float = WARMUP_S) -> StepResult:
    """One Table 1 / Table 2 set-point step, psi(0) = 0; the record's t = 0 is the step.

    speed: from the steady state of ``initial_speed`` (default :func:`table1_initial_speed`: the set
    point before ``value`` in Table 1's chain 0 -> 0.1 -> 0.2 -> 0.3 -> 0.4 m/s). From 0 the fish is at
    rest with the speed drive at 0, which is that steady state exactly; otherwise it starts at
    ``initial_speed`` with the open-loop drive for it (speed_to_drive), holds ``initial_speed`` under
    closed loop for ``warmup_s`` s (not in the record; its last 5 s are in ``StepResult.warmup``), then
    the set point steps with the controller's memory and command carried over (no pre-set command).
    yaw: from rest, the speed loop holding YAW_STEP_SPEED from the open-loop drive for it (D15).
    pitch / roll: from steady swimming at ``tilt_speed`` (default TILT_STEP_SPEED; the same warm-up,
    attitude held level); ``tilt_speed=0`` = from hover, tail still, no warm-up.

    Args:
        channel: "speed" (value in m/s, 0..0.45) or "yaw" / "pitch" / "roll" (degrees, within +-45).
        value: the set point.
        duration: simulated seconds after the step.
        ideal_ballast: D17 - no ballast rate limit.
        initial_speed: speed steps only (m/s, 0..0.45).
        warmup_s: closed-loop hold before the step (s) where there is one.
        progress: gets the run's time, warm-up included, scaled to ``duration``.

    Returns:
        StepResult in m/s (speed) or degrees (angles).
    """
    if channel not in STEP_CHANNELS:
        raise ValueError(f"channel must be one of {', '.join(STEP_CHANNELS)}; got {channel!r}")
    if channel == "speed":
        value = check_range("speed set point", value, 0.0, 0.45, unit="m/s")
    else:
        value = check_range(f"{channel} set point", value, -45.0, 45.0, unit="deg")
        if initial_speed is not None:
            raise ValueError(f"initial_speed applies to speed steps only, got channel {channel!r}")
    duration = check_range("duration", duration, 0.0, 3600.0, lo_open=True, unit="s")
    warmup_s = check_range("warmup_s", warmup_s, 0.0, 600.0, unit="s")
    p = params or DEFAULT
    loop = ClosedLoop(p, config=config, ideal_ballast=ideal_ballast)
    tilt = channel in ("pitch", "roll")
    if tilt_speed is None:
        tilt_speed = TILT_STEP_SPEED.get(channel, 0.0)
    tilt_speed = check_range("tilt_speed", tilt_speed, 0.0, 0.45, unit="m/s")
    level = {"yaw": 0.0, "pitch": 0.0, "roll": 0.0}
    if channel == "speed":
        v0 = table1_initial_speed(value) if initial_speed is None else check_range(
            "initial_speed", initial_speed, 0.0, 0.45, unit="m/s")
        if v0 > 0.0:
            loop.reset(speed=v0, command=Command(speed_drive=speed_to_drive(v0)))
        else:
            loop.reset(speed=0.0, command=Command(speed_drive=0.0))
            warmup_s = 0.0
        rec, warm = _run_with_warmup(loop, {"speed": value, **level}, {"speed": v0, **level}, warmup_s, duration,
                                     record_every, progress)
        initial = v0
    elif channel == "yaw":
        loop.reset(speed=0.0, command=Command(speed_drive=speed_to_drive(YAW_STEP_SPEED)))
        rec, warm = _run_with_warmup(loop, {"speed": YAW_STEP_SPEED, **level, "yaw": math.radians(value)}, {}, 0.0,
                                     duration, record_every, progress)
        initial = 0.0
    else:
        sp = {"pitch": 0.0, "roll": 0.0, channel: math.radians(value)}
        if tilt_speed > 0.0:
            loop.reset(speed=tilt_speed, command=Command(speed_drive=speed_to_drive(tilt_speed)))
            rec, warm = _run_with_warmup(loop, {"speed": tilt_speed, "yaw": 0.0, **sp},
                                         {"speed": tilt_speed, **level}, warmup_s, duration, record_every, progress)
        else:  # hover: tail still, speed and yaw open loop
            loop.reset(speed=0.0, command=Command(speed_drive=0.0))
            rec, warm = _run_with_warmup(loop, sp, {}, 0.0, duration, record_every, progress)
        initial = 0.0
    averaged = not tilt or tilt_speed > 0.0
    return _step_result(loop, rec, warm.get("warmup_s", 0.0), channel, value, initial, averaged=averaged,
                        ideal_ballast=ideal_ballast, warmup=warm)


@dataclass
class TiltStepResult:
    """Roll and pitch stepped together from one run (Table 2's step, "roll and pitch motions together").

    Attributes:
        roll, pitch: each channel's :class:`StepResult` (degrees), sharing one record.
        speed_mps: the swim speed held meanwhile (m/s).
    """

    roll: StepResult
    pitch: StepResult
    speed_mps: float
    ideal_ballast: bool

    def summary(self) -> dict:
        return {"speed_mps": self.speed_mps, "ideal_ballast": self.ideal_ballast,
                "roll": self.roll.summary(), "pitch": self.pitch.summary()}


def run_tilt_step(roll_deg: float = 20.0, pitch_deg: float = -15.0, *, speed: float = TILT_TOGETHER_SPEED,
                  duration: float = 10.0, warmup_s: float = WARMUP_S, ideal_ballast: bool = False,
                  params: FishParams | None = None, config: AutopilotConfig | None = None, record_every: int = 10,
                  progress: Callable[[float], None] | None = None) -> TiltStepResult:
    """Roll and pitch stepped at the same instant (Table 2's step: roll 20 deg, pitch -15 deg together;
    the paper's Fig. 18a), from steady swimming at ``speed`` (m/s) with yaw 0 and the attitude held level
    for ``warmup_s`` s, as :func:`run_step_test` does for one channel. Metrics per channel as there."""
    roll_deg = check_range("roll set point", roll_deg, -45.0, 45.0, unit="deg")
    pitch_deg = check_range("pitch set point", pitch_deg, -45.0, 45.0, unit="deg")
    speed = check_range("speed", speed, 0.0, 0.45, lo_open=True, unit="m/s")
    duration = check_range("duration", duration, 0.0, 3600.0, lo_open=True, unit="s")
    warmup_s = check_range("warmup_s", warmup_s, 0.0, 600.0, unit="s")
    loop = ClosedLoop(params or DEFAULT, config=config, ideal_ballast=ideal_ballast)
    loop.reset(speed=speed, command=Command(speed_drive=speed_to_drive(speed)))
    rec, warm = _run_with_warmup(
        loop, {"speed": speed, "yaw": 0.0, "roll": math.radians(roll_deg), "pitch": math.radians(pitch_deg)},
        {"speed": speed, "yaw": 0.0, "roll": 0.0, "pitch": 0.0}, warmup_s, duration, record_every, progress)
    t_step = warm.get("warmup_s", 0.0)
    res = {ch: _step_result(loop, rec, t_step, ch, v, 0.0, averaged=True, ideal_ballast=ideal_ballast, warmup=warm)
           for ch, v in (("roll", roll_deg), ("pitch", pitch_deg))}
    return TiltStepResult(roll=res["roll"], pitch=res["pitch"], speed_mps=speed, ideal_ballast=ideal_ballast)


@dataclass
class StairsResult:
    """Roll and pitch stairs run together (Table 2, D16). Angles in degrees.

    Attributes:
        t: time (s), (n,); roll, pitch: responses (deg), (n,); reference: (n, 2) roll, pitch (deg).
        levels: per channel, a list of {"start_s", "from_deg", "to_deg", "overshoot_pct",
            "settling_time_s"} (settling measured from the start of the level; None = not settled).
    """

    t: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    reference: np.ndarray
    levels: dict
    ideal_ballast: bool
    wall_time_s: float

    def summary(self) -> dict:
        return {"levels": self.levels, "ideal_ballast": self.ideal_ballast, "wall_time_s": self.wall_time_s}


STAIRS_ROLL_DEG = (-20.0, 0.0, 20.0)  # D16: 2-s stairs
STAIRS_PITCH_DEG = (20.0, 0.0, 20.0)


def run_stairs(*, level_time: float = 2.0, roll_deg=STAIRS_ROLL_DEG, pitch_deg=STAIRS_PITCH_DEG,
               speed: float = TILT_TOGETHER_SPEED, warmup_s: float = WARMUP_S, ideal_ballast: bool = False,
               params: FishParams | None = None, config: AutopilotConfig | None = None, record_every: int = 10,
               progress: Callable[[float], None] | None = None) -> StairsResult:
    """Roll and pitch stairs at once (Table 2's "stairs", levels per D16), swimming at ``speed`` (m/s).

    The fish first swims level at ``speed`` for ``warmup_s`` s (yaw, roll and pitch held at 0; not in
    the record), as :func:`run_tilt_step`; then each level lasts ``level_time`` s. Per level, settling
    (2 % of the step, at least ANGLE_BAND_FLOOR_DEG) and overshoot are measured on the one-beat mean of
    the attitude (:func:`beat_mean`).
    """
    level_time = check_range("level_time", level_time, 0.0, 60.0, lo_open=True, unit="s")
    speed = check_range("speed", speed, 0.0, 0.45, lo_open=True, unit="m/s")
    warmup_s = check_range("warmup_s", warmup_s, 0.0, 600.0, unit="s")
    levels = {"roll": [math.radians(v) for v in roll_deg], "pitch": [math.radians(v) for v in pitch_deg]}
    n = len(levels["roll"])
    if len(levels["pitch"]) != n or n < 1:
        raise ValueError("roll_deg and pitch_deg must have the same number (>= 1) of levels")

    def staircase(values):
        return lambda t: 0.0 if t < warmup_s - 1e-9 else values[min(int((t - warmup_s) // level_time), n - 1)]

    loop = ClosedLoop(params or DEFAULT, config=config, ideal_ballast=ideal_ballast)
    loop.reset(speed=speed, command=Command(speed_drive=speed_to_drive(speed)))
    loop.autopilot.hold(speed=speed, yaw=0.0, roll=staircase(levels["roll"]), pitch=staircase(levels["pitch"]))
    total = warmup_s + n * level_time
    cb = None if progress is None else (lambda t: progress(t * n * level_time / total))
    rec = loop.run(total, record_every=record_every, progress=cb)
    keep = rec.t >= warmup_s - 1e-9
    t = rec.t[keep] - warmup_s
    out = {}
    ref = np.zeros((t.size, 2))
    for j, ch in enumerate(("roll", "pitch")):
        y = np.degrees(beat_mean(rec.t, rec.euler_ned[:, j], rec.extra["drive"][:, 0]))[keep]
        vals = [math.degrees(v) for v in levels[ch]]
        ref[:, j] = [vals[min(int(tt // level_time), n - 1)] for tt in t]
        rows = []
        for k, target in enumerate(vals):
            prev = 0.0 if k == 0 else vals[k - 1]
            sel = (t >= k * level_time) & (t <= (k + 1) * level_time)
            ts, ys = t[sel] - k * level_time, y[sel]
            step = target - prev
            band = max(0.02 * abs(step), ANGLE_BAND_FLOOR_DEG)
            rows.append({
                "start_s": k * level_time, "from_deg": prev, "to_deg": target,
                "overshoot_pct": metrics.overshoot(ys, setpoint=target, initial=prev) if step else None,
                "settling_time_s": metrics.settling_time(ts, ys, setpoint=target, band_abs=band),
            })
        out[ch] = rows
    return StairsResult(t=t, roll=np.degrees(rec.euler_ned[keep, 0]), pitch=np.degrees(rec.euler_ned[keep, 1]),
                        reference=ref, levels=out, ideal_ballast=ideal_ballast, wall_time_s=rec.wall_time_s)


@dataclass
class TrackResult:
    """A path-tracking run (Table 3).

    Attributes:
        path: the Path; t (n,), position (n, 3), reference (n, 3) NED m; error = reference - position.
        rmse_m: per-axis RMSE [x, y, z] (m), Eq. (31); rmse_3d_m: 3-D RMSE (m).
        mean_speed_mps: path length travelled by the fish / time.
    """

    path: Path
    t: np.ndarray
    position: np.ndarray
    reference: np.ndarray
    euler: np.ndarray
    u: np.ndarray
    command: np.ndarray
    rmse_m: np.ndarray
    rmse_3d_m: float
    mean_speed_mps: float
    duration_s: float
    sim_time_s: float
    wall_time_s: float  # s of stepping, after the set-up (setup_time_s)
    joint_angles: np.ndarray | None = None  # theta_2..theta_5 (rad), (n, 4)
    setup_time_s: float = 0.0  # s to install the callbacks and load the compiled loop before stepping
    physics: dict = field(default_factory=dict)  # closed_loop_physics(): recoil, limiter, joint range
    guidance: str = "ours"  # the guidance law (GUIDANCES), or "custom" for a config given to run_track
    trajectory: Trajectory | None = None  # the run's whole record (ClosedLoop.run), what a video replays

    def summary(self) -> dict:
        return {**self.physics, "path": self.path.name, "guidance": self.guidance, "rmse_m": [float(v) for v in self.rmse_m], "rmse_3d_m": self.rmse_3d_m,
                "mean_speed_mps": self.mean_speed_mps, "duration_s": self.duration_s,
                "sim_time_s": self.sim_time_s, "wall_time_s": self.wall_time_s, "setup_time_s": self.setup_time_s}


def run_track(path, *, duration: float | None = None, params: FishParams | None = None,
              config: AutopilotConfig | None = None, guidance: str | None = None, ideal_ballast: bool = False,
              record_every: int = 10, progress: Callable[[float], None] | None = None) -> TrackResult:
    """Track ``path`` ("p1", "p2", a CSV file or a Path) with Eq. (23) guidance or our variant of it (D12, D13).

    ``guidance`` (:data:`~robofish_mj.control.tracking.GUIDANCES`) names the law,
    :func:`~robofish_mj.control.tracking.guidance_config`: "ours" (the default) or "paper" (the paper's Eq. 23
    on our fish). Or give ``config``, used as it is (the result's guidance is then
    "custom"), but not both. The fish starts at the path's first point, heading along its initial
    tangent at the reference speed |path velocity(0)|; the gait starts at full amplitude (no ramp).
    ``duration`` defaults to the path's.
    """
    if config is not None and guidance is not None:
        raise ValueError(f"give guidance or config, not both (got guidance {guidance!r} and a config)")
    if config is None:
        guidance = "ours" if guidance is None else guidance
        config = guidance_config(guidance)
    else:
        guidance = "custom"
    pth = get_path(path)
    dur = pth.duration if duration is None else check_range("duration", duration, 0.0, 3600.0, lo_open=True,
                                                            unit="s")
    p = (params or DEFAULT)
    p = p.replace(gait__ramp_time=0.0)
    loop = ClosedLoop(p, config=config, ideal_ballast=ideal_ballast)
    head = pth.initial_heading()
    v0 = float(np.linalg.norm(pth.velocity(0.0)))
    v0 = min(v0, loop.config.v_max)
    loop.reset(pth.position(0.0), yaw=head.yaw, pitch=head.pitch, speed=v0)
    loop.autopilot.follow(pth)
    rec = loop.run(dur, record_every=record_every, progress=progress)
    t = rec.t
    ref = pth.position(t)
    err = ref - rec.position_ned
    steps = np.linalg.norm(np.diff(rec.position_ned, axis=0), axis=1)
    mean_speed = float(np.sum(steps) / max(t[-1] - t[0], 1e-12))
    return TrackResult(path=pth, t=t, position=rec.position_ned, reference=ref, euler=rec.euler_ned,
                       u=rec.velocity_body[:, 0], command=rec.extra["command"], rmse_m=np.asarray(metrics.rmse(err)),
                       rmse_3d_m=metrics.rmse_3d(err), mean_speed_mps=mean_speed, duration_s=dur,
                       sim_time_s=float(t[-1]), wall_time_s=rec.wall_time_s, joint_angles=rec.joint_angles,
                       setup_time_s=rec.extra["setup_time_s"], physics=closed_loop_physics(loop, rec),
                       guidance=guidance, trajectory=rec)
