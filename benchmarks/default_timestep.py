"""Which time step can be the default: accuracy and cost of the closed loop per dt, against 0.25 ms.

For each integrator (implicitfast, implicit) and each time step (default 1, 2, 2.5, 5 ms: whole
divisors of the autopilot's T_s = 0.01 s, which the compiled closed loop and the dm-control tasks'
0.01 s control step need), against the same integrator at ``--ref-ms`` (0.25 ms):

* forward swim: open-loop forward gait from rest, 20 s through ``openloop.simulate``; surge speed and
  head yaw amplitude (Trajectory.summary: second half, whole tail beats);
* P2: ``experiments.run_track("p2")``, the paper's path, whole (64 s); 3-D RMSE;
* Table 1: ``experiments.run_step_test`` at Table 1's set points (speed 0.1, 0.2, 0.3, 0.4 m/s;
  yaw -40 .. 40 deg by 10), 40 s each, as ``robofish reproduce`` runs them; settling times.

The criterion is 2 % of the 0.25 ms value (``--tol``) for the speed, the RMSE and every settling
time. Every closed-loop run records every 10 ms (record_every = T_s / dt), so all steps see the
same samples.

Then the cost, measured alternately in this process (``--repeats`` rounds, best of each, and the median
of the rounds' own ratios): wall
time per simulated second of P2's closed loop (20 s, compiled loop, set-up excluded) at every
step, and of bare MuJoCo stepping the default fish at implicitfast, 1 ms, no callback (the open-loop
forward controls through ``mujoco.rollout``, one thread).

Steps beyond ``params.MAX_TIMESTEP`` and FishParams' actuator-gain bounds are run by lifting those
checks in this process only (:func:`unlocked`; the package keeps refusing them).

    .venv/bin/python benchmarks/default_timestep.py [--dts-ms 1,2,2.5,5] [--integrators implicitfast,implicit]
        [--hull-forces callback,mujoco] [--save FILE.json] [--json] [--skip-table1] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from contextlib import contextmanager
from datetime import datetime, timezone

from robofish_mj import experiments, openloop, params as fishparams
from robofish_mj.commands.bench import _rollout_rate, _rollout_setup, machine
from robofish_mj.params import DEFAULT, FishParams

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from timestep_limits import (add_output_args, git_head, output_path, parse_dts_ms,  # noqa: E402
                             parse_integrators, write_output)

INTEGRATORS = ("implicitfast", "implicit")
TABLE1_SPEEDS = (0.1, 0.2, 0.3, 0.4)  # m/s, each from the set point before it (experiments.TABLE1_SPEED_CHAIN)
TABLE1_YAWS = (-40, -30, -20, -10, 0, 10, 20, 30, 40)  # deg, from rest at 0.2 m/s
STEP_S = 40.0  # s after each step, as the full reproduce
SWIM_S = 20.0  # s, open-loop forward swim
TIMING_S = 20.0  # s, P2's closed loop per timed run
SAMPLE_S = 0.01  # s, closed-loop record interval = the autopilot's T_s


@contextmanager
def unlocked():
    """Let FishParams take any step (MAX_TIMESTEP raised to 50 ms, actuator-gain bounds off) in the block.

    This process only; the closed-loop functions rebuild FishParams (``params.replace``), so the
    checks are lifted for the whole run rather than set past once on a frozen instance.
    """
    saved_max = dict(fishparams.MAX_TIMESTEP)
    saved_check = FishParams._check_actuator_stability
    for k in fishparams.MAX_TIMESTEP:
        fishparams.MAX_TIMESTEP[k] = 0.05
    FishParams._check_actuator_stability = lambda self: None
    try:
        yield
    finally:
        fishparams.MAX_TIMESTEP.update(saved_max)
        FishParams._check_actuator_stability = saved_check


def at(integrator: str, dt_ms: float, hull: str = DEFAULT.fluid.hull_forces) -> FishParams:
    """The default fish with ``integrator``, a ``dt_ms`` (ms) step and the hull's fluid forces from ``hull``
    (``fluid.hull_forces``: "callback" or "mujoco"); call inside :func:`unlocked`."""
    return DEFAULT.replace(integrator=integrator, timestep=1e-3 * dt_ms, fluid__hull_forces=hull)


def steps_per(interval_s: float, dt_ms: float) -> int:
    """Physics steps per ``interval_s``; refuses a step that does not divide it."""
    n = int(round(interval_s / (1e-3 * dt_ms)))
    if abs(n * 1e-3 * dt_ms - interval_s) > 1e-12:
        raise ValueError(f"dt = {dt_ms:g} ms does not divide {interval_s:g} s")
    return n


def accuracy(integrator: str, dt_ms: float, table1: bool, hull: str = DEFAULT.fluid.hull_forces) -> dict:
    """Forward swim, P2 and (``table1``) Table 1 settling times at one integrator, step and hull-force source."""
    p = at(integrator, dt_ms, hull)
    rec = steps_per(SAMPLE_S, dt_ms)
    t0 = time.perf_counter()
    run = openloop.simulate_batch(p, gaits="forward", duration=SWIM_S, nthread=1, record_every=max(1, rec // 2),
                         errors="record")[0]
    out = {"forward": {"error": run.error, "surge_speed_mps": float(run.summary.get("surge_speed_mps", math.nan)),
                       "head_yaw_amplitude_deg": float(run.summary.get("head_yaw_amplitude_deg", math.nan))}}
    tr = experiments.run_track("p2", params=p, record_every=rec)
    out["p2"] = {"rmse_3d_m": float(tr.rmse_3d_m), "rmse_m": [float(v) for v in tr.rmse_m],
                 "max_abs_joint_deg": float(tr.physics.get("max_abs_joint_deg", math.nan))}
    if table1:
        rows = []
        for ch, values in (("speed", TABLE1_SPEEDS), ("yaw", TABLE1_YAWS)):
            for v in values:
                r = experiments.run_step_test(ch, float(v), duration=STEP_S, params=p, record_every=rec)
                rows.append({"channel": ch, "setpoint": float(v), "settling_time_s": r.settling_time_s,
                             "overshoot_pct": r.overshoot_pct})
        out["table1"] = rows
    out["wall_s"] = time.perf_counter() - t0
    return out


def rel(value, ref) -> float:
    """value / ref - 1 (nan when either is missing or not finite)."""
    if value is None or ref is None or not (math.isfinite(value) and math.isfinite(ref)) or ref == 0.0:
        return math.nan
    return value / ref - 1.0


def grade(row: dict, ref: dict, tol: float) -> dict:
    """Relative differences of ``row`` to ``ref`` and whether all lie within ``tol``.

    Settling times: ``settling`` holds value / ref - 1 per step (nan where either never settled
    inside the run), ``settling_worst`` the largest |difference| over the steps that settled at
    both, ``settling_one_only`` how many settled at one of the two only (a failure: the step moved
    the response across the band's edge). ``overshoot_pp_worst`` (information): the largest
    overshoot difference in percentage points of the step.
    """
    g = {"speed": rel(row["forward"]["surge_speed_mps"], ref["forward"]["surge_speed_mps"]),
         "p2_rmse": rel(row["p2"]["rmse_3d_m"], ref["p2"]["rmse_3d_m"])}
    ok = [abs(g["speed"]) <= tol, abs(g["p2_rmse"]) <= tol]
    if "table1" in row and "table1" in ref:
        pairs = list(zip(row["table1"], ref["table1"]))
        g["settling"] = [rel(a["settling_time_s"], b["settling_time_s"]) for a, b in pairs]
        both = [x for x in g["settling"] if math.isfinite(x)]
        g["settling_worst"] = max((abs(x) for x in both), default=0.0)
        g["settling_one_only"] = sum((a["settling_time_s"] is None) != (b["settling_time_s"] is None)
                                     for a, b in pairs)
        g["overshoot_pp_worst"] = max((abs(a["overshoot_pct"] - b["overshoot_pct"]) for a, b in pairs
                                       if a["overshoot_pct"] is not None and b["overshoot_pct"] is not None),
                                      default=0.0)
        ok += [g["settling_worst"] <= tol, g["settling_one_only"] == 0]
    g["passes"] = bool(all(ok))
    return g


def bare_stepper(nstep: int):
    """A function timing one run of bare MuJoCo, returning simulated s per wall s: the default fish at implicitfast, 1 ms, no callback, one thread."""
    p = DEFAULT.replace(integrator="implicitfast", timestep=0.001)
    m, _, state, ctrl = _rollout_setup(p, nstep=nstep)
    return lambda: _rollout_rate(m, state, ctrl, repeats=1) * p.timestep


def timing(integrator: str, dts_ms: list, repeats: int, hull: str = DEFAULT.fluid.hull_forces) -> dict:
    """Best simulated-s-per-wall-s of P2's closed loop at each step and of bare MuJoCo, alternated; also each
    round's ratio (bare and the closed loop measured next to each other), whose median is the steadier figure
    when the machine's speed drifts between rounds."""
    bare = bare_stepper(int(round(TIMING_S / 0.001)))
    plist = {dt: at(integrator, dt, hull) for dt in dts_ms}
    experiments.run_track("p2", params=plist[dts_ms[0]], duration=1.0)  # load the compiled loop first
    rounds = []  # per round: bare, then each step's rate
    for _ in range(repeats):
        r = {"bare": bare()}
        for dt in dts_ms:
            tr = experiments.run_track("p2", params=plist[dt], duration=TIMING_S,
                                      record_every=steps_per(SAMPLE_S, dt))
            r[dt] = TIMING_S / tr.wall_time_s
        rounds.append(r)
    best = {k: max(r[k] for r in rounds) for k in rounds[0]}
    return {"bare_sim_s_per_wall_s": best["bare"],
            "p2_sim_s_per_wall_s": {dt: best[dt] for dt in dts_ms},
            "ratio_to_bare": {dt: best[dt] / best["bare"] for dt in dts_ms},
            "ratio_to_bare_rounds": {dt: [r[dt] / r["bare"] for r in rounds] for dt in dts_ms}}


def fmt(out: dict) -> str:
    """Markdown table: one row per integrator and step."""
    lines = ["| integrator | dt (ms) | forward speed (m/s), diff | P2 RMSE (m), diff | Table 1: settling worst diff, settled at one dt only; overshoot worst diff "
             "| within 2 % | P2 sim s / wall s | x bare MuJoCo |",
             "|---|---|---|---|---|---|---|---|"]
    for integ, res in out["integrators"].items():
        ref_ms = out["ref_ms"]
        tim = res.get("timing", {})
        for dt in [ref_ms] + out["dts_ms"]:
            if str(dt) not in res["runs"]:
                continue
            r = res["runs"][str(dt)]
            g = res["grades"].get(str(dt))
            is_ref = g is None

            def d(x):
                return "ref" if is_ref else f"{100 * x:+.2f} %"

            st = "ref" if is_ref else (f"{100 * g['settling_worst']:.1f} %, {g['settling_one_only']}; "
                                       f"{g['overshoot_pp_worst']:.2f} pp" if "settling_worst" in g else "-")
            ok = "ref" if is_ref else ("yes" if g["passes"] else "**no**")
            rate = tim.get("p2_sim_s_per_wall_s", {}).get(str(dt))
            ratio = tim.get("ratio_to_bare", {}).get(str(dt))
            lines.append(
                f"| {integ} | {dt:g} | {r['forward']['surge_speed_mps']:.4f}, {d(g['speed'] if g else 0)} | "
                f"{r['p2']['rmse_3d_m']:.4f}, {d(g['p2_rmse'] if g else 0)} | {st} | {ok} | "
                f"{'-' if rate is None else f'{rate:.1f}'} | {'-' if ratio is None else f'{ratio:.2f}'} |")
    return "\n".join(lines)


def load(paths: list, tol: float) -> dict:
    """Saved results merged (the first file's header; each integrator's runs and timing from any
    file that has them), graded again against each integrator's reference."""
    out = None
    for path in paths:
        with open(path) as fh:
            part = json.load(fh)
        if out is None:
            out = {**part, "integrators": {}, "sources": []}
        out["sources"].append({"file": str(path), "date_utc": part["date_utc"],
                               "load_average": [part["load_average_start"], part.get("load_average_end")]})
        for integ, res in part["integrators"].items():
            dst = out["integrators"].setdefault(integ, {"runs": {}, "grades": {}})
            dst["runs"].update(res.get("runs", {}))
            if "timing" in res:
                dst["timing"] = res["timing"]
    out["tol"] = tol
    ref = str(out["ref_ms"])
    for res in out["integrators"].values():
        res["grades"] = {dt: grade(r, res["runs"][ref], tol) for dt, r in res["runs"].items()
                         if dt != ref and ref in res["runs"]}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--integrators", default=",".join(INTEGRATORS), help="comma-separated")
    ap.add_argument("--hull-forces", default=DEFAULT.fluid.hull_forces,
                    help="comma-separated fluid.hull_forces sources: callback (default), mujoco")
    ap.add_argument("--dts-ms", default="1,2,2.5,5", help="steps (ms) to compare, each dividing 10 ms")
    ap.add_argument("--ref-ms", type=float, default=0.25, help="reference step (ms)")
    ap.add_argument("--tol", type=float, default=0.02, help="relative tolerance against the reference")
    ap.add_argument("--repeats", type=int, default=5, help="timing rounds (best of each)")
    ap.add_argument("--skip-table1", action="store_true", help="forward swim and P2 only")
    ap.add_argument("--skip-timing", action="store_true", help="accuracy only")
    ap.add_argument("--skip-accuracy", action="store_true", help="timing only")
    ap.add_argument("--load", metavar="FILE.json", nargs="+",
                    help="run nothing: merge saved results (runs and timing per integrator), regrade, print")
    add_output_args(ap)
    a = ap.parse_args()
    save = output_path(ap, a)
    integrators = parse_integrators(ap, a.integrators, INTEGRATORS)
    hulls = [h.strip() for h in a.hull_forces.split(",")]
    bad = [h for h in hulls if h not in fishparams.HULL_FORCE_SOURCES]
    if bad or not hulls:
        ap.error(f"--hull-forces: {', '.join(bad) or 'nothing'} is not one of {', '.join(fishparams.HULL_FORCE_SOURCES)}")
    dts = parse_dts_ms(ap, a.dts_ms)
    for dt in dts + [a.ref_ms]:
        try:
            steps_per(SAMPLE_S, dt)
        except ValueError as exc:
            ap.error(f"--dts-ms / --ref-ms: {exc}")
    out = {"machine": machine(), "date_utc": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M"),
           "commit": git_head(), "load_average_start": list(os.getloadavg()), "ref_ms": a.ref_ms, "dts_ms": dts,
           "tol": a.tol, "default": {"integrator": DEFAULT.integrator, "timestep_ms": 1e3 * DEFAULT.timestep},
           "integrators": {}}
    if a.load:
        out = load(a.load, a.tol)
        integrators = []
    with unlocked():
        for integ, hull in [(i, h) for i in integrators for h in hulls]:
            label = f"{integ}, {hull} hull"
            res = {"runs": {}, "grades": {}}
            for dt in ([] if a.skip_accuracy else [a.ref_ms] + dts):
                res["runs"][str(dt)] = accuracy(integ, dt, not a.skip_table1, hull)
                print(f"{label} {dt:g} ms: {res['runs'][str(dt)]['wall_s']:.0f} s", file=sys.stderr, flush=True)
            for dt in ([] if a.skip_accuracy else dts):
                res["grades"][str(dt)] = grade(res["runs"][str(dt)], res["runs"][str(a.ref_ms)], a.tol)
            if not a.skip_timing:
                tim = timing(integ, dts, a.repeats, hull)
                res["timing"] = {"bare_sim_s_per_wall_s": tim["bare_sim_s_per_wall_s"],
                                 "p2_sim_s_per_wall_s": {str(k): v for k, v in tim["p2_sim_s_per_wall_s"].items()},
                                 "ratio_to_bare": {str(k): v for k, v in tim["ratio_to_bare"].items()},
                                 "ratio_to_bare_rounds": {str(k): v for k, v in tim["ratio_to_bare_rounds"].items()}}
            out["integrators"][label] = res
    if not a.load:
        out["load_average_end"] = list(os.getloadavg())
    if write_output(out, save, a.json):
        return
    mc = out["machine"]
    la0, la1 = out["load_average_start"], out["load_average_end"]
    print(f"machine: {mc['cpu']}, {mc['cores']} cores; {out['date_utc']} UTC; commit {out['commit']}; "
          f"load average {la0[0]:.2f} -> {la1[0]:.2f}; reference {a.ref_ms:g} ms, same integrator")
    print(fmt(out))
    for integ, res in out["integrators"].items():
        for dt, rate in res.get("timing", {}).get("p2_sim_s_per_wall_s", {}).items():
            rounds = res["timing"].get("ratio_to_bare_rounds", {}).get(dt)
            per_round = ("" if not rounds else f" (best of each); per round: median {statistics.median(rounds):.2f}x, "
                         + " ".join(f"{x:.2f}" for x in rounds))
            print(f"{integ} {dt} ms: P2 closed loop {rate:.1f} sim s / wall s, "
                  f"{res['timing']['ratio_to_bare'][dt]:.2f} x bare MuJoCo{per_round}")
    for integ, res in out["integrators"].items():
        if "timing" in res:
            print(f"{integ}: bare MuJoCo (implicitfast, 1 ms, no callback) "
                  f"{res['timing']['bare_sim_s_per_wall_s']:.1f} sim s / wall s")
        for dt, g in res["grades"].items():
            if "settling" in g:
                print(f"{integ} {dt} ms settling diffs (%): "
                      + ", ".join("nan" if not math.isfinite(x) else f"{100 * x:+.2f}" for x in g["settling"]))


if __name__ == "__main__":
    main()
