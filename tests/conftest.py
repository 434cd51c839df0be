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
