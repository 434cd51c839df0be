"""Shared pytest setup. Headless rendering: MUJOCO_GL must be set before anything imports mujoco."""

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


class _PaperTracks(dict):
    """``experiments.run_track(name)``, default guidance over the paper's durations (P1 60 s, P2 64 s), run on first use."""

    def __missing__(self, name):
        from robofish_mj import experiments

        self[name] = result = experiments.run_track(name)
        return result


@pytest.fixture(scope="session")
def paper_tracks():
    """The full-length P1 and P2 runs, simulated once per session and shared by the tests that read them
    (test_guidance.py, test_tasks.py, test_experiments.py): each run is deterministic, so a second run would only repeat it."""
    return _PaperTracks()


@pytest.fixture
def bent_fish():
    """make(seed, *, quat, spread, qvel_sd) -> (model, data, rng): the default fish at its keyframe, tilted to ``quat``, every
    joint moved by up to +-spread (rad or m) and every dof given N(0, qvel_sd) velocity, after mj_forward; rng goes on
    from the draws."""
    import mujoco
    import numpy as np

    from robofish_mj import model

    def make(seed: int, *, quat, spread: float, qvel_sd: float = 0.0):
        m = model.load()
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        rng = np.random.default_rng(seed)
        d.qpos[3:7] = quat
        d.qpos[7:] += rng.uniform(-spread, spread, m.nq - 7)
        mujoco.mj_normalizeQuat(m, d.qpos)
        d.qvel[:] = rng.normal(0, qvel_sd, m.nv)
        mujoco.mj_forward(m, d)
        return m, d, rng

    return make
