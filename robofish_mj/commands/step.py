"""``robofish step``: one closed-loop set-point step (Tables 1-2, D15-D17).

``robofish step {speed,yaw,pitch,roll} VALUE`` - speed in m/s (0..0.45), angles
in degrees (-45..45; negative values are plain arguments: ``robofish step pitch -15``).
Starting states as in ``experiments.run_step_test``: a speed step starts from the steady state of
``--initial-speed`` (default: the Table 1 set point before VALUE in 0 -> 0.1 -> 0.2 -> 0.3 -> 0.4
m/s; from 0 at rest), held 20 s under closed loop first; pitch/roll from steady swimming at
TILT_STEP_SPEED (6 s after the step); yaw from rest at 0.2 m/s. JSON keys: channel, setpoint,
initial, overshoot_pct (on settling_signal), overshoot_raw_pct, reach_time_s (first reaching the set
point), warmup (the last 5 s before the step), settling_time_s (null = never settled),
settling_band_pct, settling_band (units of VALUE), settling_signal ("beat-averaged" = the mean over
one tail beat, or "raw"), steady_state_error (last 5 s, units of VALUE), peak_deviation,
ideal_ballast, sim_time_s (after the step), wall_time_s, and the recoil and joint keys.
"""

from __future__ import annotations

import argparse

from ._common import Progress, print_json, ranged_float

CHANNEL_RANGES = {"speed": (0.0, 0.45, "m/s"), "yaw": (-45.0, 45.0, "deg"), "pitch": (-45.0, 45.0, "deg"),
                  "roll": (-45.0, 45.0, "deg")}


def register(sub) -> None:
    p = sub.add_parser(
        "step",
        help="closed-loop step response of one channel (speed m/s, yaw/pitch/roll deg)",
        description="Step one autopilot channel on the MuJoCo carp and report overshoot and settling.",
    )
    p.add_argument("channel", choices=tuple(CHANNEL_RANGES), help="the channel to step")
    # a string here: argparse would read "-15" as an option; step_value() validates it per channel
    p.add_argument("value", metavar="VALUE", help="set point: m/s for speed (0..0.45), degrees otherwise (-45..45)")
    p.add_argument("--duration", type=ranged_float("--duration", 0.0, 3600.0, lo_open=True, unit="s"),
                   default=None, help="simulated seconds (default 40 for speed/yaw, 6 for pitch/roll)")
    p.add_argument("--initial-speed", type=ranged_float("--initial-speed", 0.0, 0.45, unit="m/s"), default=None,
                   help="speed steps: the steady speed it starts from (default: the Table 1 set point before "
                        "VALUE, 0 -> 0.1 -> 0.2 -> 0.3 -> 0.4 m/s)")
    p.add_argument("--ideal-ballast", action="store_true", help="no ballast rate limit (D17)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def step_value(channel: str, text: str) -> float:
    lo, hi, unit = CHANNEL_RANGES[channel]
    return ranged_float(f"{channel} VALUE", lo, hi, unit=unit)(text)


def run(args: argparse.Namespace) -> int:
    from ..experiments import run_step_test

    try:
        value = step_value(args.channel, args.value)
    except argparse.ArgumentTypeError as exc:
        raise ValueError(str(exc)) from None
    if args.initial_speed is not None and args.channel != "speed":
        raise ValueError(f"--initial-speed applies to speed steps only, got channel {args.channel!r}")
    duration = args.duration if args.duration is not None else (40.0 if args.channel in ("speed", "yaw") else 6.0)
    bar = Progress(duration, f"step {args.channel}")
    r = run_step_test(args.channel, value, duration=duration, ideal_ballast=args.ideal_ballast,
                      initial_speed=args.initial_speed, progress=bar.update)
    bar.close()
    s = r.summary()
    if args.json:
        print_json(s)
        return 0
    unit = CHANNEL_RANGES[args.channel][2]
    for k, v in s.items():
        print(f"{k:22s} {v}" + (f" {unit}" if k in ("setpoint", "steady_state_error") else ""))
    return 0
