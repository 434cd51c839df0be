"""The tail drive as a function of the beat phase, and the speed command's split into frequency and amplitude.

A tail gait is periodic in its phase phi (rad), not in time: every driven joint's
wave is a Fourier series W_q(phi) = sum_h [C_hq cos(h phi) + S_hq sin(h phi)] (one
harmonic for the paper's sine gait, several for the fitted body wave). The
actuator controls at amplitude scale a, turning bias b (rad) and phase rate
omega = 2 pi f (rad/s) are

    ctrl_q = s (a W_q + b B_q) + K_q [s' (a W_q + b B_q) + s a omega W_q'(phi)],

with s, s' the start-up ramp and its rate (:func:`robofish_mj.gait.ramp`), B_q the
control per rad of bias (1 for a servo; the joint spring k_j for the raw-torque
drive, which bends the tail by k_j b / k_j) and K_q = k_d / k_p for a PD servo
(the position actuator tracks ref + (k_d/k_p) ref_dot, docs/model.md, "Tail
drive"), 0 for torques. At constant frequency phi = 2 pi f t and this is the
time-based gait of :mod:`robofish_mj.gait` exactly (tests/test_taildrive.py).

When the frequency changes, the phase is integrated, phi(t + dt) = phi(t) + omega dt,
so the references stay continuous: a frequency step bends no joint.

:func:`split_drive` turns the closed loop's speed command (the *drive* u: tail-beat
frequency times amplitude relative to the calibrated gait) into a frequency and an
amplitude scale: frequency first, as fish do (Bainbridge 1958: speed rises with
tail-beat frequency at a roughly constant amplitude), amplitude below the frequency
range and where a turn needs room under the joint limit.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from . import gait as gaits
from .kinematics import wave_joint_fourier
from .params import FishParams, check_range

__all__ = ["TailDrive", "tail_drive", "split_drive", "split_drive_core", "drive_controls_core", "ramp_core", "NACT"]

NACT = 6  # servo references (3), then raw torques (3), in FishIds' servo / motor order


@dataclass(frozen=True, eq=False)
class TailDrive:
    """One pattern's tail drive in phase (see the module docstring); arrays are read-only.

    Attributes:
        cos, sin: C_hq, S_hq at amplitude scale 1, (H + 1, NACT), rad (servo) or N m (torque).
        bias_gain: B_q, control per rad of bias, (NACT,).
        rate_gain: K_q = k_d / k_p (s) for servo controls, 0 for torques, (NACT,).
        ramp_time: start-up ramp (s).
        theta_max_rad: the largest joint reference at amplitude scale 1 and no bias (rad);
            0 for the raw-torque drive (its joint angles are not commanded).
        frequency_Hz: the gait's own frequency f_ref (Hz): drive 1 = this frequency at amplitude 1.
        frequency_range_Hz: (f_min, f_max) the speed command may use (Hz).
        joint_limit_rad: the largest joint reference the split allows, amplitude plus |bias| (rad).
    """

    cos: np.ndarray
    sin: np.ndarray
    bias_gain: np.ndarray
    rate_gain: np.ndarray
    ramp_time: float
    theta_max_rad: float
    frequency_Hz: float
    frequency_range_Hz: tuple[float, float]
    joint_limit_rad: float

    def controls(self, phase, omega, t, amplitude_scale: float = 1.0, bias: float = 0.0) -> np.ndarray:
        """Controls (..., NACT) at phases ``phase`` (rad), phase rate ``omega`` (rad/s, scalar or like
        ``phase``) and times ``t`` (s, for the ramp): the array form of :func:`drive_controls_core`."""
        phase = np.asarray(phase, dtype=float)
        s, ds = gaits.ramp(t, self.ramp_time)
        s = np.broadcast_to(s, phase.shape)[..., None]
        ds = np.broadcast_to(ds, phase.shape)[..., None]
        h = np.arange(self.cos.shape[0])
        arg = phase[..., None] * h
        c, sn = np.cos(arg), np.sin(arg)
        w = c @ self.cos + sn @ self.sin
        dw = (-sn * h) @ self.cos + (c * h) @ self.sin
        wave = amplitude_scale * w + bias * self.bias_gain
        om = np.asarray(omega, dtype=float)[..., None] if np.ndim(omega) else float(omega)
        return s * wave + self.rate_gain * (ds * wave + s * amplitude_scale * om * dw)

    def split(self, drive: float, bias: float) -> tuple[float, float]:
        """(frequency (Hz), amplitude scale (-)) of a speed drive and bias (rad): :func:`split_drive`."""
        return split_drive_core(drive, bias, *self.split_args)

    @property
    def core_args(self) -> tuple:
        """(cos, sin, bias_gain, rate_gain) as :func:`drive_controls_core` takes them."""
        return self.cos, self.sin, self.bias_gain, self.rate_gain

    @property
    def split_args(self) -> tuple[float, float, float, float, float]:
        """(f_ref, f_min, f_max, theta_max, joint_limit) as :func:`split_drive_core` takes them."""
        lo, hi = self.frequency_range_Hz
        return self.frequency_Hz, lo, hi, self.theta_max_rad, self.joint_limit_rad


def _frozen(a) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


@functools.lru_cache(maxsize=64)
def tail_drive(params: FishParams, pattern: str) -> TailDrive:
    """The :class:`TailDrive` of a pattern (gait.PATTERNS) or shaped gait (``wave``) on ``params``'s drive.

    The pattern's amplitude (0 for ``none``) and the wave gait's scale are folded
    into the coefficients; its turning bias is the caller's (gait.pattern_drive).
    """
    pattern, shape = gaits.SHAPED.get(pattern, (pattern, "sine"))
    scale, _ = gaits.pattern_drive(pattern, params.gait)
    g, sv = params.gait, params.servo
    if shape == "wave":
        a, b = wave_joint_fourier()
        wave_cos, wave_sin = a[:, :3] * g.wave_amplitude_scale, b[:, :3] * g.wave_amplitude_scale
    else:
        # theta_j = Theta_j sin(phi - phi_j), phi_j = (j-2) Delta, phi_2 = -lead (gait.servo_references)
        amp = np.radians(np.asarray(g.amplitudes_deg, dtype=float))
        lag = g.phase_lag * np.arange(3) - np.array([math.radians(g.joint2_lead_deg), 0.0, 0.0])
        wave_cos = np.stack([np.zeros(3), -amp * np.sin(lag)])
        wave_sin = np.stack([np.zeros(3), amp * np.cos(lag)])
    cos = np.zeros((wave_cos.shape[0], NACT))
    sin = np.zeros_like(cos)
    bias_gain, rate_gain = np.zeros(NACT), np.zeros(NACT)
    if sv.drive == "servo":
        cos[:, :3], sin[:, :3] = scale * wave_cos, scale * wave_sin
        bias_gain[:3], rate_gain[:3] = 1.0, sv.kd / sv.kp
        phases = np.linspace(0.0, 2.0 * math.pi, 721)
        h = np.arange(cos.shape[0])
        waves = np.cos(phases[:, None] * h) @ cos[:, :3] + np.sin(phases[:, None] * h) @ sin[:, :3]
        theta_max = float(np.max(np.abs(waves)))
    else:
        if shape != "sine":
            raise ValueError(f"the {shape} gait needs the servo drive (servo.drive='servo'), not the raw-torque drive")
        lag = g.torque_phase_lag * np.arange(3)  # T_i = A sin(phi - (i-1) Delta) (gait.torque_commands)
        cos[1, 3:] = -scale * g.torque_amplitude * np.sin(lag)
        sin[1, 3:] = scale * g.torque_amplitude * np.cos(lag)
        bias_gain[3:] = sv.spring_stiffness
        theta_max = 0.0
    return TailDrive(_frozen(cos), _frozen(sin), _frozen(bias_gain), _frozen(rate_gain), float(g.ramp_time),
                     theta_max, float(g.frequency), tuple(float(x) for x in g.frequency_range_Hz),
                     math.radians(g.joint_limit_deg))


def split_drive_core(drive, bias, f_ref, f_min, f_max, theta_max, joint_limit):
    """(frequency f (Hz), amplitude scale a (-)) for a speed drive u >= 0 and a turning bias b (rad).

    Thrust, and so speed, grows with the product f a (docs/decisions.md, "Speed by
    frequency"); the drive is that product relative to the gait's: f a = u f_ref.

    * a_cap = min(1, (joint_limit - |b|) / theta_max): the amplitude the joint limit
      leaves beside the bias (1 for the torque drive, theta_max = 0);
    * f = clip(u f_ref / a_cap, f_min, f_max): frequency first;
    * a = min(u f_ref / f, a_cap): amplitude below f_min (slow swimming, 0 at rest) and
      in turns; above f_max the product falls short (the drive saturates).
    """
    a_cap = 1.0
    if theta_max > 0.0:
        room = (joint_limit - abs(bias)) / theta_max
        a_cap = 0.0 if room < 0.0 else (room if room < 1.0 else 1.0)
    want = drive * f_ref
    f = want / a_cap if a_cap > 0.0 else f_max
    f = f_min if f < f_min else (f_max if f > f_max else f)
    a = want / f
    return f, (a if a < a_cap else a_cap)


def split_drive(drive: float, bias: float, params: FishParams, pattern: str = "forward") -> tuple[float, float]:
    """:func:`split_drive_core` on ``params``'s gait: (frequency (Hz), amplitude scale (-)); checked inputs."""
    check_range("drive", drive, 0.0, 5.0)
    check_range("bias", bias, -math.pi / 2, math.pi / 2, unit="rad")
    return tail_drive(params, pattern).split(drive, bias)


def drive_controls_core(phase, omega, s, ds, cos, sin, bias_gain, rate_gain, a, b, out, dw):
    """Write the controls at one phase into ``out`` (NACT,): the scalar form of :meth:`TailDrive.controls`
    (the per-step closed loop and the compiled one both call it). phase (rad), omega (rad/s), s, ds the
    ramp and its rate (1/s), a the amplitude scale, b the bias (rad); dw (NACT,) scratch (overwritten:
    the wave's d/dphase per joint)."""
    nh, nq = cos.shape
    for q in range(nq):  # ``out`` holds the wave itself until the last loop
        out[q] = 0.0
        dw[q] = 0.0
    for h in range(nh):  # each harmonic's cos and sin once, for every joint
        ch = math.cos(h * phase)
        sh = math.sin(h * phase)
        for q in range(nq):
            out[q] += cos[h, q] * ch + sin[h, q] * sh
            dw[q] += h * (sin[h, q] * ch - cos[h, q] * sh)
    for q in range(nq):
        wave = a * out[q] + b * bias_gain[q]
        out[q] = s * wave + rate_gain[q] * (ds * wave + s * a * omega * dw[q])


def ramp_core(t, ramp_time):
    """(s, s') of the start-up ramp at one time t (s): the scalar form of :func:`robofish_mj.gait.ramp`."""
    if ramp_time <= 0.0:
        return 1.0, 0.0
    x = t / ramp_time
    if x <= 0.0:
        return 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0
    return 0.5 - 0.5 * math.cos(math.pi * x), 0.5 * math.pi / ramp_time * math.sin(math.pi * x)
