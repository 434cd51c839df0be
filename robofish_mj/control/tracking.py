"""The autopilot's path-tracking configurations: the paper's guidance law and ours.

NumPy only (no mujoco). The constants of "ours" are a calibration, measured on the MuJoCo
plant with the default parameters (docs/decisions.md, "Tracking guidance").
"""

from __future__ import annotations

from dataclasses import replace

from .autopilot import AutopilotConfig, yaw_gains

__all__ = ["GUIDANCES", "TRACK_LOOKAHEAD", "TRACK_ZETA", "TRACK_YAW_WN", "TRACK_YAW_ZETA", "track_config",
           "guidance_config"]

# Calibrated on our own path family (benchmarks/tracking_family.py: sinusoidal weaves, a helix and random
# paths; P1 / P2 held out): a 1 s look-ahead and a yaw loop of omega_n 1.6 rad/s, zeta 0.5 (designed on the
# 0.164 m/s plant gain; at 0.4 m/s the gain is ~2.3x, since the turning radius depends on the bias alone).
TRACK_LOOKAHEAD = 1.0  # s, heading / pitch look-ahead of the default tracking guidance
TRACK_ZETA = 3.0  # 1/s, along-track speed gain of the default tracking guidance
TRACK_YAW_WN, TRACK_YAW_ZETA = 1.6, 0.5  # rad/s, -: the tracking yaw loop
GUIDANCES = ("ours", "paper")  # the named guidance laws (guidance_config)


def track_config(base: AutopilotConfig | None = None) -> AutopilotConfig:
    """Our tracking guidance: ``base`` (default AutopilotConfig()) with lookahead_time = TRACK_LOOKAHEAD,
    speed_law = "along_track" (path speed fed forward plus zeta times the signed along-track error),
    zeta = TRACK_ZETA and the tracking yaw loop (TRACK_YAW_WN, TRACK_YAW_ZETA); the curvature
    feed-forward (``AutopilotConfig.turn_feedforward``) stays off.

    Measured on the MuJoCo plant, 3-D RMSE: P1 0.059 m (y 0.047 m, the weave followed), P2 0.006 m,
    joints <= 34.2 deg; the paper's law (:func:`guidance_config` ``"paper"``) gives P1 0.84 m, P2 0.78 m.
    """
    return replace(base or AutopilotConfig(), lookahead_time=TRACK_LOOKAHEAD, speed_law="along_track",
                   zeta=TRACK_ZETA, yaw=yaw_gains(TRACK_YAW_WN, TRACK_YAW_ZETA))


def guidance_config(guidance: str) -> AutopilotConfig:
    """The autopilot configuration of a named guidance law (GUIDANCES).

    "paper": the paper's Eq. (23) guidance on our fish, ``AutopilotConfig()`` as it is: pure pursuit of
    path(t) (no look-ahead), v_ref = min(zeta |Delta|, v_max) with zeta = 4 1/s, the set-point yaw loop.
    "ours": :func:`track_config`, which departs from it in four ways: a TRACK_LOOKAHEAD s look-ahead
    for heading and pitch, the along-track speed law (path speed fed forward plus zeta times the
    signed along-track error), zeta = TRACK_ZETA, and the tracking yaw loop (TRACK_YAW_WN, TRACK_YAW_ZETA).
    """
    if guidance not in GUIDANCES:
        raise ValueError(f"guidance must be one of {', '.join(GUIDANCES)}; got {guidance!r}")
    return track_config() if guidance == "ours" else AutopilotConfig()
