"""The closed loop on the MuJoCo carp: the autopilot wired to the fish (robofish_mj.closedloop)."""

from __future__ import annotations

import math

import numpy as np

from robofish_mj.closedloop import ClosedLoop


def test_reset_places_fish_in_ned():
    loop = ClosedLoop()
    loop.reset((1.0, 2.0, 3.0), yaw=math.radians(30), pitch=math.radians(-10), speed=0.3)
    st = loop.state
    np.testing.assert_allclose(st.position_ned(loop.data), [1, 2, 3], atol=1e-9)
    np.testing.assert_allclose(np.degrees(st.euler_ned(loop.data)), [0, -10, 30], atol=1e-6)
    np.testing.assert_allclose(st.velocity_body(loop.data)[:3], [0.3, 0, 0], atol=1e-9)


def test_a_continued_run_starts_where_the_last_one_ended():
    """Row 0 of a run on a loop that has run before is the state that run ended in: the same time, qpos
    and joint angles as its last row, and the read-outs (pose, velocities, tail tip, fin thrust) of that
    state with the hydrodynamics installed, as the first row from a reset is. (The other rows read the
    kinematics of the step's start, one step behind their qpos: the two are not compared.)"""
    loop = ClosedLoop()
    loop.reset(speed=0.2)
    loop.autopilot.hold(speed=0.2, yaw=0.0, pitch=0.0, roll=0.0)
    a = loop.run(0.5)
    st, d = loop.state, loop.data
    with loop.plant as fish:  # what the state reads now (mj_forward changes no state)
        fish.forward()
        now = (st.position_ned(d), st.velocity_body(d), st.tail_tip_ned(d), fish.hydro.last[6])
    b = loop.run(0.2)
    assert a.t.shape == (51,) and b.t[0] == a.t[-1]
    np.testing.assert_array_equal(b.qpos[0], a.qpos[-1])
    np.testing.assert_array_equal(b.joint_angles[0], a.joint_angles[-1])
    for got, want in zip((b.position_ned[0], b.velocity_body[0], b.tail_tip_ned[0], b.fin_thrust[0]), now):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    assert abs(b.fin_thrust[0]) > 1e-4  # swimming: the fin thrust is read, not a zero left from set-up
    assert a.summary()["mean_thrust_N"] > 0.0 and a.extra["compiled"]
