"""The steady-turn manoeuvring envelope: open-loop turns over tail-beat frequency x turning bias.

Each turn is the default fish (or ``params``) swimming open loop from rest at
amplitude scale 1 with ``gait.frequency = f`` and ``gait.turn_bias_deg = |b|``:
pattern "ccw" for b > 0 (psi_dot > 0), "cw" for b < 0, "forward" for b = 0
(robofish_mj.gait). The swims run as one batch (:func:`robofish_mj.openloop.simulate_batch`,
``mujoco.rollout`` over threads).

Read-outs over the window [settle_s, duration_s] (NED yaw, unwrapped; psi_dot > 0
for "ccw" as in robofish_mj.gait), each over whole tail-beat cycles so the
beat's ripple cancels:

    speed_mps        mean surge u (body frame, m/s)
    yaw_rate_dps     slope of the least-squares line through the per-cycle means
                     of the unwrapped yaw (deg/s)
    radius_m         R = u / |psi_dot| (m), the radius of the steady circle; None
                     when |psi_dot| < YAW_RATE_ZERO_DPS (no turn)
    radius_bl        R / BL (BL = Trajectory.body_length_m, 0.2 m)
    max_abs_joint_deg  largest |theta_2..theta_5| over the window (deg)
    steady           the yaw rates of the window's two halves agree within
                     STEADY_TOLERANCE (relative), or within YAW_RATE_ZERO_DPS
                     (absolute, for turns too slow for a relative test)
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from .params import DEFAULT, FishParams, check_range
from .trajectory import Trajectory

__all__ = [
    "DEFAULT_FREQUENCIES_HZ", "DEFAULT_BIASES_DEG", "DEFAULT_DURATION_S", "DEFAULT_SETTLE_S",
    "STEADY_TOLERANCE", "YAW_RATE_ZERO_DPS", "JOINT_LIMIT_DEG", "P1_YAW_RATE_DPS", "P1_SPEED_MPS",
    "MIN_WINDOW_CYCLES", "TURN_KEYS",
    "default_settle_s", "check_grid", "gait_for_bias", "turn_metrics", "steady_turns", "p1_requirement", "conditions",
]

DEFAULT_FREQUENCIES_HZ = (1.8, 2.857, 4.0, 5.0, 6.0, 7.0)
DEFAULT_BIASES_DEG = (0.0, 3.0, 6.0, 9.0, 12.0)
DEFAULT_DURATION_S = 14.0  # s, simulated time of each turn
DEFAULT_SETTLE_S = 8.0  # s, start of the read-out window (the speed settles in ~5 s from rest)
MAX_FREQUENCY_HZ = 10.0  # Gait.frequency's range, (0, 10] Hz
MAX_BIAS_DEG = 45.0  # Gait.turn_bias_deg's range, [0, 45] deg
STEADY_TOLERANCE = 0.10  # -, largest relative change of the yaw rate between the window's halves
YAW_RATE_ZERO_DPS = 0.5  # deg/s, below this the fish is not turning (radius None)
MIN_WINDOW_CYCLES = 4  # whole tail beats the window must hold (two per half)
JOINT_LIMIT_DEG = DEFAULT.gait.joint_limit_deg  # deg, the joint range the P1 verdict allows (the drive's limit)
P1_YAW_RATE_DPS = 40.0  # deg/s, the yaw rate the paper's helix P1 needs (Table 3 path)
P1_SPEED_MPS = 0.35  # m/s, at this surge speed
TURN_KEYS = ("frequency_Hz", "bias_deg", "speed_mps", "yaw_rate_dps", "radius_m", "radius_bl",
             "max_abs_joint_deg", "steady")


def default_settle_s(duration_s: float) -> float:
    """DEFAULT_SETTLE_S, scaled down in proportion for runs shorter than DEFAULT_DURATION_S (s)."""
    return DEFAULT_SETTLE_S * min(1.0, float(duration_s) / DEFAULT_DURATION_S)


def check_grid(frequencies_Hz: Sequence[float], biases_deg: Sequence[float], duration_s: float,
               settle_s: float) -> tuple[list[float], list[float], float, float]:
    """Validate the grid and the window.

    Returns:
        (frequencies_Hz, biases_deg, duration_s, settle_s) as floats, the two
        lists sorted without duplicates.

    Raises:
        ValueError: an empty list, a non-number, f outside (0, 10] Hz, |b| > 45
            deg, duration <= settle, or a window shorter than MIN_WINDOW_CYCLES beats.
    """
    if not list(frequencies_Hz):
        raise ValueError("frequencies: give at least one tail-beat frequency (Hz)")
    if not list(biases_deg):
        raise ValueError("biases: give at least one turning bias (deg)")
    freqs = sorted({check_range("frequency", f, 0.0, MAX_FREQUENCY_HZ, lo_open=True, unit="Hz") for f in frequencies_Hz})
    biases = sorted({check_range("bias", b, -MAX_BIAS_DEG, MAX_BIAS_DEG, unit="deg") for b in biases_deg})
    duration_s = check_range("duration", duration_s, 0.0, 3600.0, lo_open=True, unit="s")
    settle_s = check_range("settle", settle_s, 0.0, None, unit="s")
    if duration_s <= settle_s:
        raise ValueError(f"duration ({duration_s:g} s) must exceed the settling time ({settle_s:g} s)")
    window = duration_s - settle_s
    if window * freqs[0] < MIN_WINDOW_CYCLES:
        need = MIN_WINDOW_CYCLES / freqs[0]
        raise ValueError(f"the window after settling ({window:g} s) holds under {MIN_WINDOW_CYCLES} tail beats at "
                         f"{freqs[0]:g} Hz; make duration - settle at least {need:.3g} s")
    return freqs, biases, duration_s, settle_s


def gait_for_bias(bias_deg: float) -> str:
    """The gait pattern of a signed turning bias (deg): "ccw" (> 0), "cw" (< 0) or "forward" (0)."""
    return "ccw" if bias_deg > 0 else "cw" if bias_deg < 0 else "forward"


def _cycle_yaw_rate_dps(traj: Trajectory, cycles: list[np.ndarray]) -> float:
    """Slope (deg/s) of the least-squares line through the per-cycle mean yaw; NaN with < 2 cycles."""
    if len(cycles) < 2:
        return math.nan
    yaw = np.unwrap(traj.euler_ned[:, 2])
    tc = np.array([traj.t[c].mean() for c in cycles])
    yc = np.array([yaw[c].mean() for c in cycles])
    return float(np.degrees(np.polyfit(tc - tc[0], yc, 1)[0]))


def turn_metrics(traj: Trajectory, *, settle_s: float) -> dict:
    """Speed, yaw rate, radius, joint excursion and steadiness of one turn over [settle_s, end].

    Args:
        traj: the swim (its ``frequency`` sets the tail-beat cycles).
        settle_s: start of the read-out window (s).

    Returns:
        speed_mps, yaw_rate_dps, radius_m (None without a turn), radius_bl,
        max_abs_joint_deg, steady (bool), and the halves' yaw rates
        yaw_rate_first_dps / yaw_rate_second_dps (see the module docstring).
    """
    window = traj.t >= settle_s
    t_mid = 0.5 * (settle_s + traj.t[-1])
    cycles = traj.cycles(window)
    first = traj.cycles(window & (traj.t < t_mid))
    second = traj.cycles(traj.t >= t_mid)
    whole = np.concatenate(cycles) if cycles else np.nonzero(window)[0]
    speed = float(np.mean(traj.velocity_body[whole, 0]))
    rate = _cycle_yaw_rate_dps(traj, cycles)
    r1, r2 = _cycle_yaw_rate_dps(traj, first), _cycle_yaw_rate_dps(traj, second)
    diff = abs(r1 - r2)
    steady = bool(diff <= max(STEADY_TOLERANCE * max(abs(r1), abs(r2)), YAW_RATE_ZERO_DPS))  # False if NaN
    turning = math.isfinite(rate) and abs(rate) >= YAW_RATE_ZERO_DPS
    radius = speed / math.radians(abs(rate)) if turning else None
    return {
        "speed_mps": speed,
        "yaw_rate_dps": rate,
        "radius_m": radius,
        "radius_bl": radius / traj.body_length_m if radius is not None else None,
        "max_abs_joint_deg": float(np.degrees(np.max(np.abs(traj.joint_angles[window])))),
        "steady": steady,
        "yaw_rate_first_dps": r1,
        "yaw_rate_second_dps": r2,
    }


def steady_turns(
    frequencies_Hz: Sequence[float],
    biases_deg: Sequence[float],
    *,
    params: FishParams | None = None,
    duration_s: float = DEFAULT_DURATION_S,
    settle_s: float | None = None,
    nthread: int | None = None,
    record_every: int = 5,
    chunk: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[dict]:
    """Open-loop steady turns over frequency x bias (frequency-major), one batch per chunk.

    Args:
        frequencies_Hz: tail-beat frequencies f (Hz), each in (0, 10].
        biases_deg: signed turning biases b (deg), each in [-45, 45].
        params: the fish (default DEFAULT); its gait's frequency and turn bias are replaced.
        duration_s: simulated time of each turn (s).
        settle_s: start of the read-out window (s); default :func:`default_settle_s`.
        nthread: rollout threads (default: all cores).
        record_every: keep every k-th step of 1 ms (summaries use the kept samples).
        chunk: turns per rollout batch (default: 2 x nthread, so progress moves).
        progress: called with the number of turns done after each chunk.

    Returns:
        len(frequencies) x len(biases) dicts with TURN_KEYS (and the halves' yaw rates).

    Raises:
        ValueError: bad grid or window (:func:`check_grid`).
        DivergenceError: a turn blew up.
    """
    import os

    from . import openloop

    p0 = params or DEFAULT
    settle = default_settle_s(duration_s) if settle_s is None else settle_s
    freqs, biases, duration_s, settle = check_grid(frequencies_Hz, biases_deg, duration_s, settle)
    grid = [(f, b) for f in freqs for b in biases]
    size = chunk or 2 * (nthread or os.cpu_count() or 1)
    turns: list[dict] = []
    for lo in range(0, len(grid), size):
        part = grid[lo:lo + size]
        runs = openloop.simulate_batch(
            [p0.replace(gait__frequency=f, gait__turn_bias_deg=abs(b)) for f, b in part],
            gaits=[gait_for_bias(b) for _, b in part], amplitude_scales=1.0, duration=duration_s,
            nthread=nthread, record_every=record_every,
        )
        for (f, b), r in zip(part, runs):
            turns.append({"frequency_Hz": f, "bias_deg": b, **turn_metrics(r.trajectory, settle_s=settle)})
        if progress is not None:
            progress(len(turns))
    return turns


def p1_requirement(turns: Sequence[dict], *, yaw_rate_dps: float = P1_YAW_RATE_DPS, speed_mps: float = P1_SPEED_MPS,
                   joint_limit_deg: float = JOINT_LIMIT_DEG) -> dict:
    """Whether a measured turn meets P1's yaw rate at P1's speed within the joint limit. Pure.

    ``best`` is the steady-or-not turn with the highest |yaw rate| among those at
    >= ``speed_mps`` with max_abs_joint_deg <= ``joint_limit_deg`` (None if none).

    Returns:
        {"yaw_rate_dps", "speed_mps", "joint_limit_deg", "reachable_within_35deg", "best"}.
    """
    ok = [t for t in turns if t["speed_mps"] >= speed_mps and t["max_abs_joint_deg"] <= joint_limit_deg
          and math.isfinite(t["yaw_rate_dps"])]
    best = max(ok, key=lambda t: abs(t["yaw_rate_dps"]), default=None)
    return {
        "yaw_rate_dps": yaw_rate_dps,
        "speed_mps": speed_mps,
        "joint_limit_deg": joint_limit_deg,
        "reachable_within_35deg": bool(best is not None and abs(best["yaw_rate_dps"]) >= yaw_rate_dps),
        "best": dict(best) if best is not None else None,
    }


def conditions(params: FishParams | None = None, *, duration_s: float = DEFAULT_DURATION_S,
               settle_s: float | None = None, record_every: int = 5) -> dict:
    """The conditions of an envelope run, for its JSON (SI units)."""
    p = params or DEFAULT
    settle = default_settle_s(duration_s) if settle_s is None else settle_s
    return {
        "loop": "open",
        "amplitude_scale": 1.0,
        "start": "from rest",
        "duration_s": float(duration_s),
        "window_s": [float(settle), float(duration_s)],
        "timestep_s": p.timestep,
        "integrator": p.integrator,
        "sample_interval_s": record_every * p.timestep,
        "amplitudes_deg": list(p.gait.amplitudes_deg),
        "body_length_m": p.geometry.body_length,
        "patterns": "ccw for bias > 0, cw for bias < 0, forward for bias 0",
        "steady_tolerance": STEADY_TOLERANCE,
        "yaw_rate_zero_dps": YAW_RATE_ZERO_DPS,
    }
