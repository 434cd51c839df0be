"""The closed-loop experiments on the MuJoCo carp: Tables 1-3 (D15-D17; docs/validation.md, "The paper's claims").

Bounds are the measured values (robofish reproduce, after the speed channel began driving the tail-beat
frequency) with a small margin for round-off across platforms, each with its measurement in a comment:
speed steps from the previous set point's steady state (0 -> 0.1 -> 0.2 -> 0.3 -> 0.4 m/s); yaw steps
from rest at 0.2 m/s; roll 20 deg and pitch -15 deg from steady swimming at 0.2 m/s, one at a time and
together (the paper's Table 2 step; rate-limited ballast, and the ideal one, D17); P1/P2 every axis
RMSE <= 0.15 m over the paper's durations with our guidance, and the paper's Eq. 23 law measurably
worse; user CSV paths (circles, a helix, a figure-eight) < 0.3 m 3-D.
"""

from __future__ import annotations

import numpy as np
import pytest

from robofish_mj.control.speed_map import speed_to_drive
from robofish_mj.control.tracking import track_config
from robofish_mj.experiments import (TABLE1_SPEED_CHAIN, beat_mean, run_step_test, run_tilt_step, run_track,
                                     table1_initial_speed)

slow = pytest.mark.slow


def test_beat_mean_removes_the_beat_at_a_changing_frequency():
    """A trend plus a beat and its third harmonic, the frequency rising 2.4 -> 3.4 Hz: the one-beat mean
    returns the trend (a fixed 0.35 s window would leave 8 % of a 3.1 Hz beat)."""
    t = np.arange(0.0, 20.0, 0.01)
    f = 2.4 + 0.05 * t
    phase = 2 * np.pi * np.concatenate(([0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * 0.01)))
    y = 0.3 * t + 5.0 * np.sin(phase) + 2.0 * np.cos(3 * phase)
    inner = slice(50, -50)  # the ends' shifted window sees the trend off-centre
    assert np.max(np.abs(beat_mean(t, y, f) - 0.3 * t)[inner]) < 0.02  # measured 0.008 of a 5-unit beat


def test_table1_speed_chain():
    assert TABLE1_SPEED_CHAIN == (0.0, 0.1, 0.2, 0.3, 0.4)
    assert [table1_initial_speed(v) for v in (0.1, 0.2, 0.3, 0.4, 0.25, 0.05, 0.45)] == \
        [0.0, 0.1, 0.2, 0.3, 0.2, 0.0, 0.4]


@slow
@pytest.mark.parametrize("v", [0.1, 0.2, 0.3, 0.4])
def test_table1_speed_step(v):
    """Each step starts from the steady state of the set point before it, the command carried over (no
    pre-set). Measured (40 s after the step): one-beat-mean overshoot 0-0.7 % (raw 1.3-4.4 %), largest
    error after 20 s 3.6-8.7 mm/s; the 2 % band is kept from 23-37 s on, slower than the paper's 12-16 s,
    because the speed PI was calibrated for steps from rest with the command pre-set (docs/decisions.md,
    "Closed-loop gains"): its error falls by e in ~7 s."""
    r = run_step_test("speed", v, duration=30)
    assert r.initial == pytest.approx(round(v - 0.1, 1))
    drive0 = r.record.extra["command"][0, 0]  # the speed drive held as the step begins
    if r.initial == 0.0:
        assert r.warmup == {} and drive0 == 0.0  # at rest with the drive at 0: the steady state of 0 m/s
    else:
        w = r.warmup
        # steady before the step: over the warm-up's last 5 s the one-beat mean speed is within 0.5 mm/s of
        # the set point (measured) and spans <= 2.2 mm/s
        assert abs(w["speed_mean_mps"] - r.initial) <= 0.001 and w["speed_span_mps"] <= 0.003, w
        # the command carries over: the warm-up's own drive, ~0.4-0.5 below the open-loop value for v
        assert drive0 == pytest.approx(w["speed_drive"]) and speed_to_drive(v) - drive0 > 0.3
    assert r.overshoot_pct <= 1.0  # measured <= 0.66 %
    assert _band_after(r, 20.0) <= 0.010  # m/s, measured 3.6-8.7 mm/s
    assert abs(r.steady_state_error) <= 0.005  # m/s, mean over 25-30 s


@slow
@pytest.mark.parametrize("deg", [10.0, 20.0, -40.0, 40.0])
def test_table1_yaw_step(deg):
    """Overshoot, reaching the set point and holding it. Measured over 40 s (all nine Table 1 steps): overshoot
    3.7-8.7 % (10 deg: 8.4 %), set point first reached at 6.6-6.8 s, one-beat mean heading within 0.76-0.81 deg
    of it after 20 s. That last band is a slow wander, +-0.8 deg at ~0.08 Hz, present with no step too: the
    roll channel holding 0 deg limit-cycles at ~1.5 Hz (raw roll +-5 deg), which beats with the 3.1 Hz tail
    beat; with the roll loop open the heading holds within 0.03 deg. So a 0.5 deg settling band is never kept
    for good, and this test bounds what it can: 0.9 deg."""
    r = run_step_test("yaw", deg, duration=40)
    assert r.overshoot_pct <= 10.0
    assert r.reach_time_s is not None and r.reach_time_s <= 7.5
    assert _band_after(r, 20.0) <= 0.9


def _band_after(r, t0: float) -> float:
    """Largest |one-beat-mean response - set point| after t0 (units of the response)."""
    return float(np.max(np.abs(r.y_avg[r.t >= t0] - r.setpoint)))


@slow
def test_table2_roll_step():
    """20 deg alone from steady swimming at 0.2 m/s (needs ~11.8 mm of the roll ballast's 12 mm stroke).
    Measured: overshoot 1.4 %, 2 % band kept from 0.89 s, within 0.28 deg after 1 s."""
    r = run_step_test("roll", 20.0, duration=6)
    assert r.warmup["speed_mean_mps"] == pytest.approx(0.2, abs=0.001)
    assert r.overshoot_pct <= 3.0
    assert r.settling_time_s is not None and r.settling_time_s <= 1.2
    assert _band_after(r, 1.0) <= 0.4


@slow
@pytest.mark.parametrize("ideal,bound_deg", [(False, 1.7), (True, 2.4)])
def test_table2_pitch_step(ideal, bound_deg):
    """-15 deg alone from steady swimming at 0.2 m/s, rate-limited and ideal ballast (D17). The swimming fish
    pitches nose-up by itself (the beating tail's axial added-mass reaction, 3 mm above the CG) and the ballast
    holds ~10 mm against it; with the roll held at 0 deg the one-beat mean pitch keeps a ~0.9 deg wobble at
    ~1.5 Hz, the roll loop's limit cycle (raw roll +-5 deg): measured within 1.54 deg (rate-limited) and
    2.22 deg (ideal) of the set point after 3 s; the 2 % band is not kept."""
    r = run_step_test("pitch", -15.0, duration=8, ideal_ballast=ideal)
    assert r.ideal_ballast == ideal
    assert _band_after(r, 3.0) <= bound_deg


@slow
def test_table2_roll_and_pitch_together():
    """The paper's Table 2 step: roll 20 deg and pitch -15 deg at the same instant (rate-limited ballast), from
    steady swimming at 0.2 m/s. Measured: roll 1.5 % overshoot, 2 % band from 1.63 s; pitch 0.3 %, band
    from 4.69 s (the paper: 0.38 s and 0.37 s; docs/validation.md, "The paper's claims")."""
    r = run_tilt_step(20.0, -15.0, duration=6)
    assert (r.roll.setpoint, r.pitch.setpoint, r.speed_mps) == (20.0, -15.0, 0.2)
    assert np.array_equal(r.roll.record.position_ned, r.pitch.record.position_ned)  # one run
    assert r.roll.overshoot_pct <= 3.0 and r.pitch.overshoot_pct <= 3.0
    assert r.roll.settling_time_s is not None and r.roll.settling_time_s <= 2.0
    assert r.pitch.settling_time_s is not None and r.pitch.settling_time_s <= 5.2


@slow
@pytest.mark.parametrize("name", ["p1", "p2"])
def test_table3_paper_paths(name, paper_tracks):
    """Table 3 over the paper's durations (P1 60 s, P2 64 s) with our guidance: every axis <= 0.15 m, 3-D <= 0.2 m
    (docs/validation.md, "The paper's claims"); measured 3-D P1 0.059 m, P2 0.006 m."""
    r = paper_tracks[name]
    assert r.duration_s == {"p1": 60.0, "p2": 64.0}[name]
    assert r.guidance == "ours"
    assert np.all(r.rmse_m <= 0.15), r.rmse_m
    assert r.rmse_3d_m <= 0.2, r.rmse_3d_m


def _write_csv(path, t, xyz):
    lines = ["t,x,y,z"] + [f"{a:.4f},{x:.5f},{y:.5f},{z:.5f}" for a, (x, y, z) in zip(t, xyz)]
    path.write_text("\n".join(lines) + "\n")
    return path


def _circle(t, radius, speed, descent=0.0):
    w = speed / radius
    return np.c_[radius * np.sin(w * t), radius * (1 - np.cos(w * t)), descent * t]


EIGHT_LOST = pytest.mark.xfail(
    strict=True, reason="known limit: the default guidance (1 s look-ahead, yaw loop 1.6 rad/s, calibrated on paths "
    "at 0.3-0.4 m/s) loops at this eight's 0.2 m/s bends (3-D 0.87 m; the slower loop it replaced held it at 0.15 m "
    "but swam P1's centre line). A look-ahead distance instead of a time gave 0.49 m; speed-scheduled yaw gains "
    "are the likely fix (docs/decisions.md, 'Tracking guidance')")


@slow
@pytest.mark.parametrize("shape", ["circle_r2", "circle_r1", "circle_r3", "helix",
                                   pytest.param("eight", marks=EIGHT_LOST)])
def test_track_generality(tmp_path, shape):
    """User paths given as CSV: circles of three radii and speeds, a descending helix, a full figure-eight."""
    t = np.arange(0.0, 30.0 + 1e-9, 0.05)
    if shape == "circle_r2":  # R = 2 m at 0.2 m/s
        xyz = _circle(t, 2.0, 0.2)
    elif shape == "circle_r1":  # R = 1 m at 0.15 m/s (tighter turn)
        xyz = _circle(t, 1.0, 0.15)
    elif shape == "circle_r3":  # R = 3 m at 0.3 m/s
        xyz = _circle(t, 3.0, 0.3)
    elif shape == "helix":  # R = 1.5 m at 0.3 m/s, 0.03 m/s down (0.9 m in 30 s)
        xyz = _circle(t, 1.5, 0.3, descent=0.03)
    else:  # one full lemniscate-like eight (78.5 s), 5 m x 2.5 m, 0.2-0.28 m/s
        w, a = 0.08, 2.5
        t = np.arange(0.0, 2 * np.pi / w + 1e-9, 0.05)
        xyz = np.c_[a * np.sin(w * t), 0.5 * a * np.sin(2 * w * t), 0 * t]
    csv = _write_csv(tmp_path / f"{shape}.csv", t, xyz)
    r = run_track(str(csv))
    assert r.duration_s == pytest.approx(t[-1])
    assert r.rmse_3d_m < 0.3, r.rmse_m
    if shape != "eight":
        assert np.all(r.rmse_m <= 0.15), r.rmse_m


def test_run_track_guidance_is_checked():
    with pytest.raises(ValueError, match="guidance must be one of ours, paper; got 'pure'"):
        run_track("p2", duration=0.1, guidance="pure")
    with pytest.raises(ValueError, match="give guidance or config, not both"):
        run_track("p2", duration=0.1, guidance="paper", config=track_config())
