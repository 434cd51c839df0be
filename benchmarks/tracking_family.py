"""Calibrate the tracking guidance on our own family of paths, never on P1 or P2.

The family: three sinusoidal weaves (amplitude 0.1-0.2 m, period 5-8 s, 0.3-0.4 m/s, one diving),
a helix (radius 1.2 m, 0.35 m/s) and two random paths of ``control.paths.random_path`` (seeds 11, 12),
40 s each. For each guidance setting (look-ahead s, yaw omega_n rad/s, yaw zeta, turn feed-forward
rad m, feed-forward lead s) it prints the 3-D RMSE per path, their mean and the largest joint angle.
P1 and P2 are then run once with the chosen setting, as held-out paths (``--held-out``).

    .venv/bin/python benchmarks/tracking_family.py --grid '[[1.0, 1.6, 0.5, 0, 0], [2.25, 0.52, 0.33, 0, 0]]'

Results (docs/decisions.md, "Tracking guidance") are recorded in benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

import numpy as np

from robofish_mj import experiments
from robofish_mj.control import paths, tracking
from robofish_mj.control.autopilot import yaw_gains

DURATION_S = 40.0


def _weave(amplitude_m: float, period_s: float, speed_mps: float, dive_mps: float = 0.0) -> paths.Path:
    w = 2.0 * math.pi / period_s

    def pos(t):
        t = np.asarray(t, dtype=float)
        return np.stack([speed_mps * t, amplitude_m * np.sin(w * t), dive_mps * t], axis=-1)

    def vel(t):
        t = np.asarray(t, dtype=float)
        return np.stack([speed_mps + 0 * t, amplitude_m * w * np.cos(w * t), dive_mps + 0 * t], axis=-1)

    return paths.from_callable(pos, DURATION_S, velocity=vel,
                               name=f"weave {amplitude_m:g} m / {period_s:g} s at {speed_mps:g} m/s")


def _helix(radius_m: float, speed_mps: float, dive_mps: float) -> paths.Path:
    w = speed_mps / radius_m

    def pos(t):
        t = np.asarray(t, dtype=float)
        return np.stack([radius_m * np.sin(w * t), radius_m * (1 - np.cos(w * t)), dive_mps * t], axis=-1)

    def vel(t):
        t = np.asarray(t, dtype=float)
        return np.stack([speed_mps * np.cos(w * t), speed_mps * np.sin(w * t), dive_mps + 0 * t], axis=-1)

    return paths.from_callable(pos, DURATION_S, velocity=vel, name=f"helix {radius_m:g} m")


def family() -> list[paths.Path]:
    """Our calibration paths (P1 and P2 are not among them)."""
    return [_weave(0.1, 6.0, 0.35), _weave(0.2, 8.0, 0.3), _weave(0.15, 5.0, 0.4, 0.02), _helix(1.2, 0.35, 0.03),
            paths.random_path(11, duration=DURATION_S, name="random 11"),
            paths.random_path(12, duration=DURATION_S, name="random 12")]


def config(lookahead_s: float, yaw_wn: float, yaw_zeta: float, feedforward: float, lead_s: float):
    """track_config() with these guidance settings."""
    return dataclasses.replace(tracking.track_config(), lookahead_time=lookahead_s, yaw=yaw_gains(yaw_wn, yaw_zeta),
                               turn_feedforward=feedforward, feedforward_lead_s=lead_s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", default="[[1.0, 1.6, 0.5, 0, 0]]",
                    help="JSON list of [look-ahead s, yaw omega_n, yaw zeta, feed-forward rad m, lead s]")
    ap.add_argument("--held-out", action="store_true", help="also run P1 and P2 with each setting")
    args = ap.parse_args()
    try:
        grid = json.loads(args.grid)
        grid = [[float(x) for x in row] for row in grid]
        if not grid or any(len(row) != 5 for row in grid):
            raise ValueError
    except (ValueError, TypeError):
        ap.error("--grid must be a JSON list of 5-number lists, e.g. '[[1.0, 1.6, 0.5, 0, 0]]'")
    fam = family()
    print("paths:", "; ".join(p.name for p in fam))
    for row in grid:
        cfg = config(*row)
        runs = [experiments.run_track(p, config=cfg) for p in fam]
        e = [r.rmse_3d_m for r in runs]
        jmax = max(r.physics["max_abs_joint_deg"] for r in runs)
        line = f"{row} mean 3-D {np.mean(e):.4f} m | " + " ".join(f"{x:.3f}" for x in e) + f" | joints <= {jmax:.1f} deg"
        if args.held_out:
            for name in ("p1", "p2"):
                r = experiments.run_track(name, config=cfg)
                line += f" | {name} y {r.rmse_m[1]:.4f} 3-D {r.rmse_3d_m:.4f} m"
        print(line, flush=True)


if __name__ == "__main__":
    main()
