"""``robofish sweep``: plan -> run -> collect, and the map it draws."""

from __future__ import annotations

import csv

import pytest

from robofish_mj import cli, execution
from robofish_mj.commands import sweep


def test_plan_is_pure_grid():
    pts = sweep.plan(frequencies=[2.0, 3.0], amplitude_scales=[0.5, 1.0, 1.5])
    assert [(p.frequency, p.amplitude_scale) for p in pts][:3] == [(2.0, 0.5), (2.0, 1.0), (2.0, 1.5)]
    assert all(p.params.gait.frequency == p.frequency for p in pts)
    with pytest.raises(ValueError):
        sweep.plan(frequencies=[], amplitude_scales=[1.0])


def test_small_grid_speed_rises_with_amplitude():
    pts = sweep.plan(frequencies=[2.0, 2.857], amplitude_scales=[0.5, 1.0, 1.5])
    rows = sweep.collect(pts, execution.LocalBackend().run(sweep.jobs(pts), duration=2.0))
    assert len(rows) == 6 and all(r["error"] == "" for r in rows)
    for f in (2.0, 2.857):
        speeds = [r["surge_speed_mps"] for r in rows if r["frequency_Hz"] == f]
        assert speeds == sorted(speeds) and speeds[0] > 0
        assert all(r["cost_of_transport"] > 0 and 0 < r["strouhal"] < 2 for r in rows if r["frequency_Hz"] == f)


def test_cli_writes_and_refuses_overwrite(tmp_path, capsys):
    out = tmp_path / "s.csv"
    prefix = str(tmp_path / "map")
    argv = ["sweep", "--frequencies", "2.857", "--amplitudes", "0.5,1", "--duration", "1",
            "--csv", str(out), "--plot-prefix", prefix]
    assert cli.main(argv) == 0
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 2 and set(sweep.COLUMNS) == set(rows[0])
    for key, _ in sweep.METRICS:
        assert (tmp_path / f"map_{key}.png").stat().st_size > 1000
    capsys.readouterr()
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "exists" in err and "--force" in err and "\n" not in err
    assert cli.main(argv + ["--force"]) == 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]
