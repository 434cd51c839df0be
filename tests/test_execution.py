"""Execution backends: local threads and Ray tasks give the same swims; the registry plugs in more."""

from __future__ import annotations

import sys

import pytest

from robofish_mj import cli, execution
from robofish_mj.commands import sweep
from robofish_mj.params import DEFAULT

GRID = ["--frequencies", "2,3", "--amplitudes", "0.5,1", "--duration", "1", "--no-plot"]


@pytest.fixture(scope="module")
def local_ray():
    """One fresh local Ray for the module (starting Ray is slow on a small machine), shut down after."""
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        pytest.skip("a Ray session is already running in this process")
    kw = dict(address="local", num_cpus=2, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    try:
        ray.init(**kw)
    except Exception:  # Ray's start-up can time out on an oversubscribed machine: one more try
        ray.shutdown()
        ray.init(**kw)
    yield ray
    ray.shutdown()


def _sweep_csv(tmp_path, backend: str, capsys) -> bytes:
    out = tmp_path / f"{backend}.csv"
    assert cli.main(["sweep", *GRID, "--csv", str(out), "--backend", backend]) == 0
    capsys.readouterr()
    return out.read_bytes()


def test_sweep_ray_equals_local_exactly(tmp_path, capsys, local_ray):
    ray_rows = _sweep_csv(tmp_path, "ray", capsys)
    assert local_ray.is_initialized()  # the backend joined the test's Ray and left it running
    assert ray_rows == _sweep_csv(tmp_path, "local", capsys)
    assert ray_rows.count(b"\n") == 5  # header + 2 x 2 points


def test_ray_chunks_and_failures_match_local(local_ray):
    # one fish per task, and a fish whose params cannot be built: same dicts as one local batch
    jobs = sweep.jobs(sweep.plan(frequencies=[2.5], amplitude_scales=[0.8, 1.2]))
    jobs.insert(1, execution.Job(DEFAULT.replace(masses__cg_below_cb=0.015)))
    local = execution.LocalBackend().run(jobs, duration=0.6)
    with execution.RayBackend(chunk=1) as backend:
        assert backend.workers == 2
        remote = backend.run(jobs, duration=0.6)
    assert local_ray.is_initialized()
    assert "cg_below_cb" in local[1]["error"] and remote[1]["error"] == local[1]["error"]
    for a, b in zip(local, remote):
        a.pop("wall_time_s", None), b.pop("wall_time_s", None)
        assert a.keys() == b.keys()
        assert all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a)  # equal, or both NaN
    assert local[0]["error"] is None and local[0]["surge_speed_mps"] > 0


def test_missing_ray_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError, as without the extra
    for argv in (["sweep", *GRID, "--csv", str(tmp_path / "s.csv"), "--backend", "ray"],
                 ["optimize", "--budget", "4", "--duration", "1", "--backend", "ray"]):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert "pip install 'robofish-mj[cluster]'" in err and "\n" not in err
    assert not (tmp_path / "s.csv").exists()


def test_threads_only_for_local(tmp_path, capsys):
    assert cli.main(["sweep", *GRID, "--csv", str(tmp_path / "s.csv"), "--backend", "ray", "--threads", "2"]) == 2
    assert "--threads applies to --backend local" in capsys.readouterr().err


def test_registered_backend_is_a_cli_choice(tmp_path, capsys):
    calls = []

    class Counting(execution.LocalBackend):
        name = "counting"

        def run(self, jobs, **kw):
            calls.append(len(jobs))
            return super().run(jobs, **kw)

    execution.register("counting", Counting)
    try:
        out = tmp_path / "c.csv"
        assert cli.main(["sweep", *GRID[:4], "--duration", "0.5", "--no-plot", "--csv", str(out), "--backend", "counting"]) == 0
        assert calls == [4] and out.read_text().count("\n") == 5
    finally:
        del execution.BACKENDS["counting"]
    with pytest.raises(ValueError, match="backend must be one of local, ray"):
        execution.create("counting")
    with pytest.raises(ValueError, match="identifier"):
        execution.register("no such", Counting)
