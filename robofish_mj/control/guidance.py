"""Line-of-sight guidance, the paper's Eq. (23) (docs/model.md, "Guidance and control" and
"Correction: guidance"). NumPy only.

Frame: earth NED (x north/forward, y east/starboard, z down = depth), metres.
Angles: yaw psi positive clockwise seen from above (toward starboard), pitch
theta positive nose up, both rad. Diving (target deeper, dz > 0) therefore asks
for a negative pitch: theta_ref = -atan2(dz, horizontal distance).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..params import check_range
from .arrays import pursuit_array, tangent_array, wrap_array
from .core import pursuit_core, tangent_core, wrap_scalar

__all__ = ["GuidanceReference", "guidance", "wrap_angle", "tangent_angles"]


def wrap_angle(a):
    """Wrap angles to (-pi, pi] (rad). Float in, float out; arrays elementwise.

    ``wrap_angle(pi) == pi`` and ``wrap_angle(-pi) == pi``. The law: :func:`~robofish_mj.control.core.wrap_scalar`
    (arrays: :func:`~robofish_mj.control.arrays.wrap_array`, the same numbers).
    """
    if isinstance(a, (float, int)) or np.ndim(a) == 0:
        return wrap_scalar(float(a))
    return wrap_array(a)


class GuidanceReference(NamedTuple):
    """References G = [theta, psi, v]_ref of Eq. (22). Floats, or arrays of shape (...)."""

    theta_ref: float  # pitch reference (rad), nose up > 0
    psi_ref: float  # yaw reference (rad) in (-pi, pi]
    v_ref: float  # surge-speed reference (m/s), in [0, v_max]


def tangent_angles(direction_ned):
    """Yaw and pitch (rad) of a direction vector in NED, shape (..., 3) -> two arrays (...).

    psi = atan2(d_y, d_x); theta = -atan2(d_z, sqrt(d_x^2 + d_y^2)) (Eq. 23's
    angles for Delta = ``direction_ned``). A zero vector gives (0, 0).
    """
    d = np.asarray(direction_ned, dtype=float)
    if d.shape[-1:] != (3,):
        raise ValueError(f"direction_ned must have shape (..., 3), got {d.shape}")
    if d.ndim == 1:
        return tangent_core(float(d[0]), float(d[1]), float(d[2]))
    return tangent_array(d[..., 0], d[..., 1], d[..., 2])


def guidance(
    position_ned,
    target_ned,
    *,
    zeta: float = 4.0,
    v_max: float = 0.45,
    coincident: tuple[float, float] | None = None,
    min_distance: float = 1e-9,
) -> GuidanceReference:
    """Eq. (23): pure pursuit of the target point, with atan2 and a speed cap (D12).

    With Delta = target - position (NED, m):

        theta_ref = -atan2(Delta_z, sqrt(Delta_x^2 + Delta_y^2))
        psi_ref   =  atan2(Delta_y, Delta_x)               in (-pi, pi]
        v_ref     =  min(zeta |Delta|, v_max)

    Args:
        position_ned: fish position (m), shape (..., 3).
        target_ned: reference point (m), shape broadcastable with ``position_ned``.
        zeta: speed gain zeta (1/s). Assumed (docs/model.md, "Parameters"): 4 1/s (pursuit lag
            v/zeta ~ 0.1 m).
        v_max: speed saturation (m/s); docs/model.md, "Correction: guidance": 0.45 m/s (the paper has none).
        coincident: (theta_ref, psi_ref) (rad) returned where |Delta| < ``min_distance``,
            e.g. the path tangent; None = the atan2(0, 0) = 0 convention.
        min_distance: distance below which the target counts as reached (m).

    Returns:
        :class:`GuidanceReference` (theta_ref, psi_ref, v_ref); floats, or arrays
        of the broadcast shape without the last axis.

    Raises:
        ValueError: for a last axis other than 3, or an out-of-range option.
    """
    check_range("zeta", zeta, 0.0, 1e3, unit="1/s")
    check_range("v_max", v_max, 0.0, 10.0, lo_open=True, unit="m/s")
    check_range("min_distance", min_distance, 0.0, None)
    p = np.asarray(position_ned, dtype=float)
    q = np.asarray(target_ned, dtype=float)
    if p.shape[-1:] != (3,) or q.shape[-1:] != (3,):
        raise ValueError(f"position_ned and target_ned must have shape (..., 3), got {p.shape} and {q.shape}")
    use = coincident is not None
    ct, cp = (0.0, 0.0) if coincident is None else coincident

    def one(px, py, pz, qx, qy, qz, ct, cp):
        return pursuit_core(px, py, pz, qx, qy, qz, zeta, v_max, use, ct, cp, min_distance)[:3]  # Eq. (23), D12

    if p.shape == (3,) and q.shape == (3,) and np.ndim(ct) == 0 and np.ndim(cp) == 0:
        return GuidanceReference(*one(*(float(x) for x in p), *(float(x) for x in q), float(ct), float(cp)))
    theta, psi, v, _ = pursuit_array(p, q, zeta, v_max, use, ct, cp, min_distance)  # Eq. (23), D12, elementwise
    return GuidanceReference(theta, psi, v)


CURVATURE_STEP_S = 0.02  # s, central-difference step of the path acceleration in :func:`horizontal_curvature`


def horizontal_curvature(velocity, t, *, step_s: float = CURVATURE_STEP_S) -> np.ndarray:
    """Signed curvature of a path's horizontal projection at time(s) t (s), 1/m: kappa = psi_dot / |v_xy|.

    psi_dot = (x' y'' - y' x'') / (x'^2 + y'^2) in NED, so kappa > 0 turns toward starboard (psi
    increasing), as a positive turning bias does. ``velocity(t)`` -> (..., 3) m/s; the acceleration
    is its central difference over ``step_s``. A path standing still horizontally gives 0.
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(velocity(t), dtype=float)
    acc = (np.asarray(velocity(t + step_s), dtype=float) - np.asarray(velocity(t - step_s), dtype=float)) / (2 * step_s)
    speed2 = v[..., 0] ** 2 + v[..., 1] ** 2
    cross = v[..., 0] * acc[..., 1] - v[..., 1] * acc[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = np.where(speed2 > 1e-12, cross / np.maximum(speed2, 1e-12) ** 1.5, 0.0)
    return kappa
