"""The robofish command line: JSON keys, readable output, one-line errors with exit code 2."""

import json
import subprocess
import sys

import pytest

from robofish_mj import cli

SWIM_KEYS = {
    "surge_speed_mps", "mean_speed_mps", "yaw_rate_dps", "mean_thrust_N", "peak_thrust_N", "strouhal",
    "tail_amplitude_m", "depth_change_m", "max_abs_pitch_deg", "max_abs_roll_deg", "final_position_m",
    "sim_time_s", "wall_time_s",
}


def test_swim_json(capsys):
    assert cli.main(["swim", "--duration", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert SWIM_KEYS <= set(out)
    assert out["sim_time_s"] == pytest.approx(3.0)
    assert out["surge_speed_mps"] > 0
    assert len(out["final_position_m"]) == 3


def test_swim_fixed_inflow_and_text(capsys):
    assert cli.main(["swim", "--duration", "2", "--inflow", "fixed", "--frequency", "2.0"]) == 0
    text = capsys.readouterr().out
    assert "inflow fixed" in text and "2 Hz" in text and "Strouhal number" in text


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["swim", "--duration", "-5"], "--duration must be in (0, 3600] s, got '-5'"),
        (["swim", "--frequency", "nan"], "--frequency must be in (0, 10] Hz, got 'nan'"),
        (["swim", "--frequency", "abc"], "--frequency must be a number"),
        (["swim", "--gait", "backflip"], "invalid choice: 'backflip'"),
        (["swim", "--inflow", "sideways"], "invalid choice: 'sideways'"),
        (["nosuchcommand"], "invalid choice"),
    ],
)
def test_bad_input_is_one_line_exit_2(argv, needle):
    proc = subprocess.run([sys.executable, "-m", "robofish_mj.cli", *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0]
    assert "Traceback" not in proc.stderr


def test_value_errors_from_the_library_become_one_line(capsys, monkeypatch):
    from robofish_mj import swim

    def boom(*a, **k):
        raise ValueError("fin.span must be in (0, 0.5] m, got -1")

    monkeypatch.setattr(swim, "simulate", boom)
    assert cli.main(["swim", "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == "robofish swim: error: fin.span must be in (0, 0.5] m, got -1"


def test_bench_realtime_reports_consistent_numbers():
    """robofish bench's P2 real-time entry (short run): best-of-N, set-up counted in separately, and the
    physics bound beside it. Structure and consistency only: speeds are measured in benchmarks/."""
    from robofish_mj import native
    from robofish_mj.commands import bench

    rt = bench.realtime(0.5, repeats=2)
    assert rt["sim_s"] == 0.5 and len(rt["factors"]) == 2
    assert rt["factor"] == max(rt["factors"]) > 0.0
    assert 0.0 < rt["factor_with_setup"] <= rt["factor"]
    assert rt["wall_s"] == pytest.approx(0.5 / rt["factor"])
    if native.available():
        assert rt["physics_factor"] > 0.0
        assert rt["overhead"] == pytest.approx(rt["physics_factor"] / rt["factor"] - 1.0)
