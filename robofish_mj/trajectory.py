"""Swim time series and the summary both models report (no mujoco import).

The MuJoCo run (``robofish_mj.openloop``) and the analytic model
(``robofish_mj.analytic``) both fill a :class:`Trajectory` and call
:meth:`Trajectory.summary`, so ``robofish swim`` and ``robofish compare``
report the same quantities computed the same way.

Frames: earth = the paper's NED (x north/forward, y east/starboard, z down);
body = x forward, y starboard, z down (docs/model.md, "Frames and states"). Euler angles are zyx
(roll phi, pitch theta, yaw psi), rad. Yaw rate > 0 = clockwise seen from
above = the paper's "CCW" in its X-right/Y-up plots (docs/model.md, "Frames and states").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

__all__ = ["Trajectory", "moving_mean", "unwrap_yaw"]


def unwrap_yaw(yaw):
    """Continuous yaw (rad) from wrapped samples, shape (n,)."""
    return np.unwrap(np.asarray(yaw, dtype=float))


def moving_mean(t: np.ndarray, y: np.ndarray, window: float) -> np.ndarray:
    """Centred moving mean of y (n,) or (n, k) over ``window`` seconds of the sample times t (n,).

    Near the ends the full window is kept and shifted inside the record (a
    shrinking window would let the tail-beat ripple back in at the last samples).
    Over one tail-beat period it removes the beat and its harmonics and keeps
    any trend slower than the beat (a turn, a path's weave) nearly whole.
    """
    y = np.asarray(y, dtype=float)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    n = min(max(1, int(round(window / dt))), y.shape[0])
    if n <= 1:
        return y.copy()
    c = np.concatenate((np.zeros((1,) + y.shape[1:]), np.cumsum(y, axis=0)))
    lo = np.clip(np.arange(y.shape[0]) - n // 2, 0, y.shape[0] - n)
    return (c[lo + n] - c[lo]) / n


@dataclass
class Trajectory:
    """Sampled swim. n samples; arrays are float64.

    Attributes:
        t: time (s), (n,).
        position_ned: reference point (centre of buoyancy, straight pose) in NED (m), (n, 3).
        euler_ned: roll, pitch, yaw (rad), (n, 3); yaw unwrapped.
        velocity_body: u, v, w (m/s) and p, q, r (rad/s) in the NED body frame, (n, 6).
        joint_angles: theta_2..theta_5 (rad), positive = tail toward starboard, (n, 4).
        fin_thrust: fin force along body +x (N), (n,).
        tail_tip_ned: trailing-edge position in NED (m), (n, 3). Its excursion
            across the swimming direction gives the Strouhal amplitude.
        frequency: tail-beat frequency (Hz), for cycle means and the Strouhal number.
        wall_time_s: wall-clock time of the run (s).
        model: "mujoco" or "analytic".
        nose_ahead_m: how far the snout sits ahead of the reference point along the head's
            x axis (m); NaN when unknown (then no snout amplitude is reported).
        body_length_m: BL (m), the unit of the snout amplitude.
        qpos: MuJoCo's qpos at each sample, (n, nq), what a video replays
            (``robofish_mj.render.record_video``); None for the analytic model.
        extra: what a run records besides (named in the docstring of the function that ran it).
    """

    t: np.ndarray
    position_ned: np.ndarray
    euler_ned: np.ndarray
    velocity_body: np.ndarray
    joint_angles: np.ndarray
    fin_thrust: np.ndarray
    tail_tip_ned: np.ndarray
    frequency: float
    wall_time_s: float = 0.0
    model: str = "mujoco"
    extra: dict = field(default_factory=dict)
    nose_ahead_m: float = math.nan
    body_length_m: float = 0.2
    qpos: np.ndarray | None = None

    def select(self, mask: np.ndarray) -> "Trajectory":
        """The samples of ``mask`` (boolean (n,) or indices) as a new Trajectory; arrays in ``extra``
        (and in dicts there) whose first axis runs over the samples are selected too, the rest is kept."""
        n = self.t.shape[0]

        def pick(v):
            if isinstance(v, dict):
                return {k: pick(x) for k, x in v.items()}
            return v[mask] if isinstance(v, np.ndarray) and v.ndim and v.shape[0] == n else v

        per_sample = {f.name: pick(getattr(self, f.name)) for f in fields(self) if f.name != "extra"}
        return Trajectory(**per_sample, extra={k: pick(v) for k, v in self.extra.items()})

    def nearest(self, times) -> np.ndarray:
        """Indices of the samples nearest to each of ``times`` (s), (m,) int; a tie goes to the earlier."""
        times = np.asarray(times, dtype=float)
        t = self.t
        if t.size < 2:
            return np.zeros(times.shape, dtype=int)
        i = np.clip(np.searchsorted(t, times), 1, t.size - 1)
        return np.where(times - t[i - 1] <= t[i] - times, i - 1, i)

    def second_half(self) -> np.ndarray:
        """Boolean mask of the samples in the second half of the run."""
        return self.t >= 0.5 * (self.t[0] + self.t[-1])

    def _whole_cycles(self, mask: np.ndarray) -> np.ndarray:
        """``mask`` trimmed to a whole number of tail-beat periods (ending at the last sample)."""
        t = self.t[mask]
        if t.size < 2 or self.frequency <= 0:
            return mask
        period = 1.0 / self.frequency
        span = t[-1] - t[0]
        ncyc = math.floor(span / period + 1e-9)
        if ncyc < 1:
            return mask
        return mask & (self.t >= self.t[-1] - ncyc * period - 1e-12)

    def cycle_speed(self, mask: np.ndarray) -> float:
        """Mean speed over ground (m/s): 3-D displacement per tail-beat cycle / period.

        Cycle-to-cycle displacements remove the lateral sway within a beat.
        """
        th = self.t[mask]
        if th.size < 2:
            return 0.0
        period = 1.0 / self.frequency if self.frequency > 0 else th[-1] - th[0]
        pos = self.position_ned[mask]
        edges = np.minimum(np.searchsorted(th, np.arange(th[0], th[-1] + 1e-9, period)), th.size - 1)
        edges = np.unique(edges)
        if edges.size < 2:
            return float(np.linalg.norm(pos[-1] - pos[0]) / max(th[-1] - th[0], 1e-12))
        steps = np.linalg.norm(np.diff(pos[edges], axis=0), axis=1)
        return float(steps.sum() / (th[edges[-1]] - th[edges[0]]))

    def cycles(self, mask: np.ndarray) -> list[np.ndarray]:
        """Sample indices of each whole tail-beat cycle within ``mask`` (cycles shorter than 0.9 period dropped)."""
        idx = np.nonzero(mask)[0]
        th = self.t[idx]
        if th.size < 3:
            return []
        period = 1.0 / self.frequency if self.frequency > 0 else th[-1] - th[0]
        k = np.floor((th - th[0]) / period + 1e-9).astype(int)
        out = []
        for i in np.unique(k):
            sel = idx[k == i]
            if sel.size >= 3 and self.t[sel[-1]] - self.t[sel[0]] >= 0.9 * period:
                out.append(sel)
        return out

    def _lateral_swing(self, mask: np.ndarray, point_xy: np.ndarray) -> float:
        """Mean per-cycle peak-to-peak excursion (m) of a horizontal point (n, 2) across the cycle-mean heading."""
        yaw = unwrap_yaw(self.euler_ned[:, 2])
        swings = []
        for sel in self.cycles(mask):
            psi = np.mean(yaw[sel])
            swings.append(np.ptp(point_xy[sel] @ np.array([-math.sin(psi), math.cos(psi)])))
        return float(np.mean(swings)) if swings else 0.0

    def tail_swing(self, mask: np.ndarray) -> float:
        """Mean per-cycle peak-to-peak excursion of the trailing edge (m).

        Measured in the earth frame across the cycle-mean heading, relative to
        the reference point, so the head's own yaw oscillation does not inflate it
        (the swept width a Strouhal number is defined with).
        """
        return self._lateral_swing(mask, (self.tail_tip_ned - self.position_ned)[:, :2])

    def recoil(self, mask: np.ndarray) -> dict:
        """How much the head moves within a beat, over the whole cycles of ``mask``.

        Each signal's beat-scale part is what a one-period moving mean leaves
        (:func:`moving_mean`): the mean swimming path, a turn or a path's slow weave
        are taken out, the tail beat is kept. Amplitudes are half the per-cycle
        peak-to-peak of that part, averaged over the cycles.

        Returns:
            head_yaw_amplitude_deg: of the head's heading (deg);
            snout_amplitude_bl: of the snout's position across the beat-averaged heading,
                in body lengths (NaN when ``nose_ahead_m`` is unknown);
            surge_ripple: of the surge speed u, over its cycle mean (-) (NaN when the fish
                does not swim forward).
            Real fish: snout 0.004-0.012 BL at 0.7-2.4 BL/s (largemouth bass, Jayne & Lauder 1995).
        """
        cyc = self.cycles(mask)
        if not cyc or self.frequency <= 0:
            return {"head_yaw_amplitude_deg": math.nan, "snout_amplitude_bl": math.nan, "surge_ripple": math.nan}
        period = 1.0 / self.frequency
        yaw = unwrap_yaw(self.euler_ned[:, 2])
        yaw_beat = yaw - moving_mean(self.t, yaw, period)
        yaw_amp = float(np.degrees(np.mean([0.5 * np.ptp(yaw_beat[c]) for c in cyc])))
        snout = math.nan
        if math.isfinite(self.nose_ahead_m):
            xy = self.position_ned[:, :2] + self.nose_ahead_m * np.column_stack([np.cos(yaw), np.sin(yaw)])
            psi = yaw - yaw_beat
            lateral = np.sum((xy - moving_mean(self.t, xy, period)) * np.column_stack([-np.sin(psi), np.cos(psi)]),
                             axis=1)
            snout = float(np.mean([0.5 * np.ptp(lateral[c]) for c in cyc])) / self.body_length_m
        u = self.velocity_body[:, 0]
        ripple = [0.5 * np.ptp(u[c]) / np.mean(u[c]) for c in cyc if np.mean(u[c]) > 1e-6]
        return {
            "head_yaw_amplitude_deg": yaw_amp,
            "snout_amplitude_bl": snout,
            "surge_ripple": float(np.mean(ripple)) if len(ripple) == len(cyc) else math.nan,
        }

    def summary(self) -> dict:
        """The figures ``robofish swim --json`` prints (SI units, NED).

        Means are taken over the second half of the run, trimmed to whole
        tail-beat cycles. Strouhal = f x tail-tip peak-to-peak amplitude / surge
        speed (inf when the fish does not swim forward).
        """
        half = self._whole_cycles(self.second_half())
        u = self.velocity_body[half, 0]
        surge = float(np.mean(u))
        pos = self.position_ned
        dt_total = float(self.t[half][-1] - self.t[half][0]) if half.sum() > 1 else 0.0
        mean_speed = self.cycle_speed(half)
        yaw = unwrap_yaw(self.euler_ned[:, 2])
        yaw_rate = float(np.degrees((yaw[half][-1] - yaw[half][0]) / dt_total)) if dt_total > 0 else 0.0
        thrust = self.fin_thrust[half]
        amp_pp = self.tail_swing(half)
        strouhal = self.frequency * amp_pp / surge if surge > 1e-6 else math.inf
        att = np.degrees(self.euler_ned[:, :2])
        return {
            "surge_speed_mps": surge,
            "mean_speed_mps": mean_speed,
            "yaw_rate_dps": yaw_rate,
            "mean_thrust_N": float(np.mean(thrust)) if thrust.size else 0.0,
            "peak_thrust_N": float(np.max(thrust)) if thrust.size else 0.0,
            "strouhal": strouhal,
            "tail_amplitude_m": 0.5 * amp_pp,
            "depth_change_m": float(pos[-1, 2] - pos[0, 2]),
            "max_abs_pitch_deg": float(np.max(np.abs(att[:, 1]))),
            "max_abs_roll_deg": float(np.max(np.abs(att[:, 0]))),
            "final_position_m": [float(v) for v in pos[-1]],
            **self.recoil(half),
            # fraction of callback evaluations in which the fin-force stability limiter capped a force
            "limiter_active_fraction": float(self.extra.get("limiter_active_fraction", math.nan)),
            "sim_time_s": float(self.t[-1] - self.t[0]),
            "wall_time_s": float(self.wall_time_s),
        }
