"""The robofish command line: JSON keys, readable output, one-line errors with exit code 2."""

import io
import json
import subprocess
import sys
import time

import numpy as np
import pytest

from robofish_mj import cli
from robofish_mj.commands import _common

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
    from robofish_mj import openloop

    def boom(*a, **k):
        raise ValueError("fin.span must be in (0, 0.5] m, got -1")

    monkeypatch.setattr(openloop, "simulate", boom)
    assert cli.main(["swim", "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == "robofish swim: error: fin.span must be in (0, 0.5] m, got -1"


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_on_a_log_file_is_one_line_per_run(tmp_path):
    """Not a terminal: no carriage-return redraws, however many updates; one line when the run ends."""
    log = tmp_path / "log"
    with open(log, "w") as f:
        bar = _common.Progress(50.0, "swim forward", min_seconds=0.0, stream=f)
        for i in range(1, 51):  # 0.5 s of updates: a redrawing bar would write several times
            bar.update(float(i))
            time.sleep(0.01)
        bar.close()
        bar.close()  # once only
        short = _common.Progress(1.0, "short", stream=f)  # shorter than min_seconds: silent
        short.update(1.0)
        short.close()
    text = log.read_text()
    assert "\r" not in text
    assert text.splitlines() == [text.strip()] and text.startswith("swim forward: 100% in ")


def test_progress_on_a_terminal_draws_a_tqdm_bar():
    term = _Terminal()
    bar = _common.Progress(4.0, "track p1", min_seconds=0.0, stream=term)
    for done in (1.0, 2.0, 9.0):  # past the total is clipped
        bar.update(done)
    bar.close()
    text = term.getvalue()
    assert text.count("\r") >= 2 and text.endswith("\n")  # redrawn in place, the line ended once
    assert text.rstrip().rsplit("\r", 1)[-1].startswith("track p1: 100%|")
    quiet = _Terminal()
    bar = _common.Progress(4.0, "track p1", stream=quiet)  # min_seconds 2: too short to show
    bar.update(4.0)
    bar.close()
    assert quiet.getvalue() == ""


def test_cli_progress_with_stderr_to_a_file_is_one_line(tmp_path):
    """``robofish swim`` with stderr redirected to a file (progress shown from the first update):
    one line of progress, no redraws."""
    code = ("import sys; from robofish_mj.commands import _common; "
            "_common.Progress.__init__.__kwdefaults__['min_seconds'] = 0.0; "
            "from robofish_mj import cli; sys.exit(cli.main(['swim', '--duration', '1']))")
    err = tmp_path / "stderr.log"
    with open(err, "w") as f:
        proc = subprocess.run([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=f, text=True, timeout=300)
    assert proc.returncode == 0, err.read_text()
    text = err.read_text()
    assert "\r" not in text
    assert len(text.splitlines()) == 1 and text.startswith("swim ") and "100% in " in text, text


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
    assert rt["bare_factor"] > 0.0 and rt["x_bare"] == pytest.approx(rt["factor"] / rt["bare_factor"])


def test_bench_env_rate_compares_the_env_with_its_own_physics():
    """robofish bench's env entry: the recorded control rows reproduce the env's run (the physics it is
    compared with does the same work), and the ratios are env / physics per round. Structure only."""
    import copy

    import mujoco

    from robofish_mj import native, tasks
    from robofish_mj.commands import bench

    env = tasks.load("swim", {"random": 0}, {"time_limit": 0.2})
    try:
        data0, plan = bench.env_record(env, 20)
        d = copy.copy(data0)
        for row in plan:
            d.ctrl[:] = row
            mujoco.mj_step(env.physics.model.ptr, d)
        np.testing.assert_allclose(d.qpos, env.physics.data.ptr.qpos, atol=1e-9)
    finally:
        env.close()
    e = bench.env_rate("swim", 0.2, repeats=2)
    assert e["n_sub"] == 10 and e["env_steps_per_s"] > 0.0
    assert set(e["ratio"]) == ({"loop", "block", "turns"} if native.available() else {"loop"})
    assert all(v > 0.0 for v in e["ratio"].values())


def test_bench_batch_reports_its_rates_ratio_and_busy_cores():
    """robofish bench's batch entry, the callback's and bare MuJoCo's: the best-of-each speedup is the two rates'
    ratio, the two threads' CPU time over their wall time is at most two cores, and the ratios to bare are the
    rates'. Consistency only: speeds are measured in benchmarks/."""
    from robofish_mj.commands import bench

    b = bench.batch_scaling(nfish=4, nthread=2, nstep=200, repeats=3)
    assert (b["nfish"], b["threads"]) == (4, 2)
    assert b["speedup"] == pytest.approx(b["steps_per_s_n"] / b["steps_per_s_1"])
    assert 0.0 < b["cores_busy"] <= 2.0 * 1.05  # CPU time over wall time, two threads
    assert b["cpu_per_step"] > 0.0 and b["speedup_median"] > 0.0
    assert b["bare"]["speedup"] == pytest.approx(b["bare"]["steps_per_s_n"] / b["bare"]["steps_per_s_1"])
    assert 0.0 < b["bare"]["cores_busy"] <= 2.0 * 1.05
    assert b["x_bare_1"] == pytest.approx(b["steps_per_s_1"] / b["bare"]["steps_per_s_1"])
    assert b["x_bare_n"] == pytest.approx(b["steps_per_s_n"] / b["bare"]["steps_per_s_n"])


# --- step and track ---------------------------------------------------------------

def _write_csv(path, t, xyz):
    lines = ["t,x,y,z"] + [f"{a:.4f},{x:.5f},{y:.5f},{z:.5f}" for a, (x, y, z) in zip(t, xyz)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_cli_step_negative_pitch_json(capsys):
    assert cli.main(["step", "pitch", "-15", "--duration", "0.5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("setpoint", "overshoot_pct", "settling_time_s", "settling_band_pct", "steady_state_error",
                "sim_time_s", "wall_time_s"):
        assert key in out
    assert out["setpoint"] == -15.0


@pytest.mark.parametrize("argv", [["step", "pitch", "-60"], ["step", "speed", "0.5"], ["step", "yaw", "abc"],
                                  ["step", "speed", "-0.1"]])
def test_cli_step_bad_value(argv, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "error" in err


def test_cli_track_missing_and_malformed(tmp_path, capsys):
    assert cli.main(["track", str(tmp_path / "nope.csv")]) == 2
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y\n0,0,0\n1,1,1\n")
    assert cli.main(["track", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all("error" in e for e in err)


def test_cli_track_json(tmp_path, capsys):
    t = np.arange(0.0, 2.0 + 1e-9, 0.1)
    csv = _write_csv(tmp_path / "line.csv", t, np.c_[0.2 * t, 0 * t, 0 * t])
    assert cli.main(["track", str(csv), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("rmse_m", "rmse_3d_m", "mean_speed_mps", "duration_s", "sim_time_s", "wall_time_s"):
        assert key in out
    assert len(out["rmse_m"]) == 3


def test_cli_track_guidance_paper_differs_from_ours(capsys):
    """--guidance paper runs the paper's Eq. 23 as it is (AutopilotConfig()); 3 s of P2 already tell them apart:
    started on path(t), where v_ref = 4 |Delta| ~ 0, the fish slows and the pursued point swings its heading
    (measured 3-D RMSE 0.55 m against our guidance's 0.017 m)."""
    out = {}
    for g in ("ours", "paper"):
        assert cli.main(["track", "p2", "--duration", "3", "--guidance", g, "--json"]) == 0
        out[g] = json.loads(capsys.readouterr().out)
        assert out[g]["guidance"] == g
    assert out["paper"]["rmse_3d_m"] > 5 * out["ours"]["rmse_3d_m"], out
    assert out["ours"]["rmse_3d_m"] < 0.06


@pytest.mark.parametrize("argv,needle", [
    (["track", "p2", "--guidance", "pursuit"], "invalid choice: 'pursuit'"),
    (["step", "yaw", "10", "--initial-speed", "0.1"], "--initial-speed applies to speed steps only"),
    (["step", "speed", "0.2", "--initial-speed", "0.9"], "--initial-speed must be in [0, 0.45] m/s"),
])
def test_cli_track_step_options_bad_input(argv, needle, capsys):
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse's own errors (an invalid choice, a bad number) exit from parse_args
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err, err
