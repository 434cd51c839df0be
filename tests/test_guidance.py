"""Path tracking with the default guidance on the paper's paths, held out of its calibration."""

from __future__ import annotations

import pytest

# The paper's Table 3 (3-D RMSE, m) and the targets: P1's lateral error 0.05 m (the paper's 0.013 m is
# out of reach of a fish whose joints stay within 35 deg), P2 0.10 m, every axis 0.15 m.
PAPER_P1_3D_M = 0.144
P1_LATERAL_TARGET_M = 0.05
P2_3D_TARGET_M = 0.10
AXIS_TARGET_M = 0.15
JOINT_LIMIT_DEG = 35.0


@pytest.fixture(scope="module")
def tracks(paper_tracks):
    """experiments.run_track(name) for P1 and P2 over the paper's durations (conftest.py: run once a session)."""
    return paper_tracks


@pytest.mark.slow
def test_p1_weave_is_followed(tracks):
    """P1's 0.2 Hz weave (+-0.18 m): swimming its centre line would give a lateral RMSE of 0.127 m;
    measured 0.047 m, 3-D 0.059 m (calibrated on our own paths, benchmarks/tracking_family.py)."""
    r = tracks["p1"]
    assert r.rmse_m[1] <= P1_LATERAL_TARGET_M
    assert r.rmse_3d_m <= PAPER_P1_3D_M
    assert max(r.rmse_m) <= AXIS_TARGET_M


@pytest.mark.slow
def test_p2_is_tracked(tracks):
    r = tracks["p2"]  # measured 0.006 m
    assert r.rmse_3d_m <= P2_3D_TARGET_M
    assert max(r.rmse_m) <= AXIS_TARGET_M


@pytest.mark.slow
@pytest.mark.parametrize("name", ["p1", "p2"])
def test_joints_stay_within_35_degrees(tracks, name):
    """Speed by frequency and the drive's joint limit (34 deg of reference, ~0.3 deg of servo overshoot)
    keep every tail joint within 35 deg over the whole path (measured: P1 34.2, P2 27.5)."""
    s = tracks[name].summary()
    assert s["max_abs_joint_deg"] <= JOINT_LIMIT_DEG
    assert s["limiter_active_fraction"] <= 0.01
