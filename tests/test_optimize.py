"""``robofish optimize``: CMA-ES beats its baseline inside every limit, and its best re-simulates."""

from __future__ import annotations

import json
import math
import shlex

import numpy as np
import pytest

from robofish_mj import cli, execution, kinematics
from robofish_mj.commands import optimize as opt
from robofish_mj.params import DEFAULT

LIMITS = {"--max-roll": 12.0, "--max-pitch": 12.0}


def _json(argv, capsys) -> dict:
    assert cli.main(argv) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def speed_run(tmp_path_factory):
    """16 candidate swims of 3 s, maximising speed under roll/pitch limits; run once for the module."""
    import contextlib
    import io

    plot = tmp_path_factory.mktemp("opt") / "opt.png"
    argv = ["optimize", "--objective", "speed", "--budget", "16", "--duration", "3", "--seed", "3",
            "--plot", str(plot), "--map", "3x2", "--json"] + [str(v) for kv in LIMITS.items() for v in kv]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli.main(argv) == 0
    return json.loads(out.getvalue()), plot


def _inside(c: dict) -> bool:
    lo_f, hi_f = opt.FREQUENCY_HZ
    lo_a, hi_a = opt.AMPLITUDE_DEG
    lo_d, hi_d = opt.PHASE_LAG_DEG
    lo_j, hi_j = opt.JOINT2_LEAD_DEG
    return (lo_f <= c["frequency_Hz"] <= hi_f and all(lo_a <= a <= hi_a for a in c["amplitudes_deg"])
            and lo_d <= c["phase_lag_deg"] <= hi_d and lo_j <= c["joint2_lead_deg"] <= hi_j)


def test_improves_on_baseline_within_every_constraint(speed_run):
    r, plot = speed_run
    best, base = r["best"], r["baseline"]
    assert r["evaluations"] == 16 and len(r["history"]) == 16 and r["objective"] == "speed"
    assert base["feasible"] and r["baseline_value"] == base["surge_speed_mps"]
    assert r["improved"] and best["value"] > r["baseline_value"] and best["evaluation"] >= 1
    assert best["value"] == max(h["value"] for h in r["history"] if h["feasible"])
    assert all(_inside(h) for h in r["history"]) and _inside(best)
    assert best["max_abs_roll_deg"] <= LIMITS["--max-roll"] and best["max_abs_pitch_deg"] <= LIMITS["--max-pitch"]
    assert r["resimulated"]["max_abs_roll_deg"] <= LIMITS["--max-roll"]
    assert r["resimulated"]["max_abs_pitch_deg"] <= LIMITS["--max-pitch"]
    # the measured joints follow the <= 35 deg commands within the servo's tracking error
    assert best["max_abs_joint_deg"] <= opt.AMPLITUDE_DEG[1] + 1.0
    for h in r["history"]:
        assert h["feasible"] == (h["violation"] == 0.0)
    assert plot.stat().st_size > 10_000
    # the map around the best: its gait scaled, every cell within the joint limit, the best at scale 1
    rows = r["map"]
    assert len(rows) == 6 and len({row["frequency_Hz"] for row in rows}) == 3
    assert max(row["amplitude_scale"] for row in rows) * max(best["amplitudes_deg"]) == pytest.approx(opt.AMPLITUDE_DEG[1])
    for row in rows:
        assert row["feasible"] == (row["max_abs_roll_deg"] <= LIMITS["--max-roll"] and row["max_abs_pitch_deg"] <= LIMITS["--max-pitch"])


def test_best_resimulates_through_swim_flags(speed_run, capsys):
    best = speed_run[0]["best"]
    argv = shlex.split(best["swim_command"])
    assert argv[0] == "robofish"
    swum = _json(argv[1:], capsys)
    assert swum["surge_speed_mps"] == pytest.approx(best["surge_speed_mps"], rel=0.02)
    assert speed_run[0]["resimulated"]["relative_difference"] < 0.02


def test_same_seed_same_search_other_seed_other_candidates():
    problem = opt.Problem(objective="head_steadiness", target_speed_mps=0.1)
    with execution.LocalBackend() as backend:
        runs = [opt.optimize(problem, budget=8, duration=1.0, seed=s, backend=backend) for s in (5, 5, 6)]
    cands = [[(h["frequency_Hz"], tuple(h["amplitudes_deg"]), h["phase_lag_deg"]) for h in r["history"]] for r in runs]
    assert cands[0] == cands[1] and cands[0] != cands[2]
    assert [h["value"] for h in runs[0]["history"]] == [h["value"] for h in runs[1]["history"]]


def test_fitness_ranks_every_infeasible_after_every_feasible():
    values, viol = [0.1, 0.3, 9.0, 0.2, 5.0], [0.0, 0.0, 0.5, 0.0, 0.1]
    for sense in ("maximize", "minimize"):
        f = opt.fitness(values, viol, sense)
        order = list(np.argsort(f))
        feasible = [i for i in order if viol[i] == 0.0]
        assert order[:3] == feasible and order[3:] == [4, 2]  # infeasible: smaller violation first
        assert [values[i] for i in feasible] == sorted([0.1, 0.3, 0.2], reverse=sense == "maximize")


def test_violation_measures_each_limit():
    p = opt.Problem(objective="cost_of_transport", target_speed_mps=0.2, max_roll_deg=10.0, max_pitch_deg=5.0)
    ok = {"cost_of_transport": 0.3, "surge_speed_mps": 0.25, "max_abs_roll_deg": 9.0, "max_abs_pitch_deg": 4.0}
    assert p.violation(ok) == 0.0
    assert p.violation(dict(ok, max_abs_roll_deg=12.0)) == pytest.approx(0.2)
    assert p.violation(dict(ok, max_abs_pitch_deg=6.0, surge_speed_mps=0.1)) == pytest.approx(0.2 + 0.5)
    assert p.violation(dict(ok, error="diverged")) == opt.LARGE_VIOLATION
    assert p.violation(dict(ok, cost_of_transport=math.nan)) == opt.LARGE_VIOLATION


def test_design_variables_stay_inside_the_link_fit_bounds():
    p = opt.Problem(design=True)
    rng = np.random.default_rng(0)
    wave = kinematics.CARP_WAVE
    for u in rng.uniform(-0.5, 1.5, (200, p.dim)):  # outside the cube too: decode clips
        c = p.decode(u)
        lengths = np.array(c.link_lengths_m)
        assert lengths[0] == wave.x_start and lengths.sum() == pytest.approx(wave.body_length, rel=1e-12)
        assert lengths[1:].min() >= opt.LINK_MIN_FRACTION * wave.tail_length * (1 - 1e-12)
        assert _inside(c.as_dict())
    base = p.baseline()
    assert base.link_lengths_m == DEFAULT.geometry.link_lengths
    back = p.decode(p.encode(base))
    assert back.frequency_Hz == pytest.approx(base.frequency_Hz) and back.phase_lag_deg == pytest.approx(base.phase_lag_deg)
    assert back.joint2_lead_deg == pytest.approx(base.joint2_lead_deg) == DEFAULT.gait.joint2_lead_deg
    assert np.allclose(back.amplitudes_deg, base.amplitudes_deg) and np.allclose(back.link_lengths_m, base.link_lengths_m)
    assert "--link-lengths" in p.decode(np.full(p.dim, 0.3)).swim_command(2.0)


@pytest.mark.parametrize("argv, message", [
    (["--objective", "cost_of_transport"], "needs --target-speed"),
    (["--map", "4x3"], "--map draws on the --plot figure"),
    (["--map", "4by3", "--plot", "x.png"], "--map must be NFxNA"),
    (["--budget", "2"], "--budget must be an integer in [4"),
    (["--popsize", "40", "--budget", "8"], "exceeds --budget"),
])
def test_bad_input_is_one_line_exit_2(argv, message, capsys):
    try:
        code = cli.main(["optimize", "--duration", "1", *argv])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_design_run_keeps_the_body_and_resimulates(capsys):
    r = _json(["optimize", "--design", "--budget", "4", "--duration", "1.5", "--seed", "1", "--max-roll", "30",
               "--max-pitch", "30", "--json"], capsys)
    assert r["design"] and r["evaluations"] == 4 and r["best"] is not None
    wave = kinematics.CARP_WAVE
    for h in r["history"]:
        assert h["link_lengths_m"][0] == wave.x_start and sum(h["link_lengths_m"]) == pytest.approx(wave.body_length)
    best = r["best"]
    swum = _json(shlex.split(best["swim_command"])[1:], capsys)
    assert swum["surge_speed_mps"] == pytest.approx(best["surge_speed_mps"], rel=0.02)


@pytest.mark.parametrize("argv, message", [
    (["--amplitudes", "5,10"], "--amplitudes needs 3 comma-separated values"),
    (["--amplitudes", "5,10,50"], "--amplitudes must be in [0, 45] deg"),
    (["--phase-lag", "nan"], "--phase-lag must be in [-180, 180] deg"),
    (["--link-lengths", "0.04,0.04,0.04,0.04"], "--link-lengths needs 5 comma-separated values"),
])
def test_swim_gait_flags_reject_bad_input(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["swim", "--duration", "0.1", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
