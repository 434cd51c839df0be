"""NumPy versions of :mod:`robofish_mj.control.core`'s laws, for many samples in one call.

The scalar cores are the one implementation the closed loop runs (interpreted and compiled);
these give the same numbers elementwise for arrays (a path evaluated at many times, a grid of
errors), as whole-array NumPy operations instead of a Python call per element.
``tests/test_control.py`` checks each against its scalar core, element by element, on random
inputs and at the branch edges: bit for bit where only arithmetic and ``np.mod`` are involved, to
1e-15 where NumPy's ``arctan2``/``hypot`` round differently from ``math``'s in the last bit.
``benchmarks/array_laws.py`` measures the gain.

Frames and units as in :mod:`robofish_mj.control.guidance` (NED, m, rad) and
:mod:`robofish_mj.control.rlc` ([e], [u], s).
"""

from __future__ import annotations

import math

import numpy as np

from .core import TWO_PI

__all__ = ["wrap_array", "tangent_array", "pursuit_array", "rlc_array"]


def wrap_array(a: np.ndarray) -> np.ndarray:
    """:func:`~robofish_mj.control.core.wrap_scalar` elementwise: angles wrapped to (-pi, pi] (rad)."""
    a = np.asarray(a, dtype=float)
    inside = (a > -math.pi) & (a <= math.pi)
    return np.where(inside, a, math.pi - np.mod(math.pi - a, TWO_PI))


def tangent_array(dx, dy, dz) -> tuple[np.ndarray, np.ndarray]:
    """:func:`~robofish_mj.control.core.tangent_core` elementwise: (yaw, pitch) (rad) of NED directions."""
    dx, dy, dz = (np.asarray(x, dtype=float) for x in (dx, dy, dz))
    return np.arctan2(dy, dx), -np.arctan2(dz, np.hypot(dx, dy))


def pursuit_array(p: np.ndarray, q: np.ndarray, zeta: float, v_max: float, use_coincident: bool,
                  coincident_theta, coincident_psi, min_distance: float):
    """:func:`~robofish_mj.control.core.pursuit_core` elementwise (Eq. 23): positions ``p`` and targets
    ``q`` (NED, m, broadcastable (..., 3)) -> (theta_ref, psi_ref, v_ref, distance) arrays (...)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    dx, dy, dz = q[..., 0] - p[..., 0], q[..., 1] - p[..., 1], q[..., 2] - p[..., 2]
    distance = np.sqrt(dx * dx + dy * dy + dz * dz)
    psi, theta = tangent_array(dx, dy, dz)
    if use_coincident:
        near = distance < min_distance
        theta = np.where(near, coincident_theta, theta)
        psi = np.where(near, coincident_psi, psi)
    return theta, wrap_array(psi), np.minimum(zeta * distance, v_max), distance


def rlc_array(u_prev, e_prev, reference, measurement, lam, sigma, bl, alpha, k_c, ts, u_min, u_max, rate_step,
              direction, wrap):
    """:func:`~robofish_mj.control.core.rlc_core` elementwise (Eqs. 26-30): arrays of u(k-1), e(k-1)
    (NaN = first sample), r(k) and y(k), broadcast together; the gains as there.

    Returns:
        (u(k), e(k), S(k), saturated) arrays.
    """
    u_prev, e_prev, reference, measurement = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (u_prev, e_prev, reference, measurement)))
    e = reference - measurement
    if wrap:
        e = wrap_array(e)
    e_prev = np.where(np.isnan(e_prev), e, e_prev)  # first sample: e(-1) = e(0)
    de = e - e_prev
    if wrap:
        de = wrap_array(de)
    s = lam * e + de / ts  # Eq. (26)
    sat = np.clip(s / bl, -1.0, 1.0)  # Eq. (27) on S/BL
    du = direction * k_c * (sigma * sat + alpha * s)  # Eqs. (28), (30)
    if rate_step >= 0.0:
        du = np.clip(du, -rate_step, rate_step)
    u_free = u_prev + du
    u = np.clip(u_free, u_min, u_max)  # clamp = anti-windup
    return u, e, s, (u_free > u_max) | (u_free < u_min)
