"""Wall time per simulated second: MuJoCo model vs the analytic (scipy) model.

Usage: python benchmarks/analytic_vs_mujoco.py [--duration S] [--gait forward] [--lsoda]

Prints each model's wall time per simulated second, the ratio (analytic / MuJoCo;
issue 3 expects the MuJoCo path to be >= 5x faster) and the surge speeds. Same params
both sides; the MuJoCo run is ``openloop.simulate(record_every=10)`` (native numba
callback when numba is installed; a 1 s warm-up run first, so JIT compilation is not
timed); the analytic run is set up as ``robofish compare`` sets it up (recoil, the
ellipsoid hull law, the per-link added mass MuJoCo's mass matrix carries, the
measured tow drag), and once more as the paper's own model (fixed-base tail,
Fossen D(nu), Eq. 15's spheroid M_A). One process, one core.
Never imported by the tests.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds (default 10)")
    ap.add_argument("--gait", default="forward", help="forward, ccw or cw")
    ap.add_argument("--lsoda", action="store_true", help="also time the analytic model with LSODA")
    args = ap.parse_args()

    from robofish_mj import analytic, openloop

    openloop.simulate(gait=args.gait, duration=1.0, record_every=10)  # warm-up: numba JIT, caches
    rows = [("mujoco", openloop.simulate(gait=args.gait, duration=args.duration, record_every=10))]
    cmp_kw = dict(recoil=True, hull_model="ellipsoid", hull_added_mass="links", added_mass_coriolis=False,
                  tow_drag=analytic.MUJOCO_TOW_DRAG)
    methods = ("BDF", "LSODA") if args.lsoda else ("BDF",)
    for method in methods:
        rows.append((f"analytic {method}", analytic.simulate(gait=args.gait, duration=args.duration, method=method, **cmp_kw)))
    rows.append(("analytic paper", analytic.simulate(gait=args.gait, duration=args.duration, added_mass_coriolis=False,
                                                      tow_drag=analytic.MUJOCO_TOW_DRAG)))
    base = rows[0][1].wall_time_s / args.duration
    print(f"{args.gait}, {args.duration:g} s simulated, one process")
    print(f"{'model':<16} {'wall s / sim s':>14} {'vs mujoco':>10} {'surge m/s':>10}")
    for name, tr in rows:
        per = tr.wall_time_s / args.duration
        print(f"{name:<16} {per:>14.3f} {per / base:>9.1f}x {tr.summary()['surge_speed_mps']:>10.3f}")
    ratio = rows[1][1].wall_time_s / rows[0][1].wall_time_s
    print(f"MuJoCo is {ratio:.1f}x faster than the analytic model (compare setup, BDF)"
          f"{'' if ratio >= 5 else '  -- below the 5x expected by issue 3'}")


if __name__ == "__main__":
    main()
