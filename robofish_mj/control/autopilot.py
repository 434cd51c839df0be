"""The closed loop without a plant: guidance (Eq. 23) + four RLC channels (Eqs. 24-30).

NumPy only, no mujoco import: a MuJoCo task or the analytic model calls
:meth:`Autopilot.update` with a :class:`Measurement` and applies the returned
:class:`Command`. Channels (docs/decisions.md, "Control channels"; the paper does not name its manipulated
variables):

    speed v (m/s)   -> speed drive u (-), 0..2.5: tail-beat frequency x amplitude relative to the
                       calibrated gait; the plant splits it (frequency first, robofish_mj.taildrive)
    yaw psi (rad)   -> turning bias beta_turn (rad), +-20 deg
    pitch theta     -> x-ballast displacement Delta l_x (m), +-0.015
    roll phi        -> y-ballast displacement Delta l_y (m), +-0.012

Frames and signs (docs/model.md, "Frames and states" and "Ballast mechanism"): earth
NED, Euler angles zyx (roll phi, pitch theta, yaw psi), rad; yaw positive clockwise seen
from above. A positive turning bias gives psi_dot > 0 (toward starboard). Moving the
x-ballast forward (+x) pitches the nose DOWN (tau_y = -m_x g Delta l_x cos theta cos
phi), so the pitch channel has ``direction = -1``; moving the y-ballast to starboard
(+y) rolls to starboard (positive phi), ``direction = +1``.

Modes: ``follow(path)`` (guidance: the moving reference point path(t) is
pursued with Eq. 23, roll held at 0, Eq. 22 + docs/model.md, "Guidance and control") and ``hold(...)``
(direct set points for step tests, D15/D16; a channel without a set point is
open loop, holding its output). Sample-and-hold at T_s = 0.01 s: ``update`` may
be called at every physics step; a new command is computed only once per T_s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Union

import numpy as np

from ..params import check_range
from .core import path_references_core, ring_mean, ring_push, turn_with_feedforward
from .guidance import horizontal_curvature, tangent_angles
from .paths import Path, get_path
from .rlc import ReachingLawController, RLCGains

__all__ = ["CHANNELS", "SPEED_LAWS", "yaw_gains", "AutopilotConfig", "Measurement", "Command", "References", "Autopilot",
           "AutopilotState", "next_sample_time"]

CHANNELS = ("speed", "yaw", "pitch", "roll")
SPEED_LAWS = ("paper", "along_track")  # AutopilotConfig.speed_law
Setpoint = Union[float, Callable[[float], float]]
MIN_DISTANCE = 1e-9  # m: nearer than this the fish sits on path(t) and steers along its tangent (guidance)

# Plant gains the default PI gains were sized for (docs/model.md, "Parameters"; placeholders until
# tuned on the MuJoCo plant). All are rough static/rate gains, per unit command.
# Calibrated on the MuJoCo fish with added mass and the default gait (docs/decisions.md):
_G_SPEED = 0.22  # (m/s) per unit speed drive, measured slope 0.5-2.0: 0.075 m/s at 0.5 (1.8 Hz), 0.18 at 1, 0.40 at 2 (5.7 Hz)
_G_YAW = 1.52  # (rad/s) per rad of bias: +-15 deg of bias turns the fish at 22.9 deg/s (0.164 m/s)
_G_TILT = 30.8  # rad per m of ballast: m_j / (m BG) = 0.008 / (0.0865 * 0.003) (docs/model.md, "Ballast mechanism" and "Parameters")


def _speed_gains() -> RLCGains:
    # Calibrated on the fish with added mass (experiments.run_step_test, 0.1 and 0.4 m/s): K_i G = 0.15 1/s,
    # lambda = K_i/K_p = 1.5 1/s -> 8 % overshoot / 17 s at 0.1 m/s, 0.2 % / 1.6 s at 0.4 m/s. The starting
    # values (K_i G = 0.3, lambda = 3) overshot the 0.1 m/s step by 16 %.
    ki = 0.15 / _G_SPEED
    return RLCGains.from_pi(kp=ki / 1.5, ki=ki, u_min=0.0, u_max=2.5, u0=1.0)


def yaw_gains(wn: float = 0.6, zeta: float = 0.7) -> RLCGains:
    """The yaw channel: a PI on the integrating plant psi_dot = G beta, closed loop s^2 + G K_p s + G K_i
    with natural frequency ``wn`` (rad/s) and damping ``zeta`` (-), G = _G_YAW (calibrated).

    Defaults calibrated on the fish with added mass for set-point steps (Table 1): 3-5 % overshoot,
    6-11 s settling. The starting values (0.7 rad/s, 0.45) overshot 7 %; tracking uses its own
    (control.tracking.track_config)."""
    lim = math.radians(20.0)
    return RLCGains.from_pi(kp=2 * zeta * wn / _G_YAW, ki=wn**2 / _G_YAW, u_min=-lim, u_max=lim, wrap_error=True)


def _pitch_gains() -> RLCGains:
    # Pendulum plant theta_ss = -G Delta l_x (omega_n ~ 3.8 rad/s). Tuned on the MuJoCo plant (hull
    # Magnus lift off; experiments.run_step_test, -15 deg at 0.2 m/s, rate-limited ballast):
    # K_p G = 0.6, K_i G = 2 1/s -> 1.8 s, 1.5 % overshoot (ideal ballast 2.6 s). K_p G = 0.3, K_i G = 3 (the
    # earlier gains) gave 2.7 s and 13 %, at 0.4 m/s (Table 3's speed) a -5 deg step from level overshot
    # 47 % (K_p G = 1: 28 %), and on P2 the depth loop fell into a +-15 deg limit cycle with the ballast
    # saturating. K_p G = 1, K_i G = 3 settles -15 deg in 1.3 s but the 0.1 m/s speed step then wanders
    # out of its 2 % band until ~40 s. At hover no gain settles.
    # Rate limit 0.02 m/s = the actuator's (docs/model.md, "Ballast mechanism"); None = ideal ballast (D17).
    return RLCGains.from_pi(
        kp=0.6 / _G_TILT, ki=2.0 / _G_TILT, u_min=-0.015, u_max=0.015, rate_limit=0.02, direction=-1
    )


def _roll_gains() -> RLCGains:
    # Faster pendulum (omega_n ~ 11 rad/s); phi_ss = +G Delta l_y. Tuned on the MuJoCo plant
    # (20 deg at 0.1 m/s): nearly pure integral, K_i G = 12 1/s, K_p G = 0.03 -> ~0.8 s with the
    # 0.02 m/s rate limit (the ramp alone takes 0.57 s). A larger K_p rings with the tail-beat roll.
    return RLCGains.from_pi(
        kp=0.03 / _G_TILT, ki=12.0 / _G_TILT, u_min=-0.012, u_max=0.012, rate_limit=0.02, direction=1
    )


@dataclass(frozen=True)
class AutopilotConfig:
    """Gains and guidance options of the closed loop (placeholders; starting values in
    docs/model.md, "Parameters").

    Each channel's :class:`RLCGains` carries lambda (1/s), sigma, BL, alpha, K_c,
    limits, u0 and the plant sign. Units of e / u per channel: speed m/s ->
    speed drive (-); yaw rad -> rad; pitch rad -> m; roll rad -> m.

    The default yaw loop (omega_n 0.6 rad/s, zeta 0.7: :func:`yaw_gains`) is sized for Table 1's
    step responses, calibrated on the MuJoCo plant. Path tracking uses its own
    (``robofish_mj.control.tracking.track_config``: a 1 s look-ahead and a 1.6 rad/s,
    zeta 0.5 yaw loop, calibrated on our own path family).
    """

    # v -> speed drive (-), [0, 2.5], u0 = 1 (the calibrated gait at its own frequency). D10.
    speed: RLCGains = field(default_factory=_speed_gains)
    # psi -> beta_turn (rad), +-20 deg, error wrapped. D10, D12.
    yaw: RLCGains = field(default_factory=yaw_gains)
    # theta -> Delta l_x (m), +-0.015, direction -1 (forward ballast = nose down). D10,
    # docs/model.md, "Ballast mechanism".
    pitch: RLCGains = field(default_factory=_pitch_gains)
    # phi -> Delta l_y (m), +-0.012, direction +1. D10, docs/model.md, "Ballast mechanism".
    roll: RLCGains = field(default_factory=_roll_gains)
    # T_s: sampling time of every channel (s). Assumed, D11.
    sample_time: float = 0.01
    # zeta: guidance speed gain (1/s), Eq. (23). Assumed (docs/model.md, "Parameters").
    zeta: float = 4.0
    # v_ref saturation (m/s). D12.
    v_max: float = 0.45
    # Heading look-ahead (s). 0 = the paper: theta_ref, psi_ref and v_ref all from Eq. (23)
    # applied to path(t). > 0 = variant: theta_ref, psi_ref from Eq. (23) applied to
    # path(t + lookahead_time); v_ref still from path(t), so the along-track lag stays
    # ~v/zeta. Why: pure pursuit steers at a point only ~v/zeta = 0.1 m ahead, a lateral
    # loop gain of ~zeta = 4 1/s, which a yaw loop of ~0.7 rad/s (docs/model.md, "Parameters") cannot follow
    # (it circles the target on a toy plant); 1-2 s moves that gain below the yaw bandwidth.
    lookahead_time: float = 0.0
    # Speed law of path mode. "paper": Eq. (23), v_ref = min(zeta |Delta|, v_max), Delta = path(t) - position.
    # "along_track" (variant): v_ref = clip(|path'(t)| + zeta (Delta . tau), 0, v_max), tau the unit path
    # tangent at t: the path speed fed forward plus a signed along-track correction. Why: zeta |Delta| is
    # blind to the sign of the along-track error (a fish ahead of path(t), or off it sideways or in depth,
    # is told to speed up), and it needs zeta ~ 4 1/s for a ~v/zeta lag, far above the speed loop's
    # bandwidth: on the MuJoCo plant the along-track error oscillated, overran the look-ahead point on P2
    # and the fish turned round. The feed-forward lets zeta sit below the speed loop's bandwidth.
    speed_law: str = "paper"
    # Turning bias fed forward per unit of the path's horizontal curvature (rad m; 0 = none, the paper):
    # beta = yaw PI output + turn_feedforward kappa(t + feedforward_lead), clipped to the yaw limits.
    # The fish turns on a radius about inversely proportional to its bias at any speed
    # (robofish envelope), so the bias a curve needs follows from its curvature alone.
    turn_feedforward: float = 0.0
    # Lead of the curvature fed forward (s): the turn builds up over about this long after the bias.
    feedforward_lead_s: float = 0.0
    # Moving-average window of the surge-speed feedback (s). D10: one beat, 1/2.857 Hz = 0.35 s.
    speed_window: float = 0.35

    def __post_init__(self) -> None:
        ts = check_range("sample_time", self.sample_time, 0.0, 1.0, lo_open=True, unit="s")
        for name in CHANNELS:
            g = getattr(self, name)
            if not isinstance(g, RLCGains):
                raise ValueError(f"{name} must be an RLCGains, got {type(g).__name__}")
            if not math.isclose(g.sample_time, ts, rel_tol=1e-12):
                raise ValueError(
                    f"{name}.sample_time must equal sample_time = {ts!r} s, got {g.sample_time!r}; "
                    f"build the channel with RLCGains(..., sample_time={ts!r})"
                )
        check_range("zeta", self.zeta, 0.0, 1e3, unit="1/s")
        check_range("v_max", self.v_max, 0.0, 10.0, lo_open=True, unit="m/s")
        check_range("lookahead_time", self.lookahead_time, 0.0, 60.0, unit="s")
        check_range("speed_window", self.speed_window, 0.0, 10.0, unit="s")
        check_range("turn_feedforward", self.turn_feedforward, 0.0, 10.0, unit="rad m")
        check_range("feedforward_lead_s", self.feedforward_lead_s, 0.0, 10.0, unit="s")
        if self.speed_law not in SPEED_LAWS:
            raise ValueError(f"speed_law must be one of {', '.join(SPEED_LAWS)}; got {self.speed_law!r}")

    @property
    def speed_window_samples(self) -> int:
        """Samples in the speed moving average (>= 1; 1 = raw speed)."""
        return max(1, int(round(self.speed_window / self.sample_time)))


def _vector3(name: str, value) -> np.ndarray:
    a = np.array(value, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Measurement:
    """What the autopilot reads at one instant.

    Attributes:
        position_ned: (x, y, z) in NED (m), shape (3,).
        euler_ned: (roll phi, pitch theta, yaw psi) zyx Euler angles (rad), shape (3,).
        surge_speed: body-x velocity u (m/s), raw (the autopilot beat-averages it).
    """

    position_ned: np.ndarray
    euler_ned: np.ndarray
    surge_speed: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_ned", _vector3("position_ned", self.position_ned))
        object.__setattr__(self, "euler_ned", _vector3("euler_ned", self.euler_ned))
        object.__setattr__(self, "surge_speed", check_range("surge_speed", self.surge_speed, unit="m/s"))


@dataclass(frozen=True)
class Command:
    """The autopilot's outputs (D10).

    Attributes:
        speed_drive: the speed channel's output u (-): tail-beat frequency times amplitude scale relative
            to the calibrated gait (1 = the gait itself); the closed loop splits it into a frequency and
            an amplitude (:func:`robofish_mj.taildrive.split_drive`).
        turn_bias_rad: beta_turn added to every driven joint (rad); > 0 gives psi_dot > 0.
        ballast_x_m: x-ballast displacement Delta l_x from neutral (m); > 0 = forward = nose down.
        ballast_y_m: y-ballast displacement Delta l_y from neutral (m); > 0 = starboard = roll > 0.
    """

    speed_drive: float = 1.0
    turn_bias_rad: float = 0.0
    ballast_x_m: float = 0.0
    ballast_y_m: float = 0.0

    def as_tuple(self) -> tuple[float, float, float, float]:
        """(speed_drive, turn_bias_rad, ballast_x_m, ballast_y_m), in CHANNELS order."""
        return (self.speed_drive, self.turn_bias_rad, self.ballast_x_m, self.ballast_y_m)


@dataclass(frozen=True)
class References:
    """References used at the last sample; None for an open-loop channel.

    Attributes: speed (m/s), yaw (rad), pitch (rad), roll (rad), and the
    beat-averaged surge speed fed back (m/s).
    """

    speed: float | None
    yaw: float | None
    pitch: float | None
    roll: float | None
    speed_feedback: float


@dataclass(frozen=True)
class AutopilotState:
    """The autopilot's memory between two samples (:meth:`Autopilot.state` / :meth:`Autopilot.load_state`).

    Attributes:
        controllers: the four channels' :class:`RLCState`, in CHANNELS order.
        speed_buffer: the speed filter's ring buffer (n, 1) (m/s) (a copy).
        speed_count: samples the speed filter has seen.
        references: the references of the last sample (None before the first).
        turn_ff: the turning bias fed forward at the last sample (rad).
        t0: time of the first sample (s), None before it; the sample clock counts T_s from it.
        t_last: time of the last update (s), None before it.
        next_sample: when the next sample is due (s) (:func:`next_sample_time`; -inf before the first).
    """

    controllers: tuple
    speed_buffer: np.ndarray
    speed_count: int
    references: References | None
    turn_ff: float
    t0: float | None
    t_last: float | None
    next_sample: float


def next_sample_time(t0: float, t: float, sample_time: float) -> float:
    """The sample clock: the first sample time after a sample at t (s), counting T_s periods from t0 (s)."""
    return t0 + (math.floor((t - t0) / sample_time + 1e-6) + 1) * sample_time


class Autopilot:
    """Guidance plus four RLC channels, sampled every T_s (docs/model.md, "Guidance and control",
    "Correction: reaching law" and "Correction: guidance"; docs/decisions.md, "Control channels").

    Example:
        >>> ap = Autopilot()
        >>> ap.follow("p2")
        >>> cmd = ap.update(0.0, Measurement([0, 0, 0], [0, 0, 0], 0.4))
    """

    def __init__(self, config: AutopilotConfig | None = None, *, path: Path | str | None = None) -> None:
        self._config = AutopilotConfig() if config is None else config
        if not isinstance(self._config, AutopilotConfig):
            raise ValueError(f"config must be an AutopilotConfig, got {type(self._config).__name__}")
        self._controllers = {name: ReachingLawController(getattr(self._config, name)) for name in CHANNELS}
        self._path: Path | None = None
        self._setpoints: dict[str, Setpoint] = {}
        self.reset()
        if path is not None:
            self.follow(path)

    # --- configuration --------------------------------------------------------------
    @property
    def config(self) -> AutopilotConfig:
        return self._config

    @property
    def mode(self) -> str:
        """"path" (guidance) or "setpoint"."""
        return "path" if self._path is not None else "setpoint"

    @property
    def path(self) -> Path | None:
        return self._path

    @property
    def controllers(self) -> dict:
        """The four :class:`ReachingLawController` s by channel name (read them, do not step them)."""
        return dict(self._controllers)

    @property
    def last_references(self) -> References | None:
        return self._references

    @property
    def command(self) -> Command:
        """The command currently held."""
        return self._command

    def follow(self, path: Path | str) -> None:
        """Guidance mode: track ``path`` (a :class:`Path`, ``"p1"``, ``"p2"`` or a CSV file)."""
        self._path = get_path(path)
        self._setpoints = {}
        self._forget_errors()

    def hold(
        self,
        *,
        speed: Setpoint | None = None,
        yaw: Setpoint | None = None,
        pitch: Setpoint | None = None,
        roll: Setpoint | None = None,
    ) -> None:
        """Set-point mode: speed (m/s), yaw, pitch, roll (rad), each a float or a function of t (s).

        A channel given None runs open loop and holds its current output (u0
        after a reset): e.g. ``hold(speed=0.2)`` for a speed step, ``hold(speed=0.2,
        yaw=math.radians(20))`` for a yaw step (D15). A function must depend on t alone: a
        compiled closed loop (robofish_mj.native.loop_kernel) evaluates it ahead of the simulation.
        """
        given = {"speed": speed, "yaw": yaw, "pitch": pitch, "roll": roll}
        for name, value in given.items():
            if value is not None and not callable(value):
                check_range(f"{name} set point", value)
        self._path = None
        self._setpoints = {k: v for k, v in given.items() if v is not None}
        self._forget_errors()

    def reset(self, *, command: Command | None = None) -> None:
        """Clear the controller memory and the speed filter.

        Args:
            command: initial outputs u(-1) of the four channels (e.g. the gait
                that gives the initial speed, D13); default each channel's u0.
        """
        init = (None,) * 4 if command is None else command.as_tuple()
        for name, u0 in zip(CHANNELS, init):
            self._controllers[name].reset(u0)
        self._speed_buffer = np.zeros((self._config.speed_window_samples, 1))
        self._speed_count = 0
        self._turn_ff = 0.0  # turning bias fed forward at the last sample (rad)
        self._t0: float | None = None
        self._t_last: float | None = None
        self._next_sample = -math.inf
        self._references: References | None = None
        self._command = self._current_command()

    # --- the loop -------------------------------------------------------------------
    def update(self, t: float, measurement: Measurement) -> Command:
        """Return the command for time t (s); a new one once per T_s, else the held one.

        Args:
            t: simulation time (s), non-decreasing between resets.
            measurement: the plant's state at t.

        Raises:
            ValueError: if t goes backwards (call :meth:`reset` first).
        """
        t = check_range("t", t, unit="s")
        if not isinstance(measurement, Measurement):
            raise ValueError(f"measurement must be a Measurement, got {type(measurement).__name__}")
        if self._t_last is not None and t < self._t_last:
            raise ValueError(f"t went backwards ({t!r} s < {self._t_last!r} s); call reset() before a new run")
        self._t_last = t
        ts = self._config.sample_time
        if t < self._next_sample - 1e-6 * ts:  # tolerance: d.time drifts ~1e-12 s per 1000 steps of adding dt
            return self._command
        self._mark_sample(t)
        self._sample(t, measurement)
        return self._command

    def _mark_sample(self, t: float) -> None:
        # the sample clock: T_s periods counted from the first sample
        if self._t0 is None:
            self._t0 = t
        self._next_sample = next_sample_time(self._t0, t, self._config.sample_time)
        self._t_last = t

    # --- memory (the mj_getState idiom: a compiled loop copies it out and back) ---------
    def state(self) -> AutopilotState:
        """The memory between samples, as a frozen value (arrays copied)."""
        return AutopilotState(
            controllers=tuple(self._controllers[name].state for name in CHANNELS),
            speed_buffer=self._speed_buffer.copy(), speed_count=self._speed_count, references=self._references,
            turn_ff=self._turn_ff, t0=self._t0, t_last=self._t_last, next_sample=self._next_sample)

    def load_state(self, state: AutopilotState) -> None:
        """Carry on from ``state`` (e.g. the memory a compiled loop advanced through the same laws)."""
        if state.speed_buffer.shape != self._speed_buffer.shape:
            raise ValueError(f"state.speed_buffer must have shape {self._speed_buffer.shape}, "
                             f"got {state.speed_buffer.shape}")
        for name, rlc in zip(CHANNELS, state.controllers):
            self._controllers[name].load_state(rlc)
        self._speed_buffer[:] = state.speed_buffer
        self._speed_count = int(state.speed_count)
        self._references = state.references
        self._turn_ff = float(state.turn_ff)
        self._t0, self._t_last, self._next_sample = state.t0, state.t_last, float(state.next_sample)
        self._command = self._current_command()

    def setpoint_samples(self, t) -> np.ndarray:
        """Set points (speed, yaw, pitch, roll) at times t (s), shape t.shape + (4,); NaN = open loop."""
        t = np.asarray(t, dtype=float)
        out = np.full(t.shape + (4,), math.nan)
        for j, name in enumerate(CHANNELS):
            if name in self._setpoints:
                sp = self._setpoints[name]
                for idx in np.ndindex(t.shape):
                    out[idx + (j,)] = self._value(sp, float(t[idx]))
        return out

    def _sample(self, t: float, m: Measurement) -> None:
        v_fb = self._filter_speed(m.surge_speed)
        refs = self._reference_values(t, m)
        roll, pitch, yaw = m.euler_ned
        feedback = {"speed": v_fb, "yaw": yaw, "pitch": pitch, "roll": roll}
        for name in CHANNELS:
            if refs[name] is not None:
                self._controllers[name].update(refs[name], feedback[name])
        self._references = References(**refs, speed_feedback=v_fb)
        self._command = self._current_command()

    def _reference_values(self, t: float, m: Measurement) -> dict:
        if self._path is not None:
            here, ahead, vel, tangent, turn_ff = self.path_samples(t)
            self._turn_ff = float(turn_ff)
            v_ref, psi_ref, theta_ref = path_references_core(
                *(float(x) for x in m.position_ned), *here, *ahead, *vel, *tangent, *self.path_options)
            return {"speed": v_ref, "yaw": psi_ref, "pitch": theta_ref, "roll": 0.0}  # Eqs. (22)-(23)
        return {
            name: (None if name not in self._setpoints else float(self._value(self._setpoints[name], t)))
            for name in CHANNELS
        }

    @property
    def path_options(self) -> tuple:
        """(zeta 1/s, v_max m/s, look-ahead on, along-track speed law, min distance m): the config as
        :func:`robofish_mj.control.core.path_references_core` takes it."""
        cfg = self._config
        return (float(cfg.zeta), float(cfg.v_max), cfg.lookahead_time > 0.0, cfg.speed_law == "along_track",
                MIN_DISTANCE)

    def path_samples(self, t):
        """What path mode reads of the path at time(s) t (s): path(t), path(t + look-ahead) (m),
        path'(t) (m/s), each shape t.shape + (3,), the tangent's (pitch, yaw) (rad), shape t.shape + (2,),
        and the turning bias fed forward, turn_feedforward kappa(t + feedforward_lead_s) (rad), shape t.shape."""
        pth, cfg = self._path, self._config
        if pth is None:
            raise ValueError("path_samples needs path mode: call follow(path) first")
        here = pth.position(t)
        ahead = pth.position(np.asarray(t) + cfg.lookahead_time) if cfg.lookahead_time > 0.0 else here
        vel = pth.velocity(t)
        psi, theta = tangent_angles(vel)
        t_ff = np.asarray(t, dtype=float) + cfg.feedforward_lead_s
        turn_ff = (cfg.turn_feedforward * horizontal_curvature(pth.velocity, t_ff) if cfg.turn_feedforward > 0.0
                   else np.zeros(np.shape(t)))
        return here, ahead, vel, np.stack([theta, psi], axis=-1), turn_ff

    @staticmethod
    def _value(sp: Setpoint, t: float) -> float:
        return check_range("set point", sp(t) if callable(sp) else sp)

    def _filter_speed(self, u: float) -> float:
        # D10: moving average over one tail beat (ring buffer of the last N samples).
        self._speed_count = ring_push(self._speed_buffer, self._speed_count, (u,))
        return float(ring_mean(self._speed_buffer, self._speed_count, 0, self._speed_buffer.shape[0]))

    def _forget_errors(self) -> None:
        # Bumpless switch: keep each output, restart the error history (e(-1) = e(0)).
        for c in self._controllers.values():
            c.reset(c.u)

    def _current_command(self) -> Command:
        u = [self._controllers[name].u for name in CHANNELS]
        if self._turn_ff != 0.0:  # the yaw PI's output plus the bias fed forward, within the yaw limits
            u[1] = turn_with_feedforward(u[1], self._turn_ff, self._config.yaw.u_min, self._config.yaw.u_max)
        return Command(*u)
