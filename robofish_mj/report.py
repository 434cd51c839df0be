"""The paper's tables and figures next to ours: what ``robofish reproduce`` runs and writes.

``run_all`` simulates everything (free swim, Table 1 step responses, Table 2
roll/pitch, Table 3 path tracking) and returns plain numbers plus the time series
the figures need; ``write_figures`` draws the paper's Figs. 11-13 and 17-24 with
matplotlib; ``report_markdown`` writes the tables, paper beside ours, with each
difference explained (SPEC §3). No mujoco import at module level.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["PAPER", "Plan", "run_all", "write_figures", "report_markdown", "FIGURES"]

# The paper's numbers (Koca et al. 2018, §3-§5; SPEC §3).
PAPER = {
    "free_swim": {"forward_speed_mps": 0.184, "turning_speed_mps": 0.474, "thrust_N": (0.110, 0.177),
                  "final_position_m": (0.23, 2.40)},
    "table1_speed": {0.1: (6.80, 16.30), 0.2: (4.40, 11.80), 0.3: (2.23, 15.40), 0.4: (1.65, 12.20)},
    "table1_yaw": {-40: (37.50, 18.30), -30: (16.66, 8.80), -20: (15.0, 16.65), -10: (10.0, 8.20), 0: (36.0, 14.50),
                   10: (27.50, 10.80), 20: (6.50, 21.50), 30: (15.0, 17.60), 40: (31.25, 18.90)},
    "table2": {"roll": (20.0, None, 0.38), "pitch": (-15.0, None, 0.37)},  # (set point deg, overshoot %, settling s)
    "table3": {"p1": (0.0968, 0.0131, 0.1058), "p2": (0.0827, 0.0107, 0.0920)},
    "table3_3d": {"p1": 0.144, "p2": 0.124},
}

FIGURES = {
    "fig11_free_swim_path.png": "Fig. 11: free-swim path (forward, CCW, CW)",
    "fig12_link_angles.png": "Fig. 12: link angles during the free swim",
    "fig13_thrust.png": "Fig. 13: fin thrust during the free swim",
    "fig17_speed_yaw_steps.png": "Fig. 17: (a) forward-speed and (b) yaw step responses",
    "fig18_roll_pitch.png": "Fig. 18: roll and pitch (a) steps and (b) stairs with the ballast",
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
        return (0.2, 0.4) if self.quick else (0.1, 0.2, 0.3, 0.4)

    @property
    def yaws(self) -> tuple:
        return (-40, 20) if self.quick else (-40, -30, -20, -10, 0, 10, 20, 30, 40)

    @property
    def tilt_s(self) -> float:
        return 6.0 if self.quick else 10.0

    def track_s(self, name: str) -> float | None:
        return 20.0 if self.quick else None  # None = the path's own duration (P1 60 s, P2 64 s)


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


def run_all(plan: Plan, *, params=None, stage: Callable[[str, float], Callable[[float], None]] | None = None,
            video_dir: Path | None = None) -> tuple[dict, dict]:
    """Run every experiment. Returns (results: JSON-ready numbers, series: arrays for the figures).

    ``stage(label, total_seconds)`` may return a progress callback for each run.
    With ``video_dir``, the P1 and P2 tracking runs are rendered as they run
    (``video_dir/p1.mp4``, ``p2.mp4``): the videos show the runs of Table 3.
    """
    from . import closedloop, swim
    from .params import DEFAULT

    p = params or DEFAULT
    prog = stage or (lambda label, total: None)
    wall0 = time.perf_counter()
    results: dict = {"plan": {"quick": plan.quick}}
    series: dict = {}

    # Free swim, Figs. 11-13 (D14 schedule).
    traj = swim.simulate(p, gait="paper", duration=plan.free_swim_s, record_every=5,
                         progress=prog("free swim (80 s, Fig. 11 schedule)", plan.free_swim_s))
    series["free_swim"] = traj
    results["free_swim"] = {
        "forward": _segment_stats(traj, 0.0, 20.0),
        "ccw": _segment_stats(traj, 20.0, 50.0),
        "cw": _segment_stats(traj, 50.0, 80.0),
        "strouhal_forward": swim.simulate(p, gait="forward", duration=10.0, record_every=2).summary()["strouhal"],
        "recoil_forward": {k: v for k, v in swim.simulate(p, gait="forward", duration=20.0, record_every=5).summary().items()
                           if k in RECOIL_KEYS},
        "final_position_m": [float(v) for v in traj.position_ned[-1]],
    }

    # Table 1 (D15: separate runs from rest, psi(0) = 0; yaw at 0.2 m/s).
    steps = {"speed": [], "yaw": []}
    for channel, values in (("speed", plan.speeds), ("yaw", plan.yaws)):
        for v in values:
            r = closedloop.run_step_test(channel, float(v), duration=plan.step_s,
                                         progress=prog(f"Table 1: {channel} step to {v:g}", plan.step_s))
            steps[channel].append(r)
    series["table1"] = steps
    results["table1"] = {ch: [r.summary() for r in rs] for ch, rs in steps.items()}

    # Table 2 (D17: rate-limited ballast compared with the paper; ideal reported too).
    tilt = {}
    for channel, v in (("roll", 20.0), ("pitch", -15.0)):
        for ideal in (False, True):
            key = f"{channel}{'_ideal' if ideal else ''}"
            tilt[key] = closedloop.run_step_test(channel, v, duration=plan.tilt_s, ideal_ballast=ideal,
                                                 progress=prog(f"Table 2: {key} step to {v:g} deg", plan.tilt_s))
    stairs = closedloop.run_stairs(progress=prog("Table 2: roll and pitch stairs (D16)", 6.0))
    series["table2"] = tilt
    series["stairs"] = stairs
    results["table2"] = {k: r.summary() for k, r in tilt.items()}
    results["table2_stairs"] = stairs.summary()

    # Table 3 (D13).
    tracks = {}
    for name in ("p1", "p2"):
        dur = plan.track_s(name)
        label_s = dur if dur is not None else {"p1": 60.0, "p2": 64.0}[name]
        cb = prog(f"Table 3: tracking {name.upper()}{' (and video)' if video_dir else ''}", label_s)
        if video_dir is None:
            tracks[name] = closedloop.run_track(name, duration=dur, progress=cb)
        else:
            from . import render

            tracks[name] = render.render_track(name, Path(video_dir) / f"{name}.mp4", duration=dur, progress=cb)["track"]
    series["table3"] = tracks
    results["table3"] = {k: r.summary() for k, r in tracks.items()}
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


def _fig_tilt(tilt: dict, stairs, folder: Path) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for ax, ch in zip(axes, ("roll", "pitch")):
        for key, style in ((ch, "-"), (f"{ch}_ideal", "--")):
            r = tilt[key]
            ax.plot(r.t, r.y_avg if r.settling_signal != "raw" else r.y, style,
                    label=("rate-limited ballast" if key == ch else "ideal ballast (D17)"))
        ax.axhline(tilt[ch].setpoint, ls=":", color="0.5")
        ax.set(xlabel="t (s)", ylabel=f"{ch} (deg)", title=f"(a) {ch} step to {tilt[ch].setpoint:g} deg")
        ax.legend(fontsize=8)
    ax = axes[2]
    for j, (ch, col) in enumerate((("roll", "tab:blue"), ("pitch", "tab:red"))):
        ax.plot(stairs.t, getattr(stairs, ch), color=col, lw=0.8, label=ch)
        ax.plot(stairs.t, stairs.reference[:, j], ":", color=col)
    ax.set(xlabel="t (s)", ylabel="angle (deg)", title="(b) stairs together (D16), rate-limited ballast")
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
    _fig_tilt(series["table2"], series["stairs"], folder)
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
        "videos of P1 and P2 in `videos/`. Where the paper is implausible, SPEC §3 explains why; the notes below say so.",
        "",
        "## Free swim (Figs. 11-13)",
        "",
        "| quantity | paper | ours | note |",
        "|---|---|---|---|",
        f"| forward speed | 0.184 m/s | {fs['forward']['surge_speed_mps']:.3f} m/s | calibrated: the gait amplitudes and phases were fitted to it (docs/decisions.md) |",
        f"| turning speed (CCW / CW) | 0.474 m/s | {fs['ccw']['surge_speed_mps']:.3f} / {fs['cw']['surge_speed_mps']:.3f} m/s | the paper's figure is implausible: 1.61x thrust under quadratic drag gives ~0.23 m/s, and it exceeds the carp's 0.41 m/s maximum |",
        f"| yaw rate (CCW / CW) | – | {fs['ccw']['yaw_rate_dps']:+.1f} / {fs['cw']['yaw_rate_dps']:+.1f} deg/s | ±15° turning bias |",
        f"| fin thrust, cycle mean (forward) | 0.110 N | {fs['forward']['mean_thrust_N']:.3f} N (peak {fs['forward']['peak_thrust_N']:.3f} N) | our hull is calibrated to MuJoCo's lower drag (SPEC §5.3); thrust balances drag; the paper does not say mean or peak |",
        f"| Strouhal number (forward) | – | {fs['strouhal_forward']:.2f} | biological band 0.2-0.5 |",
        f"| final position after 80 s | (0.23, 2.40) m | ({fs['final_position_m'][0]:.2f}, {fs['final_position_m'][1]:.2f}) m | the paper's schedule and initial heading are unknown (D14): qualitative only |",
        "",
        "## Table 1: step responses (beat-averaged signals; band = max(2 % of the step, 0.5°) for angles)",
        "",
        "| channel | set point | overshoot, paper | overshoot, ours | settling, paper | settling, ours |",
        "|---|---|---|---|---|---|",
    ]
    for r in results["table1"]["speed"]:
        po, ps = PAPER["table1_speed"].get(round(r["setpoint"], 2), (None, None))
        lines.append(f"| speed | {r['setpoint']:g} m/s | {_fmt(po, '.2f', '–')} % | {_fmt(r['overshoot_pct'], '.1f', '–')} % "
                     f"(raw u {_fmt(r.get('overshoot_raw_pct'), '.1f', '–')} %) | {_fmt(ps, '.1f', '–')} s | {_sec(r['settling_time_s'])} |")
    for r in results["table1"]["yaw"]:
        po, ps = PAPER["table1_yaw"].get(int(round(r["setpoint"])), (None, None))
        ours_o = (f"peak deviation {r['peak_deviation']:.2f}°" if r["setpoint"] == 0
                  else f"{_fmt(r['overshoot_pct'], '.1f', '–')} %")
        ours_s = "–" if r["setpoint"] == 0 else _sec(r["settling_time_s"])
        lines.append(f"| yaw | {r['setpoint']:+g}° | {_fmt(po, '.2f', '–')} % | {ours_o} | {_fmt(ps, '.1f', '–')} s | "
                     f"{ours_s} |")
    lines += [
        "",
        "Notes: the paper's speed overshoots are a constant ~0.007-0.009 m/s, i.e. tail-beat ripple; we report the "
        "beat-averaged overshoot and the raw one beside it (D10). The paper's 0° yaw entry is undefined; we report "
        "the peak deviation. Settling is set by the controller gains, which the paper does not give (SPEC §2).",
        "",
        "## Table 2: roll and pitch by the ballast (D17)",
        "",
        "| motion | set point | settling, paper | settling, ours (rate-limited ballast, 0.02 m/s) | settling, ours (ideal ballast) | overshoot, ours |",
        "|---|---|---|---|---|---|",
    ]
    t2 = results["table2"]
    for ch in ("roll", "pitch"):
        sp, _, ps = PAPER["table2"][ch]
        lines.append(f"| {ch} | {sp:g}° | {ps:.2f} s | {_sec(t2[ch]['settling_time_s'])} | "
                     f"{_sec(t2[ch + '_ideal']['settling_time_s'])} | {_fmt(t2[ch]['overshoot_pct'], '.1f', '–')} % |")
    lines += [
        "",
        "The rate-limited ballast is the one compared with the paper. Roll: the passive roll frequency is ~11 rad/s "
        "(tiny roll inertia), so well under a second is plausible. Pitch: the passive pitch frequency is ~3.8 rad/s "
        "and 0.37 s would need ~30 % of the body mass moved ~5 cm in under 0.1 s (SPEC §3). \"never\" means the "
        "2 % band was not kept to the end of the run: with the water's added mass in the model, 20° of roll needs "
        "the roll ballast at its 12 mm stroke, and the swimming fish pitches nose-up (the beating tail's axial "
        "added-mass reaction acts 3 mm above the CG), so the pitch ballast holds ~10 mm against a disturbance "
        "that changes with speed. Both reach their set point within 1-3 s and hold it within 1.5-2° "
        "(tests/test_closedloop.py); no gain tried kept the 2 % band (docs/decisions.md).",
        "",
        "Stairs (the paper's levels are garbled; D16: 2-s levels, roll −20° → 0° → +20° and pitch +20° → 0° → +20°, "
        "together, at 0.2 m/s; paper: settling 0.18-0.26 s, roll overshoot 27-27.5 %):",
        "",
        "| level | roll: to | overshoot | settling | pitch: to | overshoot | settling |",
        "|---|---|---|---|---|---|---|",
    ]
    st = results.get("table2_stairs", {}).get("levels", {})
    for k, (r, q) in enumerate(zip(st.get("roll", []), st.get("pitch", []))):
        lines.append(f"| {k + 1} ({r['start_s']:g} s) | {r['to_deg']:+g}° | {_fmt(r['overshoot_pct'], '.1f', '–')} % | "
                     f"{_fmt(r['settling_time_s'], '.2f', '> 2 s')} | {q['to_deg']:+g}° | "
                     f"{_fmt(q['overshoot_pct'], '.1f', '–')} % | {_fmt(q['settling_time_s'], '.2f', '> 2 s')} |")
    lines += [
        "",
        "A 2-s level is shorter than the pitch loop's settling time, so most levels do not settle before the next "
        "one starts.",
        "",
        "## Table 3: path tracking RMSE (Eq. 31)",
        "",
        "| path | e_x paper | e_x ours | e_y paper | e_y ours | e_z paper | e_z ours | 3-D paper | 3-D ours | duration |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in ("p1", "p2"):
        r = results["table3"][name]
        pp = PAPER["table3"][name]
        ours = r["rmse_m"]
        lines.append(f"| {name.upper()} | {pp[0]:.4f} | {ours[0]:.4f} | {pp[1]:.4f} | {ours[1]:.4f} | {pp[2]:.4f} | "
                     f"{ours[2]:.4f} | {PAPER['table3_3d'][name]:.3f} | {r['rmse_3d_m']:.3f} | {r['duration_s']:g} s |")
    lines += [
        "",
        "The paper's e_y << e_x is implausible over a full circle (P2), where e_x ≈ e_y is expected, and for P1 it "
        "is inconsistent with the yaw bandwidth of Table 1 (SPEC §3): compare the 3-D figures.",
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
    rows += [(f"{n.upper()}, closed loop", results["table3"][n]) for n in ("p1", "p2")]
    for label, r in rows:
        lines.append(f"| {label} | {_fmt(r.get('head_yaw_amplitude_deg'), '.1f', '–')}° | "
                     f"{_fmt(r.get('snout_amplitude_bl'), '.3f', '–')} BL | {_fmt(_pct(r.get('surge_ripple')), '.1f', '–')} % | "
                     f"{_fmt(_pct(r.get('limiter_active_fraction')), '.1f', '–')} % | {_fmt(r.get('max_abs_joint_deg'), '.0f', '–')}° |")
    lines += [
        "",
        "Above ~0.27 m/s the driven joints pass 35°: at the paper's fixed 2.857 Hz, speed comes from amplitude alone.",
        "",
        "## Figures",
        "",
    ]
    lines += [f"- [{desc}](figures/{name})" for name, desc in FIGURES.items()]
    lines.append("")
    return "\n".join(lines)
