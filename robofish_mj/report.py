"""The paper's tables and figures next to ours: what ``robofish reproduce`` runs and writes.

``run_all`` simulates everything (free swim, Table 1 step responses, Table 2
roll/pitch, Table 3 path tracking) and returns plain numbers plus the time series
the figures need; ``write_figures`` draws the paper's Figs. 11-13 and 17-24 with
matplotlib; ``report_markdown`` writes the tables, paper beside ours, with each
difference explained (docs/validation.md, "The paper's claims"). No mujoco import at module level.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["PAPER", "Plan", "run_all", "write_figures", "report_markdown", "FIGURES"]

# The paper's numbers (Koca et al. 2018, §3-§5, Tables 1-3; docs/validation.md, "The paper's claims").
PAPER = {
    "free_swim": {"forward_speed_mps": 0.184, "turning_speed_mps": 0.474, "thrust_N": (0.110, 0.177),
                  "final_position_m": (0.23, 2.40)},
    "table1_speed": {0.1: (6.80, 16.30), 0.2: (4.40, 11.80), 0.3: (2.23, 15.40), 0.4: (1.65, 12.20)},
    "table1_yaw": {-40: (37.50, 18.30), -30: (16.66, 8.80), -20: (15.0, 16.65), -10: (10.0, 8.20), 0: (36.0, 14.50),
                   10: (27.50, 10.80), 20: (6.50, 21.50), 30: (15.0, 17.60), 40: (31.25, 18.90)},
    # Table 2's step: roll and pitch stepped together ("simultaneously"; Fig. 18a). (set point deg, overshoot %, settling s)
    "table2": {"roll": (20.0, None, 0.38), "pitch": (-15.0, None, 0.37)},
    "table3": {"p1": (0.0968, 0.0131, 0.1058), "p2": (0.0827, 0.0107, 0.0920)},
    "table3_3d": {"p1": 0.144, "p2": 0.124},
}

FIGURES = {
    "fig11_free_swim_path.png": "Fig. 11: free-swim path (forward, CCW, CW)",
    "fig12_link_angles.png": "Fig. 12: link angles during the free swim",
    "fig13_thrust.png": "Fig. 13: fin thrust during the free swim",
    "fig17_speed_yaw_steps.png": "Fig. 17: (a) forward-speed and (b) yaw step responses",
    "fig18_roll_pitch.png": "Fig. 18: roll and pitch by the ballast: (a) steps, together and one at a time, (b) stairs",
    "fig19_p1_3d.png": "Fig. 19: 3-D tracking of P1",
    "fig20_p1_errors.png": "Fig. 20: P1 tracking errors",
    "fig21_p1_responses.png": "Fig. 21: P1 responses (position, attitude, speed, link angles)",
    "fig22_p2_3d.png": "Fig. 22: 3-D tracking of P2",
    "fig23_p2_errors.png": "Fig. 23: P2 tracking errors",
    "fig24_p2_responses.png": "Fig. 24: P2 responses (position, attitude, speed, link angles)",
}


@dataclass(frozen=True)
class Plan:
    """What to run. ``quick`` shortens the closed-loop runs so the whole job takes a few minutes."""

    quick: bool = False

    @property
    def free_swim_s(self) -> float:
        return 80.0  # the paper's 80 s schedule (D14), always in full: it is open loop and cheap

    @property
    def step_s(self) -> float:
        return 20.0 if self.quick else 40.0

    @property
    def speeds(self) -> tuple:
        """Table 1's speed set points (m/s); each step starts from the one before it in
        experiments.TABLE1_SPEED_CHAIN (0 -> 0.1 -> 0.2 -> 0.3 -> 0.4), quick or not."""
        return (0.1, 0.4) if self.quick else (0.1, 0.2, 0.3, 0.4)

    @property
    def yaws(self) -> tuple:
        return (-40, 20) if self.quick else (-40, -30, -20, -10, 0, 10, 20, 30, 40)

    @property
    def tilt_s(self) -> float:
        return 6.0 if self.quick else 10.0

    def track_s(self, name: str) -> float | None:
        return 20.0 if self.quick else None  # None = the path's own duration (P1 60 s, P2 64 s)

    @property
    def video(self) -> dict:
        """fps, width and height of the P1/P2 videos. Quick: 10 frames/s at 320x240, a twelfth of the
        pixels of the full 30 frames/s at 640x480 (rendering them was most of a quick run's time); a frame
        every 0.1 s also falls on an autopilot sample, so the whole run stays in the compiled loop."""
        return {"fps": 10.0, "width": 320, "height": 240} if self.quick else {"fps": 30.0, "width": 640, "height": 480}


def _segment_stats(traj, t0: float, t1: float) -> dict:
    """Mean surge speed (m/s) and yaw rate (deg/s) of a free-swim segment, skipping its first 3 s."""
    sel = (traj.t >= t0 + 3.0) & (traj.t <= t1)
    yaw = np.unwrap(traj.euler_ned[:, 2])
    tt = traj.t[sel]
    return {
        "surge_speed_mps": float(np.mean(traj.velocity_body[sel, 0])),
        "yaw_rate_dps": float(np.degrees((yaw[sel][-1] - yaw[sel][0]) / (tt[-1] - tt[0]))),
        "mean_thrust_N": float(np.mean(traj.fin_thrust[sel])),
        "peak_thrust_N": float(np.max(traj.fin_thrust[sel])),
    }


def _deviation_after(r, t0: float) -> float:
    """Largest |beat-averaged response - set point| of a StepResult after t0 (s), in its units."""
    sig = r.y_avg if r.settling_signal != "raw" else r.y
    sel = r.t >= t0
    return float(np.max(np.abs(sig[sel] - r.setpoint))) if np.any(sel) else math.nan


def run_all(plan: Plan, *, params=None, stage: Callable[[str, float], Callable[[float], None]] | None = None,
            video_dir: Path | None = None) -> tuple[dict, dict]:
    """Run every experiment. Returns (results: JSON-ready numbers, series: arrays for the figures).

    ``stage(label, total_seconds)`` may return a progress callback for each run.
    With ``video_dir``, the P1 and P2 tracking runs are replayed into videos
    (``video_dir/p1.mp4``, ``p2.mp4``): the videos show the runs of Table 3.
    """
    from . import experiments, openloop
    from .control import tracking
    from .params import DEFAULT

    p = params or DEFAULT
    prog = stage or (lambda label, total: None)
    wall0 = time.perf_counter()
    results: dict = {"plan": {"quick": plan.quick}}
    series: dict = {}

    # Free swim, Figs. 11-13 (D14 schedule).
    traj = openloop.simulate(p, gait="paper", duration=plan.free_swim_s, record_every=5,
                         progress=prog("free swim (80 s, Fig. 11 schedule)", plan.free_swim_s))
    series["free_swim"] = traj
    results["free_swim"] = {
        "forward": _segment_stats(traj, 0.0, 20.0),
        "ccw": _segment_stats(traj, 20.0, 50.0),
        "cw": _segment_stats(traj, 50.0, 80.0),
        "strouhal_forward": openloop.simulate(p, gait="forward", duration=10.0, record_every=2).summary()["strouhal"],
        "recoil_forward": {k: v for k, v in openloop.simulate(p, gait="forward", duration=20.0, record_every=5).summary().items()
                           if k in RECOIL_KEYS},
        "final_position_m": [float(v) for v in traj.position_ned[-1]],
    }

    # Table 1. Speed: each step from the steady state of the set point before it (0 -> 0.1 -> 0.2 -> 0.3 ->
    # 0.4 m/s), the command carried over; yaw: separate runs from rest at 0.2 m/s, psi(0) = 0 (D15).
    steps = {"speed": [], "yaw": []}
    for channel, values in (("speed", plan.speeds), ("yaw", plan.yaws)):
        for v in values:
            r = experiments.run_step_test(channel, float(v), duration=plan.step_s,
                                         progress=prog(f"Table 1: {channel} step to {v:g}", plan.step_s))
            steps[channel].append(r)
    series["table1"] = steps
    results["table1"] = {ch: [{**r.summary(), "max_deviation_after_20s": _deviation_after(r, 20.0)} for r in rs]
                         for ch, rs in steps.items()}

    # Table 2: roll 20 deg and pitch -15 deg stepped together (the paper's step) and one at a time, from
    # steady swimming; rate-limited ballast compared with the paper, the ideal one reported too (D17).
    tilt = {}
    for channel, v in (("roll", 20.0), ("pitch", -15.0)):
        for ideal in (False, True):
            key = f"{channel}{'_ideal' if ideal else ''}"
            tilt[key] = experiments.run_step_test(channel, v, duration=plan.tilt_s, ideal_ballast=ideal,
                                                 progress=prog(f"Table 2: {key} step to {v:g} deg", plan.tilt_s))
    together = {}
    for ideal in (False, True):
        key = "ideal" if ideal else "rate_limited"
        together[key] = experiments.run_tilt_step(
            20.0, -15.0, duration=plan.tilt_s, ideal_ballast=ideal,
            progress=prog(f"Table 2: roll 20 and pitch -15 deg together ({key.replace('_', '-')})", plan.tilt_s))
    stairs = experiments.run_stairs(progress=prog("Table 2: roll and pitch stairs", 6.0))
    series["table2"] = tilt
    series["table2_together"] = together
    series["stairs"] = stairs
    results["table2"] = {k: {**r.summary(), "max_deviation_after_3s": _deviation_after(r, 3.0)} for k, r in tilt.items()}
    results["table2_together"] = {
        k: {**tr.summary(), **{f"{ch}_max_deviation_after_3s": _deviation_after(getattr(tr, ch), 3.0)
                               for ch in ("roll", "pitch")}} for k, tr in together.items()}
    results["table2_stairs"] = stairs.summary()

    # Table 3 (D13): our guidance (rendered as the videos) and the paper's Eq. (23) law on our fish.
    tracks, paper_law = {}, {}
    for name in ("p1", "p2"):
        dur = plan.track_s(name)
        label_s = dur if dur is not None else {"p1": 60.0, "p2": 64.0}[name]
        cb = prog(f"Table 3: tracking {name.upper()}, our guidance{' (and video)' if video_dir else ''}", label_s)
        if video_dir is None:
            tracks[name] = experiments.run_track(name, duration=dur, progress=cb)
        else:
            from . import render

            tracks[name] = render.render_track(name, Path(video_dir) / f"{name}.mp4", duration=dur, progress=cb,
                                               **plan.video)["track"]
        paper_law[name] = experiments.run_track(
            name, duration=dur, guidance="paper",
            progress=prog(f"Table 3: tracking {name.upper()}, the paper's Eq. 23 law", label_s))
    series["table3"] = tracks
    series["table3_paper_law"] = paper_law
    results["table3"] = {k: r.summary() for k, r in tracks.items()}
    results["table3_paper_law"] = {k: r.summary() for k, r in paper_law.items()}
    ours, eq23 = tracking.guidance_config("ours"), tracking.guidance_config("paper")
    results["table3_guidance"] = {
        label: {"lookahead_time_s": cfg.lookahead_time, "speed_law": cfg.speed_law, "zeta_per_s": cfg.zeta,
                "yaw_kp": cfg.yaw.kp, "yaw_ki": cfg.yaw.ki}
        for label, cfg in (("ours", ours), ("paper", eq23))}
    results["table3_guidance"]["ours"].update(yaw_wn_rad_s=tracking.TRACK_YAW_WN, yaw_zeta=tracking.TRACK_YAW_ZETA)
    results["wall_time_s"] = time.perf_counter() - wall0
    return results, series


# --------------------------------------------------------------------------- figures

def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)


def _fig_free_swim(traj, folder: Path) -> None:
    plt = _plt()
    pos = traj.position_ned
    fig, ax = plt.subplots(figsize=(6, 5))
    for (t0, t1, name, col) in ((0, 20, "forward", "tab:blue"), (20, 50, "CCW", "tab:orange"), (50, 80, "CW", "tab:green")):
        sel = (traj.t >= t0) & (traj.t <= t1)
        ax.plot(pos[sel, 1], pos[sel, 0], color=col, label=f"{name} ({t0}-{t1} s)")  # X right = east (y), Y up = north (x)
    ax.plot(pos[0, 1], pos[0, 0], "ko", label="start")
    ax.set_xlabel("y, east (m)")
    ax.set_ylabel("x, north (m)")
    ax.set_aspect("equal")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("Free swim, 80 s (paper: final position (0.23, 2.40) m)")
    _save(fig, folder / "fig11_free_swim_path.png")

    fig, axes = plt.subplots(2, 1, figsize=(8, 6))
    for lo, ax in zip((8.0, 40.0), axes):
        sel = (traj.t >= lo) & (traj.t <= lo + 2.0)
        for j, name in enumerate(("theta_2", "theta_3", "theta_4", "theta_5 (fin)")):
            ax.plot(traj.t[sel], np.degrees(traj.joint_angles[sel, j]), label=name)
        ax.set_ylabel("angle (deg)")
        ax.set_title(f"link angles, {'forward' if lo < 20 else 'CCW turn'} ({lo:g}-{lo + 2:g} s)")
    axes[0].legend(ncol=4, fontsize=8)
    axes[-1].set_xlabel("t (s)")
    _save(fig, folder / "fig12_link_angles.png")

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(traj.t, traj.fin_thrust, lw=0.4, color="0.6", label="instantaneous")
    period = 1.0 / traj.frequency
    n = max(int(round(period / np.median(np.diff(traj.t)))), 1)
    avg = np.convolve(traj.fin_thrust, np.ones(n) / n, mode="same")
    ax.plot(traj.t, avg, color="tab:red", label="cycle mean")
    ax.axhline(0.110, ls="--", color="k", lw=0.8, label="paper 0.110 N")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("fin thrust (N)")
    ax.legend(fontsize=8)
    _save(fig, folder / "fig13_thrust.png")


def _fig_steps(steps: dict, folder: Path) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for r in steps["speed"]:
        axes[0].plot(r.t, r.y_avg, label=f"{r.setpoint:g} m/s")
        axes[0].axhline(r.setpoint, ls=":", color="0.5", lw=0.8)
    axes[0].set(xlabel="t (s)", ylabel="surge speed, beat-averaged (m/s)", title="(a) forward speed")
    axes[0].legend(fontsize=8)
    for r in steps["yaw"]:
        axes[1].plot(r.t, r.y_avg, label=f"{r.setpoint:+g} deg")
        axes[1].axhline(r.setpoint, ls=":", color="0.5", lw=0.8)
    axes[1].set(xlabel="t (s)", ylabel="yaw, beat-averaged (deg)", title="(b) yaw")
    axes[1].legend(fontsize=8, ncol=2)
    _save(fig, folder / "fig17_speed_yaw_steps.png")


def _fig_tilt(tilt: dict, together: dict, stairs, folder: Path) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for ax, ch in zip(axes, ("roll", "pitch")):
        for tr_key, label, col in (("rate_limited", "rate-limited ballast", "tab:blue"), ("ideal", "ideal ballast", "tab:orange")):
            r = getattr(together[tr_key], ch)
            ax.plot(r.t, r.y_avg, "-", color=col, label=f"together, {label}")
            r = tilt[ch if tr_key == "rate_limited" else f"{ch}_ideal"]
            ax.plot(r.t, r.y_avg if r.settling_signal != "raw" else r.y, "--", color=col, label=f"alone, {label}")
        ax.axhline(tilt[ch].setpoint, ls=":", color="0.5")
        ax.set(xlabel="t after the step (s)", ylabel=f"{ch}, one-beat mean (deg)",
               title=f"(a) {ch} step to {tilt[ch].setpoint:g} deg from steady swimming")
        ax.legend(fontsize=7)
    ax = axes[2]
    for j, (ch, col) in enumerate((("roll", "tab:blue"), ("pitch", "tab:red"))):
        ax.plot(stairs.t, getattr(stairs, ch), color=col, lw=0.8, label=ch)
        ax.plot(stairs.t, stairs.reference[:, j], ":", color=col)
    ax.set(xlabel="t (s)", ylabel="angle (deg)", title="(b) stairs together, rate-limited ballast")
    ax.legend(fontsize=8)
    _save(fig, folder / "fig18_roll_pitch.png")


def _fig_track(name: str, r, folder: Path, numbers: tuple[int, int, int]) -> None:
    plt = _plt()
    f3d, ferr, fresp = numbers
    fig = plt.figure(figsize=(7, 5.5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(r.reference[:, 0], r.reference[:, 1], -r.reference[:, 2], "k--", lw=1, label="reference")
    ax.plot(r.position[:, 0], r.position[:, 1], -r.position[:, 2], color="tab:orange", label="fish")
    ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="-z = height (m)")
    ax.set_title(f"{name.upper()}: 3-D RMSE {r.rmse_3d_m:.3f} m")
    ax.legend()
    _save(fig, folder / f"fig{f3d}_{name}_3d.png")

    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    err = r.reference - r.position
    for i, (ax, lab) in enumerate(zip(axes, ("e_x", "e_y", "e_z"))):
        ax.plot(r.t, err[:, i])
        ax.set_ylabel(f"{lab} (m)")
        ax.set_title(f"RMSE {r.rmse_m[i]:.4f} m (paper {PAPER['table3'][name][i]:.4f} m)", fontsize=9)
    axes[-1].set_xlabel("t (s)")
    _save(fig, folder / f"fig{ferr}_{name}_errors.png")

    links = getattr(r, "joint_angles", None)
    fig, axes = plt.subplots(4 if links is not None else 3, 1, figsize=(8, 9), sharex=True)
    for i, lab in enumerate("xyz"):
        axes[0].plot(r.t, r.position[:, i], label=lab)
    axes[0].set_ylabel("position NED (m)")
    axes[0].legend(fontsize=8)
    for i, lab in enumerate(("roll", "pitch", "yaw")):
        axes[1].plot(r.t, np.degrees(r.euler[:, i]), label=lab)
    axes[1].set_ylabel("attitude (deg)")
    axes[1].legend(fontsize=8)
    axes[2].plot(r.t, r.u)
    axes[2].set_ylabel("surge u (m/s)")
    if links is not None:
        for j, lab in enumerate(("theta_2", "theta_3", "theta_4", "theta_5 (fin)")):
            axes[3].plot(r.t, np.degrees(links[:, j]), lw=0.6, label=lab)
        axes[3].set_ylabel("link angles (deg)")
        axes[3].legend(fontsize=7, ncol=4)
    axes[-1].set_xlabel("t (s)")
    _save(fig, folder / f"fig{fresp}_{name}_responses.png")


def write_figures(series: dict, folder: Path) -> list[Path]:
    """Draw every figure in FIGURES into ``folder``; returns the paths."""
    folder.mkdir(parents=True, exist_ok=True)
    _fig_free_swim(series["free_swim"], folder)
    _fig_steps(series["table1"], folder)
    _fig_tilt(series["table2"], series["table2_together"], series["stairs"], folder)
    _fig_track("p1", series["table3"]["p1"], folder, (19, 20, 21))
    _fig_track("p2", series["table3"]["p2"], folder, (22, 23, 24))
    return [folder / name for name in FIGURES]


# --------------------------------------------------------------------------- report

def _fmt(v, spec: str = ".2f", none: str = "never") -> str:
    if v is None:
        return none
    if isinstance(v, float) and not math.isfinite(v):
        return "–"
    return format(v, spec)


def _sec(v) -> str:
    """Seconds, or "never" when a response did not settle."""
    return "never" if v is None else f"{v:.2f} s"


RECOIL_KEYS = ("head_yaw_amplitude_deg", "snout_amplitude_bl", "surge_ripple", "limiter_active_fraction")


def _pct(v):
    """A fraction as a percentage (None and NaN pass through as None)."""
    return None if v is None or not math.isfinite(v) else 100.0 * v


def report_markdown(results: dict) -> str:
    """The report: Tables 1-3 and the free-swim numbers, paper beside ours, differences explained."""
    fs = results["free_swim"]
    lines = [
        "# robofish_mj: reproduction of Koca et al. (2018)",
        "",
        f"Generated by `robofish reproduce{' --quick' if results['plan']['quick'] else ''}` "
        f"in {results['wall_time_s']:.0f} s. Every number is in `results.json`; figures in `figures/`, "
        "videos of P1 and P2 in `videos/`. Where the paper is implausible, docs/validation.md (\"The paper's claims\") explains why; the notes below say so.",
        "",
        "## Free swim (Figs. 11-13)",
        "",
        "| quantity | paper | ours | note |",
        "|---|---|---|---|",
        f"| forward speed | 0.184 m/s | {fs['forward']['surge_speed_mps']:.3f} m/s | calibrated: the gait amplitudes and phases were fitted to it (docs/decisions.md) |",
        f"| turning speed (CCW / CW) | 0.474 m/s | {fs['ccw']['surge_speed_mps']:.3f} / {fs['cw']['surge_speed_mps']:.3f} m/s | the paper's figure is implausible: 1.61x thrust under quadratic drag gives ~0.23 m/s, and it exceeds the carp's 0.41 m/s maximum |",
        f"| yaw rate (CCW / CW) | – | {fs['ccw']['yaw_rate_dps']:+.1f} / {fs['cw']['yaw_rate_dps']:+.1f} deg/s | ±15° turning bias |",
        f"| fin thrust, cycle mean (forward) | 0.110 N | {fs['forward']['mean_thrust_N']:.3f} N (peak {fs['forward']['peak_thrust_N']:.3f} N) | our hull is calibrated to MuJoCo's lower drag (docs/decisions.md, \"Hull drag\"); thrust balances drag; the paper does not say mean or peak |",
        f"| Strouhal number (forward) | – | {fs['strouhal_forward']:.2f} | biological band 0.2-0.5 |",
        f"| final position after 80 s | (0.23, 2.40) m | ({fs['final_position_m'][0]:.2f}, {fs['final_position_m'][1]:.2f}) m | the paper's schedule and initial heading are unknown (docs/decisions.md, \"Free-swim schedule\"): qualitative only |",
        "",
        "## Table 1: step responses",
        "",
        "Signals are one-beat means (the mean over one tail beat of the commanded frequency, "
        "`experiments.beat_mean`); settling = staying within 2 % of the step to the end of the run (for angles "
        "at least 0.5°); \"reached\" = first reaching the set point.",
        "",
        "| channel | set point | starting state | overshoot, paper | overshoot, ours | settling, paper | settling, ours | reached, ours | largest error after 20 s, ours |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results["table1"]["speed"]:
        po, ps = PAPER["table1_speed"].get(round(r["setpoint"], 2), (None, None))
        v0 = r.get("initial", 0.0)
        start = ("at rest, speed drive 0 (the steady state of 0 m/s)" if not v0 else
                 f"steady at {v0:g} m/s after a {r.get('warmup', {}).get('warmup_s', 0):g} s closed-loop warm-up, "
                 "the command carried over")
        lines.append(f"| speed | {r['setpoint']:g} m/s | {start} | {_fmt(po, '.2f', '–')} % | "
                     f"{_fmt(r['overshoot_pct'], '.1f', '–')} % (raw u {_fmt(r.get('overshoot_raw_pct'), '.1f', '–')} %) | "
                     f"{_fmt(ps, '.1f', '–')} s | {_sec(r['settling_time_s'])} | {_sec(r.get('reach_time_s'))} | "
                     f"{_fmt(r.get('max_deviation_after_20s'), '.4f', '–')} m/s |")
    for r in results["table1"]["yaw"]:
        po, ps = PAPER["table1_yaw"].get(int(round(r["setpoint"])), (None, None))
        ours_o = (f"peak deviation {r['peak_deviation']:.2f}°" if r["setpoint"] == 0
                  else f"{_fmt(r['overshoot_pct'], '.1f', '–')} %")
        ours_s = "–" if r["setpoint"] == 0 else _sec(r["settling_time_s"])
        reach = "–" if r["setpoint"] == 0 else _sec(r.get("reach_time_s"))
        lines.append(f"| yaw | {r['setpoint']:+g}° | from rest, speed loop at 0.2 m/s from the open-loop drive for it "
                     f"(D15; the paper does not say) | {_fmt(po, '.2f', '–')} % | {ours_o} | {_fmt(ps, '.1f', '–')} s | "
                     f"{ours_s} | {reach} | {_fmt(r.get('max_deviation_after_20s'), '.2f', '–')}° |")
    lines += [
        "",
        "Starting states: the paper runs the speed steps \"from 0.1 m/s to 0.4 m/s\" (Fig. 17a); here each one starts "
        "from the steady state of the set point before it, 0 → 0.1 → 0.2 → 0.3 → 0.4 m/s: 0.1 m/s from rest with the "
        "speed drive at 0, the others after holding the previous set point for 20 s under closed loop (started at that "
        "speed with its open-loop drive; over the warm-up's last 5 s the one-beat mean speed is within 1 mm/s of it). "
        "The step then changes the set point only: the controllers' memory and command carry over. The speed PI was "
        "calibrated for steps from rest with the command pre-set to the open-loop value "
        "(docs/decisions.md, \"Closed-loop gains\"); from a steady state, without that pre-set, its error falls by e in about 7 s "
        "(20-30 % of the step is left after 10 s), so the 2 % band takes several times that. The paper's speed overshoots are a constant "
        "~0.007-0.009 m/s, i.e. tail-beat ripple; we report the one-beat mean's overshoot and the raw one beside it "
        "(D10). The paper's 0° yaw entry is undefined; we report the peak deviation. The yaw settling times are set by a "
        "slow wander of the heading, ±0.8° at ~0.08 Hz, which is there with no step too (the 0° row): the roll channel, "
        "holding 0° while swimming, limit-cycles at ~1.5 Hz (raw roll ±5°, roll ballast ±2.9 mm; with the roll loop "
        "open the roll stays within ±0.9° and the heading within 0.03° of a 20° set point), and that roll beats with "
        "the 3.1 Hz tail beat. The gains are ours, calibrated on the MuJoCo fish; the paper does not give its own "
        "(docs/decisions.md, \"Closed-loop gains\").",
        "",
        "## Table 2: roll and pitch by the ballast",
        "",
        "The paper steps roll to 20° and pitch to −15° together (\"simultaneously\", Table 2 and Fig. 18a) and "
        "gives no swim speed; we step them together and one at a time, from steady swimming at 0.2 m/s (20 s "
        "warm-up, attitude level, yaw held at 0). The rate-limited ballast (0.02 m/s) is the one compared with the "
        "paper; the ideal one (no rate limit, the servo lag remains) is reported beside it.",
        "",
        "| step | motion | set point | settling, paper | settling, ours: rate-limited / ideal ballast | overshoot, ours: rate-limited / ideal | largest error after 3 s, ours: rate-limited / ideal | departure from the paper |",
        "|---|---|---|---|---|---|---|---|",
    ]
    t2 = results["table2"]
    tog = results.get("table2_together", {})
    for ch in ("roll", "pitch"):
        sp, _, ps = PAPER["table2"][ch]
        rl, ide = tog.get("rate_limited", {}).get(ch, {}), tog.get("ideal", {}).get(ch, {})
        lines.append(
            f"| together | {ch} | {sp:g}° | {ps:.2f} s | {_sec(rl.get('settling_time_s'))} / {_sec(ide.get('settling_time_s'))} | "
            f"{_fmt(rl.get('overshoot_pct'), '.1f', '–')} % / {_fmt(ide.get('overshoot_pct'), '.1f', '–')} % | "
            f"{_fmt(tog.get('rate_limited', {}).get(f'{ch}_max_deviation_after_3s'), '.2f', '–')}° / "
            f"{_fmt(tog.get('ideal', {}).get(f'{ch}_max_deviation_after_3s'), '.2f', '–')}° | "
            "swim speed 0.2 m/s and the warm-up are ours (the paper gives neither); our calibrated gains |")
    for ch in ("roll", "pitch"):
        sp, _, _ = PAPER["table2"][ch]
        lines.append(
            f"| alone | {ch} | {sp:g}° | – | {_sec(t2[ch]['settling_time_s'])} / {_sec(t2[ch + '_ideal']['settling_time_s'])} | "
            f"{_fmt(t2[ch]['overshoot_pct'], '.1f', '–')} % / {_fmt(t2[ch + '_ideal']['overshoot_pct'], '.1f', '–')} % | "
            f"{_fmt(t2[ch].get('max_deviation_after_3s'), '.2f', '–')}° / "
            f"{_fmt(t2[ch + '_ideal'].get('max_deviation_after_3s'), '.2f', '–')}° | "
            "one channel stepped, the other held at 0° (the paper steps both together); 0.2 m/s, warm-up |")
    lines += [
        "",
        "Roll: the passive roll frequency is ~11 rad/s (tiny roll inertia), so well under a second is plausible; 20° "
        "needs ~11.8 mm of the roll ballast's 12 mm stroke. Pitch: the passive pitch frequency is ~3.8 rad/s and 0.37 s "
        "would need ~30 % of the body mass moved ~5 cm in under 0.1 s (docs/validation.md, \"The paper's claims\"). "
        "The swimming fish pitches nose-up by itself (the beating tail's axial added-mass reaction acts 3 mm above the "
        "CG), so the pitch ballast holds ~10 mm against it. Stepped alone, with the roll held at 0°, the one-beat "
        "mean pitch keeps a ±1-2° wobble at ~1.5 Hz, the frequency of the roll loop's limit cycle (Table 1's notes), "
        "and does not keep the 2 % band (\"never\" = not kept to the end of the run); stepped together with the 20° "
        "roll, whose ballast then works near the end of its stroke, there is no such cycle and it settles. The ideal ballast overshoots more than the rate-limited one: "
        "without the rate limit the nearly pure integral roll loop rings (docs/decisions.md, \"Closed-loop gains\").",
        "",
        "Stairs (the paper's levels are garbled; ours, docs/decisions.md, \"Roll and pitch stairs\": 2-s levels, roll −20° → 0° → +20° and pitch +20° → 0° → +20°, "
        "together, at 0.2 m/s from steady swimming; paper: settling 0.18-0.26 s, roll overshoot 27-27.5 %):",
        "",
        "| level | roll: to | overshoot | settling | pitch: to | overshoot | settling |",
        "|---|---|---|---|---|---|---|",
    ]
    st = results.get("table2_stairs", {}).get("levels", {})
    for k, (r, q) in enumerate(zip(st.get("roll", []), st.get("pitch", []))):
        lines.append(f"| {k + 1} ({r['start_s']:g} s) | {r['to_deg']:+g}° | {_fmt(r['overshoot_pct'], '.1f', '–')} % | "
                     f"{_fmt(r['settling_time_s'], '.2f', '> 2')} s | {q['to_deg']:+g}° | "
                     f"{_fmt(q['overshoot_pct'], '.1f', '–')} % | {_fmt(q['settling_time_s'], '.2f', '> 2')} s |")
    g = results.get("table3_guidance", {})
    go, gp = g.get("ours", {}), g.get("paper", {})
    eq23 = (f"the same law as the paper: pure pursuit of path(t), v_ref = min({_fmt(gp.get('zeta_per_s'), 'g', 'ζ')} \\|Δ\\|, "
            "0.45 m/s), Table 1's set-point yaw loop (calibrated); the fish is ours (MuJoCo, added mass, speed by "
            "tail-beat frequency) and so are the gains")
    ours_law = (f"our guidance: {_fmt(go.get('lookahead_time_s'), 'g', '?')} s look-ahead for heading and pitch; "
                "along-track speed law, path speed fed forward plus "
                f"ζ = {_fmt(go.get('zeta_per_s'), 'g', '?')} 1/s times the signed along-track error; a tracking yaw loop "
                f"(ω_n {_fmt(go.get('yaw_wn_rad_s'), 'g', '?')} rad/s, ζ {_fmt(go.get('yaw_zeta'), 'g', '?')}, calibrated "
                "on our own paths, not on P1/P2)")
    lines += [
        "",
        "A 2-s level is shorter than the pitch loop's settling time, so most levels do not settle before the next "
        "one starts.",
        "",
        "## Table 3: path tracking RMSE (Eq. 31)",
        "",
        "| path | run | e_x | e_y | e_z | 3-D | duration | what differs from the paper |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in ("p1", "p2"):
        pp = PAPER["table3"][name]
        lines.append(f"| {name.upper()} | the paper's numbers | {pp[0]:.4f} | {pp[1]:.4f} | {pp[2]:.4f} | "
                     f"{PAPER['table3_3d'][name]:.3f} | {'60' if name == 'p1' else '64'} s | – (their fish, Eq. 23) |")
        for label, key, note in (("the paper's Eq. 23 on our fish", "table3_paper_law", eq23),
                                 ("ours", "table3", ours_law)):
            r = results.get(key, {}).get(name)
            if r is None:
                continue
            e = r["rmse_m"]
            lines.append(f"| {name.upper()} | {label} | {e[0]:.4f} | {e[1]:.4f} | {e[2]:.4f} | {r['rmse_3d_m']:.3f} | "
                         f"{r['duration_s']:g} s | {note} |")
    lines += [
        "",
        "Under the paper's law the fish swims at the path's 0.4 m/s only while it lags path(t) by v/ζ = 0.1 m (the "
        "paper's ~0.1 m e_x fits that). Started on path(t), where v_ref = ζ|Δ| is ~0, our fish slows, falls up to "
        "1.6 m (P2) and 2.1 m (P1) behind within 9 s, and v_max = 0.45 m/s leaves it 0.03-0.05 m/s to catch up, so the "
        "lag dominates the RMSE; near path(t) the pursued point also swings the heading up to ~85° off the path's "
        "tangent. The paper's e_y << e_x is implausible "
        "over a full circle (P2), where e_x ≈ e_y is expected, and for P1 it is inconsistent with the yaw bandwidth of "
        "Table 1 (docs/validation.md, \"The paper's claims\"): compare the 3-D figures.",
        "",
        "## Recoil: how much the head moves within a beat (the paper reports none)",
        "",
        "Added mass of hull and fin is in the equations of motion (docs/model.md, \"Added mass\"); the gait "
        "is calibrated on our own open-loop cases (docs/decisions.md), so P1 and P2 are held out. Targets: "
        "head yaw <= 8° (a real carp ~1°), snout <= 0.03 BL (largemouth bass 0.004-0.012 BL), surge ripple "
        "<= 10 %. The limiter column is the fraction of steps in which the fin-force stability limiter capped a force.",
        "",
        "| run | head yaw amplitude | snout amplitude | surge ripple | limiter active | largest driven joint |",
        "|---|---|---|---|---|---|",
    ]
    rows = [("forward, open loop, 20 s from rest", fs.get("recoil_forward", {}))]
    rows += [(f"{n.upper()}, closed loop, our guidance", results["table3"][n]) for n in ("p1", "p2")]
    for label, r in rows:
        lines.append(f"| {label} | {_fmt(r.get('head_yaw_amplitude_deg'), '.1f', '–')}° | "
                     f"{_fmt(r.get('snout_amplitude_bl'), '.3f', '–')} BL | {_fmt(_pct(r.get('surge_ripple')), '.1f', '–')} % | "
                     f"{_fmt(_pct(r.get('limiter_active_fraction')), '.1f', '–')} % | {_fmt(r.get('max_abs_joint_deg'), '.0f', '–')}{'°' if r.get('max_abs_joint_deg') is not None else ''} |")
    lines += [
        "",
        "The closed loop makes speed by tail-beat frequency first (2.4-8 Hz) and amplitude below it "
        "(docs/decisions.md, \"Speed by frequency\"), so at P1's and P2's ~0.4 m/s the joints stay near the gait's "
        "amplitude; the open-loop row runs the paper's fixed 2.857 Hz.",
        "",
        "## Figures",
        "",
    ]
    lines += [f"- [{desc}](figures/{name})" for name, desc in FIGURES.items()]
    lines.append("")
    return "\n".join(lines)
