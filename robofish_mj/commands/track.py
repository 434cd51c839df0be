"""``robofish track``: path tracking along P1, P2 or a CSV path (Table 3, D12-D13).

``robofish track {p1,p2,PATH.csv} [--guidance {ours,paper}]``; the CSV has a header naming
t,x,y,z (NED, m; t from 0 s). ``--guidance ours`` (default) is ``control.tracking.track_config()``:
look-ahead steering, the along-track speed law with the path speed fed forward, zeta 3 1/s and
the tracking yaw loop, the run of the Table 3 tests; ``--guidance paper`` is the paper's Eq. (23)
on our fish, ``AutopilotConfig()`` as it is (``control.tracking.guidance_config``). JSON keys: path,
guidance, rmse_m ([x, y, z]), rmse_3d_m, mean_speed_mps, duration_s, sim_time_s, wall_time_s, the
recoil and joint keys (and video with ``--video FILE``: the run's record replayed).
"""

from __future__ import annotations

import argparse

from ..control.tracking import GUIDANCES
from ._common import Progress, print_json, ranged_float
from .render import DEFAULT_CAMERA, _user_errors, add_video_argument, check_video


def register(sub) -> None:
    p = sub.add_parser(
        "track",
        help="closed-loop path tracking (p1, p2 or a t,x,y,z CSV) and per-axis RMSE",
        description="Track a 3-D path with the autopilot on the MuJoCo carp; the fish starts on the path.",
    )
    p.add_argument("path", metavar="{p1,p2,PATH.csv}", help="p1, p2 or a CSV file with columns t,x,y,z")
    p.add_argument("--duration", type=ranged_float("--duration", 0.0, 3600.0, lo_open=True, unit="s"),
                   default=None, help="simulated seconds (default: the path's duration)")
    p.add_argument("--guidance", choices=GUIDANCES, default=GUIDANCES[0],
                   help="ours (default): look-ahead, along-track speed law, path speed fed forward; "
                        "paper: the paper's Eq. 23 as it is")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_video_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..experiments import run_track
    from ..control.paths import get_path

    path = get_path(args.path)  # FileNotFoundError / ValueError -> one line, exit 2
    check_video(args)  # an existing --video FILE without --force: exit 2 before simulating
    duration = args.duration if args.duration is not None else path.duration
    bar = Progress(duration, f"track {path.name}")
    if args.video:
        from .. import render

        r = _user_errors(lambda: render.render_track(
            path, args.video, duration=duration, camera=args.video_camera or DEFAULT_CAMERA,
            overwrite=True, progress=bar.update, guidance=args.guidance))["track"]
    else:
        r = run_track(path, duration=duration, guidance=args.guidance, progress=bar.update)
    bar.close()
    s = r.summary()
    if args.video:
        s["video"] = str(args.video)
    if args.json:
        print_json(s)
        return 0
    for k, v in s.items():
        print(f"{k:16s} {v}")
    return 0
