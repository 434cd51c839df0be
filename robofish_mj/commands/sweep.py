"""``robofish sweep``: a map of open-loop swimming over tail-beat frequency x amplitude scale.

Every grid point is a forward swim from rest (optionally also over the phase
lag Delta), run in parallel with ``mujoco.rollout`` on all cores
(:mod:`robofish_mj.openloop`). Writes a CSV with one row per point and heatmap
PNGs of surge speed, fin thrust, Strouhal number and cost of transport
(<prefix>_<column>.png; with several phase lags, one set per lag, _lag<deg>deg).

Columns of the CSV (SI units): frequency_Hz, amplitude_scale (multiplies the
gait's joint amplitudes), phase_lag_rad, surge_speed_mps, mean_speed_mps,
mean_thrust_N, strouhal, tail_amplitude_m, mean_power_W (net mechanical power
of the tail actuators, sum tau qdot), cost_of_transport (CoT = mean_power_W /
(m g U), U the surge speed; dimensionless), max_abs_roll_deg,
max_abs_pitch_deg, error (empty unless that fish diverged). Means are over the
second half of each run, trimmed to whole tail beats (Trajectory.summary).

Structure: ``plan`` (pure: the grid as points) -> ``jobs`` -> an execution
backend's ``run`` (:mod:`robofish_mj.execution`: ``--backend local`` threads
through ``mujoco.rollout``, ``--backend ray`` Ray tasks on a cluster; both give
the same rows) -> ``collect`` (pure: rows) -> ``write_csv`` / ``write_heatmaps``.
The speed and cost-of-transport maps draw the Strouhal band 0.2 <= St <= 0.4
(hatched, bounded by the St = 0.2 and 0.4 contours of the swept St) where
efficient swimmers cruise (Triantafyllou et al. 1993; Taylor et al., Nature 2003).
"""

from __future__ import annotations

import argparse
import csv
import math
from dataclasses import dataclass
from typing import Sequence

from . import _common

METRICS = (
    ("surge_speed_mps", "surge speed (m/s)"),
    ("mean_thrust_N", "mean fin thrust (N)"),
    ("strouhal", "Strouhal number (-)"),
    ("cost_of_transport", "cost of transport (-)"),
)
# Maps on which the Strouhal band is drawn, and the band (St, dimensionless).
STROUHAL_MAPS = ("surge_speed_mps", "cost_of_transport")
STROUHAL_BAND = (0.2, 0.4)
MAX_LABELLED_CELLS = 100  # maps with more cells carry no per-cell numbers
MAX_PRINTED_ROWS = 100  # larger sweeps print no table (the CSV has it)
COLUMNS = (
    "frequency_Hz", "amplitude_scale", "phase_lag_rad", "surge_speed_mps", "mean_speed_mps", "mean_thrust_N",
    "strouhal", "tail_amplitude_m", "mean_power_W", "cost_of_transport", "max_abs_roll_deg", "max_abs_pitch_deg",
    "error",
)


@dataclass(frozen=True)
class SweepPoint:
    """One grid point: tail-beat frequency (Hz), amplitude scale (-), phase lag (rad) and its fish."""

    frequency: float
    amplitude_scale: float
    phase_lag: float
    params: object  # FishParams with this frequency and phase lag


def jobs(points: Sequence[SweepPoint], *, gait: str = "forward") -> list:
    """The points as :class:`robofish_mj.execution.Job` s, for any execution backend. Pure."""
    from ..execution import Job

    return [Job(p.params, gait, p.amplitude_scale) for p in points]


def plan(params=None, *, frequencies: Sequence[float], amplitude_scales: Sequence[float],
         phase_lags: Sequence[float] | None = None) -> list[SweepPoint]:
    """The grid, frequency-major (then amplitude, then phase lag). Pure.

    Raises:
        ValueError: empty axes or values outside the Gait ranges.
    """
    from ..params import DEFAULT

    p0 = params or DEFAULT
    lags = list(phase_lags) if phase_lags else [p0.gait.phase_lag]
    if not frequencies or not amplitude_scales:
        raise ValueError("the sweep needs at least one frequency and one amplitude scale")
    points = []
    for f in frequencies:
        for a in amplitude_scales:
            if not 0.0 <= a <= 5.0:
                raise ValueError(f"amplitude scale must be in [0, 5], got {a:g}")
            for lag in lags:
                points.append(SweepPoint(float(f), float(a), float(lag), p0.replace(gait__frequency=f, gait__phase_lag=lag)))
    return points


def collect(points: Sequence[SweepPoint], summaries: Sequence[dict]) -> list[dict]:
    """CSV rows (COLUMNS) from the points and their summaries. Pure."""
    rows = []
    for p, s in zip(points, summaries):
        row = {"frequency_Hz": p.frequency, "amplitude_scale": p.amplitude_scale, "phase_lag_rad": p.phase_lag}
        for k in COLUMNS[3:-1]:
            v = s.get(k, math.nan)
            row[k] = float(v) if v is not None else math.nan
        row["error"] = s.get("error") or ""
        rows.append(row)
    return rows


def write_csv(rows: Sequence[dict], path: str) -> None:
    """The rows as CSV (atomic)."""

    from ..outputs import write_atomic

    with write_atomic(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(COLUMNS), lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def heatmap_paths(prefix: str, lags: Sequence[float]) -> list[tuple[float, str, str]]:
    """(phase lag, metric key, PNG path) of every heatmap: <prefix>_<metric>[_lag<deg>deg].png."""
    out = []
    for lag in lags:
        tag = "" if len(lags) == 1 else f"_lag{math.degrees(lag):.0f}deg"
        for key, _ in METRICS:
            out.append((lag, key, f"{prefix}_{key}{tag}.png"))
    return out


def write_heatmaps(rows: Sequence[dict], prefix: str) -> list[str]:
    """One PNG per metric (METRICS) and phase lag: the frequency x amplitude map; atomic. Returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..outputs import save_figure

    lags = sorted({r["phase_lag_rad"] for r in rows})
    written = []
    for lag, key, path in heatmap_paths(prefix, lags):
        fig, ax = plt.subplots(figsize=(6, 4.5), constrained_layout=True)
        draw_map(fig, ax, rows, key, lag)
        save_figure(fig, path, dpi=100)
        written.append(path)
    return written


def draw_map(fig, ax, rows: Sequence[dict], key: str, lag: float, *, ylabel: str = "amplitude scale (-)") -> None:
    """One metric of the rows at one phase lag as a frequency x amplitude-scale heatmap on ``ax``.

    Cells carry their values when there are at most MAX_LABELLED_CELLS; the
    speed and cost-of-transport maps (STROUHAL_MAPS) get the Strouhal band.
    """
    import numpy as np

    freqs = sorted({r["frequency_Hz"] for r in rows})
    amps = sorted({r["amplitude_scale"] for r in rows})
    label = dict(METRICS)[key]
    grid = _grid(rows, key, lag, freqs, amps)
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", extent=_extent(freqs, amps))
    ax.set_xlabel("tail-beat frequency (Hz)")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{label}, phase lag {math.degrees(lag):.0f} deg")
    fig.colorbar(im, ax=ax)
    if key in STROUHAL_MAPS:
        ff, aa = np.meshgrid(freqs, amps)
        draw_strouhal_band(ax, ff, aa, _grid(rows, "strouhal", lag, freqs, amps))
        ax.set_title(f"{label}, phase lag {math.degrees(lag):.0f} deg\nhatched: Strouhal {STROUHAL_BAND[0]:g}-{STROUHAL_BAND[1]:g}")
    if grid.size <= MAX_LABELLED_CELLS:
        for (j, i), v in np.ndenumerate(grid):
            if np.isfinite(v):
                ax.text(_centre(freqs, i), _centre(amps, j), f"{v:.3g}", ha="center", va="center", color="w", fontsize=7)


def _grid(rows, key: str, lag: float, freqs, amps):
    """(len(amps), len(freqs)) array of one metric at one phase lag; NaN where missing or not finite."""
    import numpy as np

    grid = np.full((len(amps), len(freqs)), np.nan)
    for r in rows:
        if r["phase_lag_rad"] == lag and math.isfinite(r[key]):
            grid[amps.index(r["amplitude_scale"]), freqs.index(r["frequency_Hz"])] = r[key]
    return grid


def draw_strouhal_band(ax, x, y, strouhal) -> None:
    """Hatch STROUHAL_BAND on a map and draw its two St contours (dashed, labelled).

    ``x``, ``y`` and ``strouhal`` are the points' coordinates and Strouhal
    numbers, any equal shapes (a grid or scattered points: triangulated);
    non-finite St values are left out; nothing is drawn with fewer than 3 points.
    """
    import numpy as np

    x, y, st = (np.ravel(np.asarray(v, dtype=float)) for v in (x, y, strouhal))
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(st)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return
    x, y, st = x[ok], y[ok], st[ok]
    lo, hi = STROUHAL_BAND
    band = ax.tricontourf(x, y, st, levels=[lo, hi], colors="none", hatches=["//"])
    band.set_edgecolor((1, 1, 1, 0.5))
    band.set_linewidth(0)
    cs = ax.tricontour(x, y, st, levels=[lo, hi], colors="w", linewidths=1.2, linestyles="--")
    ax.clabel(cs, fmt=lambda v: f"St {v:g}", fontsize=7)


def _edges(values):
    if len(values) == 1:
        return values[0] - 0.5, values[0] + 0.5
    lo = values[0] - 0.5 * (values[1] - values[0])
    hi = values[-1] + 0.5 * (values[-1] - values[-2])
    return lo, hi


def _extent(xs, ys):
    return (*_edges(xs), *_edges(ys))


def _centre(values, i):
    # imshow spreads cells evenly over the extent
    lo, hi = _edges(values)
    return lo + (i + 0.5) * (hi - lo) / len(values)


def _float_list(name: str, lo: float, hi: float):
    def parse(text: str) -> list[float]:
        try:
            vals = [float(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be comma-separated numbers, got {text!r}") from None
        if not vals:
            raise argparse.ArgumentTypeError(f"{name} needs at least one value")
        for v in vals:
            if not (math.isfinite(v) and lo <= v <= hi):
                raise argparse.ArgumentTypeError(f"{name} values must be in [{lo:g}, {hi:g}], got {v:g}")
        return sorted(set(vals))

    parse.__name__ = name
    return parse


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "sweep",
        help="map speed, thrust, Strouhal and cost of transport over frequency x amplitude (all cores)",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("--frequencies", type=_float_list("--frequencies", 0.1, 10.0), default=[1.5, 2.0, 2.5, 2.857, 3.5],
                        help="tail-beat frequencies (Hz), comma-separated (default 1.5,2,2.5,2.857,3.5)")
    parser.add_argument("--amplitudes", type=_float_list("--amplitudes", 0.0, 5.0), default=[0.5, 0.75, 1.0, 1.25],
                        help="amplitude scales of the gait's joint amplitudes, comma-separated (default 0.5,0.75,1,1.25)")
    parser.add_argument("--phase-lags", type=_float_list("--phase-lags", -180.0, 180.0), default=None, metavar="DEG",
                        help="phase lags Delta (deg), comma-separated (default: the gait's, 45)")
    parser.add_argument("--duration", type=_common.ranged_float("--duration", 0.0, 600.0, lo_open=True, unit="s"),
                        default=10.0, help="simulated time per point (s, default 10)")
    _common.add_backend_arguments(parser)
    parser.add_argument("--csv", default="sweep.csv", help="CSV to write (default sweep.csv)")
    parser.add_argument("--plot-prefix", default="sweep", help="heatmap PNG path prefix (default sweep -> sweep_surge_speed_mps.png, ...)")
    parser.add_argument("--no-plot", action="store_true", help="write the CSV only")
    parser.add_argument("--force", action="store_true", help="overwrite existing output files")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.set_defaults(func=run)


def _check_outputs(paths: Sequence[str], force: bool) -> None:
    """ValueError / PermissionError before the swims if any output cannot be written (or exists, without force)."""
    from ..outputs import check_output_path

    for path in paths:
        check_output_path(path, force=force, option="--csv" if path.lower().endswith(".csv") else "--plot-prefix")


def run(args: argparse.Namespace) -> int:
    lags = [math.radians(v) for v in args.phase_lags] if args.phase_lags else None
    points = plan(frequencies=args.frequencies, amplitude_scales=args.amplitudes, phase_lags=lags)
    if not args.csv.lower().endswith(".csv"):
        raise ValueError(f"--csv must name a .csv file, got {args.csv!r}")
    lag_values = sorted({p.phase_lag for p in points})
    pngs = [] if args.no_plot else [path for _, _, path in heatmap_paths(args.plot_prefix, lag_values)]
    _check_outputs([args.csv] + pngs, args.force)
    with _common.open_backend(args) as backend:
        bar = _common.Progress(len(points), f"sweep ({len(points)} swims, {backend.name})")
        summaries = backend.run(jobs(points), duration=args.duration, progress=bar.update)
        bar.close()
    rows = collect(points, summaries)
    write_csv(rows, args.csv)
    written = write_heatmaps(rows, args.plot_prefix) if not args.no_plot else []
    if args.json:
        _common.print_json({"rows": rows, "csv": args.csv, "plots": written})
        return 0
    print(f"{len(rows)} swims of {args.duration:g} s; wrote {args.csv}" + (f", {', '.join(written)}" if written else ""))
    if len(rows) > MAX_PRINTED_ROWS:
        failed = sum(1 for r in rows if r["error"])
        print(f"({len(rows)} rows: see the CSV; {failed} diverged)")
        return 0
    print(f"{'f (Hz)':>7} {'amp':>5} {'lag':>5} {'U (m/s)':>8} {'T (N)':>8} {'St':>6} {'CoT':>7}")
    for r in rows:
        print(f"{r['frequency_Hz']:7.3f} {r['amplitude_scale']:5.2f} {math.degrees(r['phase_lag_rad']):5.0f} "
              f"{r['surge_speed_mps']:8.3f} {r['mean_thrust_N']:8.4f} {r['strouhal']:6.3f} {r['cost_of_transport']:7.3f}"
              + (f"  ({r['error']})" if r["error"] else ""))
    return 0
