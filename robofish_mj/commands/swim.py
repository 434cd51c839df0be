"""``robofish swim``: open-loop swimming from rest, summary as text or JSON.

JSON keys (SI units; earth frame = the paper's NED, z positive down):
surge_speed_mps (mean body-forward velocity over the second half; > 0 = head
first), mean_speed_mps (speed over ground, cycle to cycle), yaw_rate_dps
(second-half mean; > 0 = clockwise seen from above = the paper's "CCW" in its
X-right/Y-up plots), mean_thrust_N / peak_thrust_N (fin thrust along body x,
cycle mean and peak), strouhal (f x tail-tip peak-to-peak / surge speed; null
when the fish does not swim forward), tail_amplitude_m (half amplitude),
depth_change_m, max_abs_pitch_deg, max_abs_roll_deg, final_position_m [x, y, z],
sim_time_s, wall_time_s.
"""

from __future__ import annotations

import argparse
import math

from ._common import Progress, print_json, ranged_float
from .render import DEFAULT_CAMERA, _user_errors, add_video_argument, check_video

SUMMARY_LINES = (
    ("surge speed", "surge_speed_mps", "m/s", "{:.3f}"),
    ("mean speed over ground", "mean_speed_mps", "m/s", "{:.3f}"),
    ("yaw rate (NED, + = clockwise from above)", "yaw_rate_dps", "deg/s", "{:.2f}"),
    ("fin thrust, cycle mean", "mean_thrust_N", "N", "{:.4f}"),
    ("fin thrust, peak", "peak_thrust_N", "N", "{:.4f}"),
    ("Strouhal number", "strouhal", "", "{:.3f}"),
    ("tail-tip half amplitude", "tail_amplitude_m", "m", "{:.4f}"),
    ("depth change (+ = deeper)", "depth_change_m", "m", "{:.4f}"),
    ("max |pitch|", "max_abs_pitch_deg", "deg", "{:.2f}"),
    ("max |roll|", "max_abs_roll_deg", "deg", "{:.2f}"),
    ("simulated time", "sim_time_s", "s", "{:.2f}"),
    ("wall time", "wall_time_s", "s", "{:.2f}"),
)


def _float_tuple(name: str, n: int, lo: float, hi: float, unit: str):
    """An argparse ``type=`` for ``n`` comma-separated finite numbers in [lo, hi] (in ``unit``)."""
    one = ranged_float(name, lo, hi, unit=unit)

    def parse(text: str) -> tuple:
        vals = tuple(one(v) for v in text.split(","))
        if len(vals) != n:
            raise argparse.ArgumentTypeError(f"{name} needs {n} comma-separated values ({unit}), got {text!r}")
        return vals

    parse.__name__ = name
    return parse


def register(sub) -> None:
    from ..openloop import GAITS

    p = sub.add_parser(
        "swim",
        help="swim open loop from rest and report speed, thrust, Strouhal number",
        description="Swim the MuJoCo carp open loop from rest (tail beat ramps in over 0.5 s).",
    )
    p.add_argument("--gait", choices=GAITS, default="forward",
                   help="tail pattern; 'paper' = Fig. 11's 80 s forward/CCW/CW schedule (default: forward)")
    p.add_argument("--duration", type=ranged_float("--duration", 0.0, 3600.0, lo_open=True, unit="s"),
                   default=None, help="simulated seconds (default 20; 80 for --gait paper)")
    p.add_argument("--frequency", type=ranged_float("--frequency", 0.0, 10.0, lo_open=True, unit="Hz"),
                   default=None, help="tail-beat frequency in Hz (default 2.857, the paper's)")
    p.add_argument("--amplitudes", type=_float_tuple("--amplitudes", 3, 0.0, 45.0, "deg"), default=None, metavar="A2,A3,A4",
                   help="servo amplitudes Theta_2,Theta_3,Theta_4 in deg (default 3,8,24)")
    p.add_argument("--phase-lag", type=ranged_float("--phase-lag", -180.0, 180.0, unit="deg"), default=None, metavar="DEG",
                   help="phase lag Delta between successive servo joints in deg (default 122)")
    p.add_argument("--joint2-lead", type=ranged_float("--joint2-lead", -180.0, 180.0, unit="deg"), default=None,
                   metavar="DEG", help="phase lead of joint 2 over the travelling wave in deg (default -46)")
    p.add_argument("--link-lengths", type=_float_tuple("--link-lengths", 5, 0.0, 1.0, "m"), default=None,
                   metavar="L1,...,L5", help="link lengths l_1..l_5 in m (default 0.044,0.043,0.040,0.010,0.063)")
    p.add_argument("--inflow", choices=("relative", "fixed"), default=None,
                   help="fin inflow: the fin's actual velocity (relative, default) or the paper's U_m = 0.08 m/s (fixed)")
    p.add_argument("--drive", choices=("servo", "torque"), default=None,
                   help="tail drive: servos on sine references (default) or the paper's raw torques")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_video_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .. import openloop
    from ..params import DEFAULT

    kw = {}
    if args.frequency is not None:
        kw["gait__frequency"] = args.frequency
    if args.amplitudes is not None:
        kw["gait__amplitudes_deg"] = args.amplitudes
    if args.phase_lag is not None:
        kw["gait__phase_lag"] = math.radians(args.phase_lag)
    if args.joint2_lead is not None:
        kw["gait__joint2_lead_deg"] = args.joint2_lead
    if args.link_lengths is not None:
        kw["geometry__link_lengths"] = args.link_lengths
    if args.inflow is not None:
        kw["fluid__inflow"] = args.inflow
    if args.drive is not None:
        kw["servo__drive"] = args.drive
    params = DEFAULT.replace(**kw)
    check_video(args)  # an existing --video FILE without --force: exit 2 before simulating
    duration = args.duration if args.duration is not None else (80.0 if args.gait == "paper" else 20.0)
    bar = Progress(duration, f"swim {args.gait}")
    if args.video:
        from .. import render

        result = _user_errors(lambda: render.render_swim(
            params, args.gait, duration, args.video, camera=args.video_camera or DEFAULT_CAMERA,
            progress=bar.update, record_every=1, overwrite=args.force,
        ))
        traj = result["trajectory"]
    else:
        traj = openloop.simulate(params, gait=args.gait, duration=duration, progress=bar.update)
    bar.close()
    summary = traj.summary()
    if args.video:
        summary["video"] = str(args.video)
    if args.json:
        print_json(summary)
        return 0
    print(f"robofish swim --gait {args.gait}: {duration:g} s at {params.gait.frequency:g} Hz, inflow {params.fluid.inflow}, {params.servo.drive} drive")
    for label, key, unit, fmt in SUMMARY_LINES:
        print(f"  {label:<42} {fmt.format(summary[key])} {unit}".rstrip())
    x, y, z = summary["final_position_m"]
    print(f"  {'final position (NED)':<42} [{x:.3f}, {y:.3f}, {z:.3f}] m")
    return 0
