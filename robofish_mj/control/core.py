"""Scalar cores of the closed loop: the one implementation of each control law.

Plain ``math`` on floats (and in-place updates of small float arrays), no numpy
array creation and no objects, so that the same source runs interpreted (the
Python autopilot, :mod:`robofish_mj.control.autopilot`, the reference) and
compiled with ``numba.njit`` (the native closed loop, :mod:`robofish_mj.native.loop_kernel`),
as :mod:`robofish_mj.hydro`'s force cores do for the hydrodynamics (ARCHITECTURE rule 12).

Frames and units as in :mod:`robofish_mj.control.guidance` (NED, m, rad) and
:mod:`robofish_mj.control.rlc` ([e], [u], s).
"""

from __future__ import annotations

import math

__all__ = ["TWO_PI", "wrap_scalar", "remainder_2pi", "rlc_core", "tangent_core", "pursuit_core", "path_references_core",
           "turn_with_feedforward", "ring_push", "ring_mean", "unwrap_turns"]

TWO_PI = 2.0 * math.pi


def wrap_scalar(a: float) -> float:
    """An angle wrapped to (-pi, pi] (rad); values already inside are returned bit-exact."""
    if -math.pi < a <= math.pi:
        return a
    return math.pi - (math.pi - a) % TWO_PI


def remainder_2pi(a: float) -> float:
    """a - 2 pi round(a / 2 pi) (rad): the nearest representative of a in [-pi, pi]."""
    return a - TWO_PI * round(a / TWO_PI)


def rlc_core(u_prev, e_prev, reference, measurement, lam, sigma, bl, alpha, k_c, ts, u_min, u_max, rate_step,
             direction, wrap):
    """One sample of the reaching-law controller, Eqs. (26)-(30)
    (docs/model.md, "Guidance and control" and "Correction: reaching law").

    Args: the previous output u(k-1) ([u]) and error e(k-1) ([e], NaN before the first
    sample: e(-1) = e(0)), r(k) and y(k) ([e]), the gains of :class:`~robofish_mj.control.rlc.RLCGains`
    (lambda 1/s, sigma, BL, alpha 1/s, K_c, T_s s, u_min, u_max), ``rate_step`` = the
    largest |du| per sample ([u]; < 0 = no rate limit), ``direction`` +-1 and ``wrap``
    (angle channel: e and e(k) - e(k-1) wrapped to (-pi, pi]).

    Returns:
        (u(k), e(k), S(k), saturated).
    """
    e = reference - measurement
    if wrap:
        e = wrap_scalar(e)
    if e_prev != e_prev:  # NaN: first sample, D11
        e_prev = e
    de = e - e_prev
    if wrap:
        de = wrap_scalar(de)  # the error crossing +-pi is not a 2 pi jump
    s = lam * e + de / ts  # Eq. (26)
    x = s / bl
    sat = -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)  # Eq. (27) on S/BL
    du = direction * k_c * (sigma * sat + alpha * s)  # Eqs. (28), (30)
    if rate_step >= 0.0:
        du = -rate_step if du < -rate_step else (rate_step if du > rate_step else du)
    u_free = u_prev + du
    u = u_min if u_free < u_min else (u_max if u_free > u_max else u_free)  # clamp = anti-windup
    return u, e, s, (u_free > u_max) or (u_free < u_min)


def tangent_core(dx, dy, dz):
    """Yaw and pitch (rad) of a direction (NED): (atan2(d_y, d_x), -atan2(d_z, |d_xy|)); Eq. (23)'s angles."""
    return math.atan2(dy, dx), -math.atan2(dz, math.hypot(dx, dy))  # atan2 instead of tan^-1 (D12)


def pursuit_core(px, py, pz, qx, qy, qz, zeta, v_max, use_coincident, coincident_theta, coincident_psi,
                 min_distance):
    """Eq. (23) for one target (NED, m): (theta_ref, psi_ref, v_ref, |Delta|), Delta = q - p (D12).

    theta_ref = -atan2(Delta_z, |Delta_xy|) (rad, nose up > 0), psi_ref = atan2(Delta_y, Delta_x)
    wrapped to (-pi, pi], v_ref = min(zeta |Delta|, v_max) (m/s). With ``use_coincident``, where
    |Delta| < min_distance (m) the angles are (coincident_theta, wrapped coincident_psi) instead.
    """
    dx, dy, dz = qx - px, qy - py, qz - pz
    distance = math.sqrt(dx * dx + dy * dy + dz * dz)
    psi, theta = tangent_core(dx, dy, dz)  # NED: diving = nose down
    if use_coincident and distance < min_distance:
        theta, psi = coincident_theta, coincident_psi
    return theta, wrap_scalar(psi), min(zeta * distance, v_max), distance  # psi: -pi -> pi


def path_references_core(px, py, pz, hx, hy, hz, ax, ay, az, vx, vy, vz, tangent_pitch, tangent_yaw, zeta, v_max,
                         lookahead, along_track, min_distance):
    """References of path mode (Eqs. 22-23 and the AutopilotConfig variants): (v_ref, psi_ref, theta_ref).

    Args:
        px, py, pz: fish position (NED, m).
        hx, hy, hz: path(t) (m); ax, ay, az: path(t + lookahead_time) (m, used if ``lookahead``);
        vx, vy, vz: path'(t) (m/s, used if ``along_track``).
        tangent_pitch, tangent_yaw: the path tangent's angles at t (rad), the references
            when the fish sits on path(t) (|Delta| < min_distance, m).
        zeta (1/s), v_max (m/s): Eq. (23)'s gain and the D12 cap.
        lookahead: steer at path(t + lookahead_time) instead of path(t).
        along_track: v_ref = clip(|path'| + zeta (Delta . tau), 0, v_max) instead of Eq. (23)'s.
    """
    theta, psi, v_ref, _ = pursuit_core(px, py, pz, hx, hy, hz, zeta, v_max, True, tangent_pitch, tangent_yaw,
                                        min_distance)
    if lookahead:  # variant: steer at a point further along the path
        theta, psi, _, _ = pursuit_core(px, py, pz, ax, ay, az, zeta, v_max, False, 0.0, 0.0, min_distance)
    if along_track:  # variant: path speed fed forward + signed along-track error
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        along = ((hx - px) * vx + (hy - py) * vy + (hz - pz) * vz) / speed if speed > 0.0 else 0.0
        v = speed + zeta * along
        v_ref = 0.0 if v < 0.0 else (v_max if v > v_max else v)
    return v_ref, psi, theta


def ring_push(buf, count, values):
    """Store ``values`` (buf.shape[1] numbers) as sample number ``count`` of the ring buffer ``buf``; returns count + 1."""
    i = count % buf.shape[0]
    for j in range(buf.shape[1]):
        buf[i, j] = values[j]
    return count + 1


def ring_mean(buf, count, col, window):
    """Mean of column ``col`` over the last min(window, count) samples of a ring buffer (newest first)."""
    n = buf.shape[0]
    k = min(window, count, n)
    total = 0.0
    for i in range(k):
        total += buf[(count - 1 - i) % n, col]
    return total / k


def unwrap_turns(yaw, yaw_prev, turns):
    """Continuous yaw: (yaw + turns', turns') with turns' removing the 2 pi jump from yaw_prev (rad)."""
    turns -= TWO_PI * round((yaw - yaw_prev) / TWO_PI)
    return yaw + turns, turns


def turn_with_feedforward(u_pi, turn_ff, u_min, u_max):
    """The turning bias applied (rad): the yaw PI's output plus the bias fed forward, clipped to [u_min, u_max]."""
    b = u_pi + turn_ff
    return u_min if b < u_min else (u_max if b > u_max else b)
