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
