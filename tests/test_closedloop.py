"""Closed loop on the MuJoCo carp: Table 1-3 bounds (SPEC §3, D15-D17) and the step/track CLI.

Bounds asserted (issue 4): speed steps settle < 20 s with <= 10 % overshoot (beat-averaged u);
yaw steps settle < 22 s with <= 40 % overshoot (beat-averaged psi, band max(2 %, 0.5 deg));
roll 20 deg within 1.5 deg after 1 s; pitch -15 deg (rate-limited ballast, and the
ideal one, D17; within 2 deg after 3 s); P1/P2 every axis
RMSE <= 0.15 m over the paper's durations; user CSV paths (circles, a helix, a figure-eight) < 0.3 m 3-D.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from robofish_mj import cli
from robofish_mj.closedloop import ClosedLoop, run_step_test, run_track

slow = pytest.mark.slow


def test_reset_places_fish_in_ned():
    loop = ClosedLoop()
    loop.reset((1.0, 2.0, 3.0), yaw=math.radians(30), pitch=math.radians(-10), speed=0.3)
    st = loop.state
    np.testing.assert_allclose(st.position_ned(loop.data), [1, 2, 3], atol=1e-9)
    np.testing.assert_allclose(np.degrees(st.euler_ned(loop.data)), [0, -10, 30], atol=1e-6)
    np.testing.assert_allclose(st.velocity_body(loop.data)[:3], [0.3, 0, 0], atol=1e-9)


@slow
@pytest.mark.parametrize("v", [0.1, 0.2, 0.3, 0.4])
def test_table1_speed_step(v):
    r = run_step_test("speed", v, duration=30)
    assert r.settling_time_s is not None and r.settling_time_s < 20.0
    assert r.overshoot_pct <= 10.0
    assert abs(r.steady_state_error) < 0.01


@slow
@pytest.mark.parametrize("deg", [10.0, 20.0, -40.0, 40.0])
def test_table1_yaw_step(deg):
    r = run_step_test("yaw", deg, duration=40)
    assert r.settling_time_s is not None and r.settling_time_s < 22.0
    assert r.overshoot_pct <= 40.0


def _band_after(r, t0: float) -> float:
    """Largest |beat-averaged response - set point| after t0 (deg)."""
    return float(np.max(np.abs(r.y_avg[r.t >= t0] - r.setpoint)))


@slow
def test_table2_roll_step():
    """20 deg needs ~11.8 mm of the roll ballast's 12 mm stroke: reached within 1 s, then held within
    1.5 deg (the ballast at its stroke cannot take out the swimming fish's roll disturbance to 2 %)."""
    r = run_step_test("roll", 20.0, duration=6)
    assert _band_after(r, 1.0) <= 1.5


@slow
@pytest.mark.parametrize("ideal", [False, True])
def test_table2_pitch_step(ideal):
    """-15 deg reached within 3 s and held within 2 deg (measured 1.5; rate-limited and ideal ballast, D17). With added
    mass the beating tail's axial reaction, 3 mm above the CG, pitches the swimming fish nose-up: the
    ballast holds ~10 mm against it, and the 2 % band is not kept (docs/decisions.md)."""
    r = run_step_test("pitch", -15.0, duration=6, ideal_ballast=ideal)
    assert r.ideal_ballast == ideal
    assert _band_after(r, 3.0) <= 2.0


@slow
@pytest.mark.parametrize("name", ["p1", "p2"])
def test_table3_paper_paths(name):
    """Table 3 over the paper's durations (P1 60 s, P2 64 s): every axis <= 0.15 m, 3-D <= 0.2 m (SPEC §3)."""
    r = run_track(name)
    assert r.duration_s == {"p1": 60.0, "p2": 64.0}[name]
    assert np.all(r.rmse_m <= 0.15), r.rmse_m
    assert r.rmse_3d_m <= 0.2, r.rmse_3d_m


def _write_csv(path, t, xyz):
    lines = ["t,x,y,z"] + [f"{a:.4f},{x:.5f},{y:.5f},{z:.5f}" for a, (x, y, z) in zip(t, xyz)]
    path.write_text("\n".join(lines) + "\n")
    return path


def _circle(t, radius, speed, descent=0.0):
    w = speed / radius
    return np.c_[radius * np.sin(w * t), radius * (1 - np.cos(w * t)), descent * t]


@slow
@pytest.mark.parametrize("shape", ["circle_r2", "circle_r1", "circle_r3", "helix", "eight"])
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


# --- CLI -----------------------------------------------------------------------------

def test_cli_step_negative_pitch_json(capsys):
    assert cli.main(["step", "pitch", "-15", "--duration", "0.5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("setpoint", "overshoot_pct", "settling_time_s", "settling_band_pct", "steady_state_error",
                "sim_time_s", "wall_time_s"):
        assert key in out
    assert out["setpoint"] == -15.0


@pytest.mark.parametrize("argv", [["step", "pitch", "-60"], ["step", "speed", "0.5"], ["step", "yaw", "abc"],
                                  ["step", "speed", "-0.1"]])
def test_cli_step_bad_value(argv, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "error" in err


def test_cli_track_missing_and_malformed(tmp_path, capsys):
    assert cli.main(["track", str(tmp_path / "nope.csv")]) == 2
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y\n0,0,0\n1,1,1\n")
    assert cli.main(["track", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all("error" in e for e in err)


def test_cli_track_json(tmp_path, capsys):
    t = np.arange(0.0, 2.0 + 1e-9, 0.1)
    csv = _write_csv(tmp_path / "line.csv", t, np.c_[0.2 * t, 0 * t, 0 * t])
    assert cli.main(["track", str(csv), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("rmse_m", "rmse_3d_m", "mean_speed_mps", "duration_s", "sim_time_s", "wall_time_s"):
        assert key in out
    assert len(out["rmse_m"]) == 3
