"""Largest stable and accurate time step per MuJoCo integrator, on the default fish with added mass.

For each integrator (implicitfast, implicit, Euler, RK4) and each time step, three open-loop
swims from rest, ``--duration`` s each (default 10 s): the forward gait, the forward gait at
amplitude scale 2 ("fast") and the CCW turn. Each is compared with the same swim at
``--ref-ms`` (default 0.25 ms), same integrator:

* stable: the swim finishes finite, with |qvel| <= 1e3, no MuJoCo state reset
  (``robofish_mj.openloop``'s divergence checks: MuJoCo's bad-state warnings BADQPOS, BADQVEL
  and BADQACC always reset the state and its clock, which those checks see) and no warning
  text from MuJoCo's C code on stderr (e.g. the constraint solver's "Linesearch objective is
  not convex"). The largest step found is stepped again (unless ``--no-confirm``) through
  ``robofish_mj.openloop.OpenLoop`` (``mj_step`` one at a time, which fails on any counted MuJoCo
  warning) and must give the same summary.
* accurate: surge speed within ``--speed-tol`` (2 %) and head yaw amplitude within
  ``--yaw-tol`` (10 %) of the reference (Trajectory.summary: second half, whole tail beats).

The largest stable and accurate dt of an integrator is the largest step in the list such that
it and every smaller step are stable and accurate on all three swims. Steps beyond
``params.MAX_TIMESTEP`` and the actuator-gain limits of ``FishParams`` are probed by setting
``timestep`` on an already validated FishParams (this script only; the package keeps refusing
them until MAX_TIMESTEP is raised).

    .venv/bin/python benchmarks/timestep_limits.py [--dts-ms 1,1.5,2,3,4,5] [--json] [--save FILE.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

from tqdm import tqdm

from robofish_mj import openloop, plant
from robofish_mj.commands.bench import machine
from robofish_mj.outputs import check_output_path, write_atomic
from robofish_mj.params import DEFAULT, MAX_TIMESTEP, FishParams

INTEGRATORS = ("implicitfast", "implicit", "Euler", "RK4")
# name -> (gait, amplitude scale)
CASES = {"forward": ("forward", 1.0), "fast": ("forward", 2.0), "ccw": ("ccw", 1.0)}
METRICS = ("surge_speed_mps", "head_yaw_amplitude_deg", "yaw_rate_dps")


def probe_params(integrator: str, timestep_s: float, *, amplitude_scale: float = 1.0,
                 base: FishParams = DEFAULT) -> FishParams:
    """``base`` with ``integrator`` and ``timestep_s`` (s), skipping FishParams' time-step limits.

    The params are built and validated at a step every integrator accepts (1 ms), then the time
    step is set on the frozen instance, so steps the package refuses today can be probed.
    ``amplitude_scale`` multiplies the gait's servo amplitudes (as ``amplitude_scale`` of the
    open-loop controls does), also past the 45 deg Gait accepts.
    """
    p = base.replace(integrator=integrator, timestep=min(1e-3, MAX_TIMESTEP[integrator]))
    object.__setattr__(p, "timestep", float(timestep_s))
    if amplitude_scale != 1.0:  # the same controls as amplitude_scale, past Gait's 45 deg check if need be
        gait = dataclasses.replace(p.gait)
        object.__setattr__(gait, "amplitudes_deg", tuple(amplitude_scale * a for a in p.gait.amplitudes_deg))
        object.__setattr__(p, "gait", gait)
    return p


SAMPLE_S = 0.005  # recording interval (s): a head-yaw peak sampled 2.5 ms off is 0.1 % low at 2.9 Hz


def record_every(timestep_s: float) -> int:
    """Steps between recorded samples: about every SAMPLE_S, at least every step."""
    return max(1, int(round(SAMPLE_S / timestep_s)))


@contextmanager
def mujoco_text_warnings():
    """Collect what MuJoCo's C code prints to stderr (mju_warning: "WARNING: ...") inside the block.

    Yields a list that holds, on exit, the distinct warning lines printed meanwhile (stderr is
    redirected at the file-descriptor level, where C writes; anything else printed is passed on).
    """
    found: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield found
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines = [ln.strip() for ln in tmp.read().decode(errors="replace").splitlines() if ln.strip()]
            found.extend(sorted({ln for ln in lines if ln.startswith("WARNING")}))
            rest = [ln for ln in lines if not ln.startswith("WARNING")]
            if rest:
                print("\n".join(rest), file=sys.stderr)


def run_batch(integrator: str, timestep_s: float, duration_s: float, nthread: int) -> dict:
    """The swims of CASES at one integrator and step, each through openloop.simulate_batch (mujoco.rollout).

    Returns:
        case name -> {stable, error, mujoco_warnings, metrics...}, and wall_s (all cases).
    """
    p = probe_params(integrator, timestep_s)
    t0 = time.perf_counter()
    out = {}
    for name, (gait, scale) in CASES.items():
        with mujoco_text_warnings() as warned:
            run = openloop.simulate_batch(p, gaits=gait, amplitude_scales=scale, duration=duration_s, nthread=nthread,
                                 record_every=record_every(timestep_s), errors="record")[0]
        errors = ([run.error] if run.error else []) + warned
        row = {"stable": not errors, "error": "; ".join(errors) or None, "mujoco_warnings": warned}
        row.update({k: float(run.summary.get(k, math.nan)) for k in METRICS})
        out[name] = row
    out["wall_s"] = time.perf_counter() - t0
    return out


def confirm(integrator: str, timestep_s: float, duration_s: float, reference: dict) -> dict:
    """Each swim of CASES stepped one mj_step at a time (openloop.OpenLoop: fails on any MuJoCo warning).

    Returns:
        case name -> {stable, error, surge_speed_mps, head_yaw_amplitude_deg, limiter_active_fraction,
        max_rel_diff}, where max_rel_diff is the largest relative difference of the first two to
        ``reference`` (the batch run of the same swim).
    """
    out = {}
    for name, (gait, scale) in CASES.items():
        p = probe_params(integrator, timestep_s, amplitude_scale=scale)
        try:
            with mujoco_text_warnings() as warned:
                # simulate steps the OpenLoop one mj_step at a time
                s = openloop.simulate(p, gait=gait, duration=duration_s, record_every=record_every(timestep_s),
                                      stepped=True).summary()
            if warned:
                raise plant.DivergenceError("; ".join(warned))
            row = {"stable": True, "error": None}
            row.update({k: float(s[k]) for k in ("surge_speed_mps", "head_yaw_amplitude_deg", "limiter_active_fraction")})
            row["max_rel_diff"] = max(abs(row[k] / reference[name][k] - 1.0)
                                      for k in ("surge_speed_mps", "head_yaw_amplitude_deg"))
        except plant.DivergenceError as exc:
            row = {"stable": False, "error": str(exc)}
        out[name] = row
    return out


def rel_err(value: float, ref: float) -> float:
    """|value / ref - 1| (inf when either is not finite)."""
    if not (math.isfinite(value) and math.isfinite(ref)) or ref == 0.0:
        return math.inf
    return abs(value / ref - 1.0)


def grade(rows: dict, ref: dict, speed_tol: float, yaw_tol: float) -> None:
    """Add err_speed, err_yaw and accurate to every case of ``rows`` (in place)."""
    for name in CASES:
        r = rows[name]
        r["err_speed"] = rel_err(r["surge_speed_mps"], ref[name]["surge_speed_mps"])
        r["err_yaw"] = rel_err(r["head_yaw_amplitude_deg"], ref[name]["head_yaw_amplitude_deg"])
        r["accurate"] = bool(r["stable"] and r["err_speed"] <= speed_tol and r["err_yaw"] <= yaw_tol)


def largest(results: dict, key: str) -> float | None:
    """Largest dt (ms) such that it and every smaller probed dt pass ``key`` on all cases; None if 1st fails."""
    best = None
    for dt_ms in sorted(results, key=float):
        if not all(results[dt_ms][n][key] for n in CASES):
            break
        best = float(dt_ms)
    return best


def sweep_integrator(integrator: str, ref_ms: float, dts_ms: list, duration_s: float, speed_tol: float,
                     yaw_tol: float, nthread: int | None, with_confirm: bool) -> dict:
    """All probes of one integrator: the reference, then every step of ``dts_ms`` (ms), graded.

    Returns:
        {reference_ms, runs {dt_ms: run_batch rows}, largest_stable_ms, largest_accurate_ms, confirm}.

    Raises:
        SystemExit: the reference itself diverged.
    """
    res = {"reference_ms": ref_ms, "runs": {ref_ms: run_batch(integrator, 1e-3 * ref_ms, duration_s, nthread)}}
    ref = res["runs"][ref_ms]
    if not all(ref[n]["stable"] for n in CASES):
        raise SystemExit(f"the {ref_ms:g} ms reference diverged with {integrator}: "
                         + "; ".join(str(ref[n]["error"]) for n in CASES if ref[n]["error"]))
    grade(ref, ref, speed_tol, yaw_tol)
    for dt_ms in dts_ms:
        rows = run_batch(integrator, 1e-3 * dt_ms, duration_s, nthread)
        grade(rows, ref, speed_tol, yaw_tol)
        res["runs"][dt_ms] = rows
    probed = {k: v for k, v in res["runs"].items() if k != ref_ms}
    res["largest_stable_ms"] = largest(probed, "stable")
    res["largest_accurate_ms"] = largest(probed, "accurate")
    if with_confirm and res["largest_accurate_ms"] is not None:
        dt_ms = res["largest_accurate_ms"]
        res["confirm"] = {"dt_ms": dt_ms, **confirm(integrator, 1e-3 * dt_ms, duration_s, res["runs"][dt_ms])}
    return res


def finite(x):
    """``x`` with every non-finite float replaced by None (strict JSON)."""
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def git_head() -> str:
    """Commit of the working tree measured, with '+dirty' when robofish_mj/ has uncommitted changes."""
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "robofish_mj", "models"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def fmt_table(out: dict) -> str:
    """Markdown table: one row per integrator and dt; per swim the speed and head-yaw errors."""
    head = "| integrator | dt (ms) | " + " | ".join(
        f"{n}: speed (m/s), err; head yaw (deg), err" for n in CASES) + " | stable | accurate |"
    lines = [head, "|" + "---|" * (4 + len(CASES))]
    for integ, res in out["integrators"].items():
        for dt_ms in sorted(res["runs"], key=float):
            rows = res["runs"][dt_ms]
            cells = []
            for n in CASES:
                r = rows[n]
                if not r["stable"]:
                    cells.append("diverged")
                    continue
                ref = dt_ms == res["reference_ms"]
                e_u = "ref" if ref else f"{100 * r['err_speed']:.1f} %"
                e_y = "ref" if ref else f"{100 * r['err_yaw']:.1f} %"
                cells.append(f"{r['surge_speed_mps']:.4f}, {e_u}; {r['head_yaw_amplitude_deg']:.2f}, {e_y}")
            stable = "yes" if all(rows[n]["stable"] for n in CASES) else "**no**"
            acc = "ref" if dt_ms == res["reference_ms"] else ("yes" if all(rows[n]["accurate"] for n in CASES) else "no")
            lines.append(f"| {integ} | {float(dt_ms):g} | " + " | ".join(cells) + f" | {stable} | {acc} |")
    return "\n".join(lines)


def add_output_args(ap: argparse.ArgumentParser) -> None:
    """--json, --save FILE.json and --force, as the time-step benchmarks take them."""
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--save", metavar="FILE.json", help="also write the results as JSON to this file")
    ap.add_argument("--force", action="store_true", help="let --save replace an existing file")


def write_output(out: dict, save: str | None, as_json: bool) -> bool:
    """The results as strict JSON: written atomically to ``save`` (if given) and, with ``as_json``,
    printed. Returns ``as_json`` (True: nothing else is to be printed)."""
    text = json.dumps(finite(out), indent=2)
    if save is not None:
        with write_atomic(save) as tmp:
            tmp.write_text(text + "\n")
    if as_json:
        print(text)
    return as_json


def output_path(ap: argparse.ArgumentParser, a) -> str | None:
    """The checked --save path (None without --save); a bad one is the parser's one-line error."""
    if a.save is None:
        return None
    try:
        return check_output_path(a.save, force=a.force, suffixes=(".json",), option="--save")
    except (ValueError, PermissionError) as exc:
        ap.error(str(exc))


def parse_integrators(ap: argparse.ArgumentParser, text: str, allowed) -> list[str]:
    """--integrators' comma-separated names, each one of ``allowed``."""
    integrators = [s.strip() for s in text.split(",") if s.strip()]
    for integ in integrators:
        if integ not in allowed:
            ap.error(f"--integrators: unknown integrator {integ!r}; allowed: {', '.join(allowed)}")
    return integrators


def parse_dts_ms(ap: argparse.ArgumentParser, text: str) -> list[float]:
    """--dts-ms' comma-separated steps (ms), sorted, without repeats."""
    try:
        return sorted({float(s) for s in text.split(",") if s.strip()})
    except ValueError:
        ap.error(f"--dts-ms must be numbers in ms separated by commas, got {text!r}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--integrators", default=",".join(INTEGRATORS), help="comma-separated (default: all four)")
    ap.add_argument("--dts-ms", default="1,1.5,2,3,4,5", help="time steps to probe (ms), comma-separated")
    ap.add_argument("--ref-ms", type=float, default=0.25, help="reference time step (ms)")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated s per swim")
    ap.add_argument("--speed-tol", type=float, default=0.02, help="relative surge-speed tolerance")
    ap.add_argument("--yaw-tol", type=float, default=0.10, help="relative head-yaw-amplitude tolerance")
    ap.add_argument("--threads", type=int, default=1, help="rollout threads per integrator (default 1)")
    ap.add_argument("--jobs", type=int, default=1, help="integrators swept in parallel processes (default 1)")
    ap.add_argument("--no-confirm", dest="confirm", action="store_false",
                    help="skip the per-step rerun (MuJoCo warnings) at the largest step found")
    add_output_args(ap)
    a = ap.parse_args()
    save = output_path(ap, a)
    integrators = parse_integrators(ap, a.integrators, INTEGRATORS)
    dts = parse_dts_ms(ap, a.dts_ms)
    if not dts or min(dts) <= a.ref_ms or a.ref_ms <= 0 or max(dts) > 50:
        ap.error(f"--dts-ms must lie in ({a.ref_ms:g}, 50] ms, above --ref-ms > 0; got {a.dts_ms!r}")
    if a.jobs < 1 or a.threads < 1:
        ap.error(f"--jobs and --threads must be >= 1, got {a.jobs} and {a.threads}")
    if not 0 < a.duration <= 600:
        ap.error(f"--duration must be in (0, 600] s, got {a.duration:g}")

    out = {"machine": machine(), "date_utc": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M"),
           "commit": git_head(), "duration_s": a.duration, "speed_tol": a.speed_tol, "yaw_tol": a.yaw_tol,
           "cases": {n: {"gait": g, "amplitude_scale": s} for n, (g, s) in CASES.items()},
           "current_max_timestep_ms": {k: 1e3 * v for k, v in MAX_TIMESTEP.items()}, "integrators": {}}
    work = [(integ, a.ref_ms, dts, a.duration, a.speed_tol, a.yaw_tol, a.threads, a.confirm) for integ in integrators]
    with ProcessPoolExecutor(max_workers=max(1, min(a.jobs, len(work)))) as pool:
        futures = {pool.submit(sweep_integrator, *w): w[0] for w in work}
        done = {}
        for fut in tqdm(as_completed(futures), total=len(futures), desc="integrators", unit="integrator", disable=None):
            done[futures[fut]] = fut.result()
    out["integrators"] = {integ: done[integ] for integ in integrators}
    if write_output(out, save, a.json):
        return
    mc = out["machine"]
    print(f"machine: {mc['cpu']}, {mc['cores']} cores; {out['date_utc']} UTC; commit {out['commit']}; "
          f"{a.duration:g} s swims from rest; reference {a.ref_ms:g} ms, same integrator")
    print(fmt_table(out))
    print()
    for integ, res in out["integrators"].items():
        conf = res.get("confirm")
        note = ""
        if conf:
            ok = all(conf[n]["stable"] for n in CASES)
            diff = max((conf[n].get("max_rel_diff", math.inf) for n in CASES), default=math.inf)
            lim = max(conf[n].get("limiter_active_fraction", math.nan) for n in CASES)
            note = (f"; per-step rerun at {conf['dt_ms']:g} ms: "
                    + (f"no MuJoCo warning, summary within {diff:.1e} of the batch run, fin-force limiter "
                       f"active in <= {100 * lim:.2f} % of evaluations" if ok else "FAILED"))
        print(f"{integ:>12}: largest stable {res['largest_stable_ms']} ms, stable and accurate "
              f"{res['largest_accurate_ms']} ms (today's MAX_TIMESTEP {out['current_max_timestep_ms'][integ]:g} ms){note}")


if __name__ == "__main__":
    main()
