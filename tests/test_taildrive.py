"""The tail drive in phase (robofish_mj.taildrive): the time-based gaits, the speed split, phase continuity."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robofish_mj import gait, kinematics, taildrive
from robofish_mj.params import DEFAULT

TORQUE = DEFAULT.replace(servo__drive="torque")


def _time_based(params, pattern, t, a, b):
    """The controls from gait's time-based references, written out independently of taildrive."""
    g, sv = params.gait, params.servo
    zeros = np.zeros(t.shape + (3,))
    if sv.drive == "torque":
        return np.hstack([zeros, gait.torque_commands(t, g, amplitude_scale=a, bias_torque=sv.spring_stiffness * b)])
    if pattern == "wave":
        ref, rate = kinematics.wave_servo_references(t, frequency=g.frequency, amplitude_scale=a * g.wave_amplitude_scale,
                                                     bias=b, ramp_time=g.ramp_time)
    else:
        ref, rate = gait.servo_references(t, g, amplitude_scale=a, bias=b)
    return np.hstack([ref + sv.kd / sv.kp * rate, zeros])


@pytest.mark.parametrize("params,pattern", [(DEFAULT, "forward"), (DEFAULT, "wave"), (TORQUE, "forward")])
def test_phase_drive_at_constant_frequency_is_the_time_based_gait(params, pattern):
    """At phi = 2 pi f t the Fourier drive is gait.servo_references / the fitted wave / the raw torques
    (ramp included), and the scalar core equals the array form."""
    drive = taildrive.tail_drive(params, pattern)
    t = np.linspace(0.0, 1.5, 1501)  # the ramp (0.5 s) and a whole beat after it
    w = 2.0 * math.pi * params.gait.frequency
    out = np.zeros(taildrive.NACT)
    for a, b in ((1.0, 0.0), (0.6, -0.25), (1.7, 0.1)):
        want = _time_based(params, pattern, t, a, b)
        got = drive.controls(w * t, w, t, a, b)
        assert np.abs(want).max() > 0.02  # not all zeros (rad or N m)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        for k in range(0, t.size, 37):
            s, ds = taildrive.ramp_core(t[k], drive.ramp_time)
            taildrive.drive_controls_core(w * t[k], w, s, ds, *drive.core_args, a, b, out, np.empty(out.size))
            np.testing.assert_allclose(out, got[k], rtol=0, atol=1e-14)


def test_ramp_core_is_gait_ramp():
    t = np.linspace(-0.1, 0.7, 81)
    s, ds = gait.ramp(t, 0.5)
    got = np.array([taildrive.ramp_core(x, 0.5) for x in t])
    np.testing.assert_allclose(got[:, 0], s, atol=1e-15)
    np.testing.assert_allclose(got[:, 1], ds, atol=1e-14)
    assert taildrive.ramp_core(0.2, 0.0) == (1.0, 0.0)


def test_split_keeps_the_product_the_range_and_the_joint_limit():
    drive = taildrive.tail_drive(DEFAULT, "forward")
    f_ref, (lo, hi) = drive.frequency_Hz, drive.frequency_range_Hz
    theta, limit = drive.theta_max_rad, drive.joint_limit_rad
    assert theta == pytest.approx(math.radians(max(DEFAULT.gait.amplitudes_deg)), rel=1e-4)
    for u in np.linspace(0.0, 2.5, 26):
        for b in np.radians([0.0, 5.0, -10.0, 15.0, 20.0]):
            f, a = drive.split(u, b)
            assert lo <= f <= hi
            assert a * theta + abs(b) <= limit + 1e-12  # the joint limit holds
            a_cap = min(1.0, (limit - abs(b)) / theta)
            if u * f_ref / a_cap <= hi:  # inside the range: the product is kept
                assert f * a == pytest.approx(u * f_ref, rel=1e-12)
    assert drive.split(1.0, 0.0) == pytest.approx((f_ref, 1.0))  # drive 1 = the calibrated gait
    assert drive.split(2.0, 0.0) == pytest.approx((2.0 * f_ref, 1.0))  # frequency first
    f, a = drive.split(0.3, 0.0)
    assert f == lo and a == pytest.approx(0.3 * f_ref / lo)  # below the range: amplitude
    f, a = drive.split(1.0, math.radians(20.0))  # a hard turn: less amplitude, more frequency, same product
    assert a < 1.0 and f > f_ref and f * a == pytest.approx(f_ref)


def test_split_refuses_bad_input():
    with pytest.raises(ValueError, match="drive"):
        taildrive.split_drive(-0.1, 0.0, DEFAULT)
    with pytest.raises(ValueError, match="bias"):
        taildrive.split_drive(1.0, 2.0, DEFAULT)
    with pytest.raises(ValueError, match="frequency_range_Hz"):
        DEFAULT.replace(gait__frequency_range_Hz=(5.0, 2.0))


def _ctrl_log(loop, duration):
    """The per-step loop by hand: the servo controls written before each step (n, 3), the commands (n, 4)
    and the drive (frequency Hz, amplitude scale) they were split into (n, 2)."""
    rows, cmds, drive = [], [], []
    with loop.plant:
        for _ in range(int(round(duration / loop.model.opt.timestep))):
            cmd = loop.step_control()
            rows.append(np.array(loop.data.ctrl[loop._servo_ids]))
            cmds.append(cmd.as_tuple())
            drive.append(loop.drive.split(cmd.speed_drive, cmd.turn_bias_rad))
            loop.plant.step()
    return np.array(rows), {"command": np.array(cmds), "drive": np.array(drive)}


def test_frequency_changes_are_phase_continuous():
    """A speed step 0.1 -> 0.4 m/s moves the tail-beat frequency from 1.8 to > 3.2 Hz in 6 s, yet no servo
    reference moves more in one step than the fastest beat's motion in one step: the phase is integrated.
    (A time-based gait switching frequency would jump by up to the whole amplitude, 0.44 rad.)"""
    from robofish_mj import closedloop

    loop = closedloop.ClosedLoop(DEFAULT.replace(gait__ramp_time=0.0))
    loop.reset(speed=0.1)
    loop.autopilot.hold(speed=0.4, yaw=None, pitch=0.0, roll=0.0)  # yaw open loop: the bias stays 0
    ctrl, rec = _ctrl_log(loop, 6.0)
    assert np.all(rec["command"][:, 1] == 0.0)
    f = rec["drive"][:, 0]
    assert f.min() < 2.5 and f.max() > 3.2  # the frequency did move
    dt = loop.model.opt.timestep
    sv = DEFAULT.servo
    w_max = 2.0 * math.pi * f.max()
    theta = np.radians(DEFAULT.gait.amplitudes_deg)
    bound = theta * w_max * dt * (1.0 + w_max * sv.kd / sv.kp)  # |d ctrl| per step at the fastest beat
    jumps = np.abs(np.diff(ctrl, axis=0)).max(axis=0)
    assert np.all(jumps <= 1.2 * bound), (jumps, bound)
    assert np.all(jumps >= 0.3 * bound * f.min() / f.max())  # and it is not frozen


def test_servos_track_the_top_of_the_frequency_range():
    """At f_max (8 Hz) the servos still follow the references: joint amplitudes within 5 % of them."""
    from robofish_mj import openloop

    hi = DEFAULT.gait.frequency_range_Hz[1]
    tr = openloop.simulate(DEFAULT.replace(gait__frequency=hi), gait="forward", duration=4.0)
    m = tr.t > 2.0
    amp = 0.5 * (tr.joint_angles[m, :3].max(axis=0) - tr.joint_angles[m, :3].min(axis=0))
    np.testing.assert_allclose(np.degrees(amp), DEFAULT.gait.amplitudes_deg, rtol=0.05)
