"""robofish_mj.trajectory: sample selection on a record (no mujoco)."""

from __future__ import annotations

import numpy as np

from robofish_mj.trajectory import Trajectory


def _traj(t):
    n = len(t)
    return Trajectory(t=np.asarray(t, dtype=float), position_ned=np.arange(3 * n, dtype=float).reshape(n, 3),
                      euler_ned=np.zeros((n, 3)), velocity_body=np.zeros((n, 6)), joint_angles=np.zeros((n, 4)),
                      fin_thrust=np.arange(n, dtype=float), tail_tip_ned=np.zeros((n, 3)), frequency=2.0,
                      qpos=np.arange(2 * n, dtype=float).reshape(n, 2),
                      extra={"drive": np.ones((n, 2)), "obs": {"a": np.arange(n)}, "scalar": 0.5})


def test_nearest_picks_the_closer_sample_and_the_earlier_on_a_tie():
    tr = _traj([0.0, 0.01, 0.02, 0.04])
    np.testing.assert_array_equal(tr.nearest([-1.0, 0.0, 0.004, 0.005, 0.006, 0.03, 0.031, 9.0]),
                                  [0, 0, 0, 0, 1, 2, 3, 3])
    np.testing.assert_array_equal(_traj([0.5]).nearest([0.0, 3.0]), [0, 0])


def test_select_takes_the_samples_everywhere_they_are_recorded():
    tr = _traj([0.0, 0.1, 0.2, 0.3])
    s = tr.select(np.array([False, True, False, True]))
    np.testing.assert_array_equal(s.t, [0.1, 0.3])
    np.testing.assert_array_equal(s.qpos, tr.qpos[[1, 3]])
    np.testing.assert_array_equal(s.fin_thrust, [1.0, 3.0])
    assert s.extra["drive"].shape == (2, 2) and list(s.extra["obs"]["a"]) == [1, 3]
    assert s.extra["scalar"] == 0.5 and s.frequency == 2.0
