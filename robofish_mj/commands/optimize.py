"""``robofish optimize``: gait (and link-length) design by CMA-ES on the open-loop swim.

The search is CMA-ES (Hansen's ``cma`` package, ask/tell); each generation is
one batch of swims from rest through an execution backend
(:mod:`robofish_mj.execution`: ``--backend local`` threads, ``--backend ray``
a Ray cluster), so the swims are those of ``robofish sweep`` and ``robofish
swim``. This departs from the paper, which optimises only the link lengths, by
BB-BC, against the body-wave envelope (§2.1); here the swimming itself is
scored.

Objectives (value in SI units):
    speed               maximise the surge speed (m/s).
    cost_of_transport   minimise CoT = P / (m g U) (-, as in ``robofish sweep``)
                        among gaits swimming at least ``--target-speed`` m/s.
    head_steadiness     minimise the head's yaw oscillation, RMS about its trend
                        (deg, ``openloop.head_yaw_rms_deg``), among gaits swimming at
                        least ``--target-speed`` m/s.

Variables, each searched inside its box (cma's bound transform; every candidate
simulated lies inside it): tail-beat frequency 1.5-3.5 Hz (the carp's 1.818-
2.857 Hz, widened); the servo amplitudes Theta_2..Theta_4, 0-35 deg each (the
commanded joint travel; the servo's tracking error adds < 1 deg); the phase lag
Delta between successive joints, 0-120 deg (a head-to-tail wave, up to a third
of a period per joint). With
``--design`` also the tail link lengths l_2..l_5: the head l_1 = 0.044 m and the
0.200 m body length fixed, each tail link >= 2 % of the 0.156 m tail, by the
stick-breaking map of ``kinematics.fractions_from_unit`` (the bounds of the
BB-BC link fit, ``robofish fit-links``). Every length in that set sums to the
body length by construction.

Constraints measured on each swim: max |roll| <= ``--max-roll`` deg and max
|pitch| <= ``--max-pitch`` deg over the whole run, and for the two objectives
with a target the surge speed >= ``--target-speed``. A candidate that breaks
one, diverges or cannot be built is never reported as best; the search ranks
it below every feasible candidate of its generation, by how far it is off
(Deb's feasibility rules), so CMA-ES moves away from it.

``--budget`` counts the candidates the search simulates; the baseline (the
default gait of ``params.Gait`` and the paper's links, each value clipped into
its box) is one swim more, in the first batch, and the search's start. The best gait is then swum again through the path of
``robofish swim`` (``openloop.simulate``) and its ``swim_command`` re-simulates it by
hand.

JSON keys (``--json``):
    objective, sense ("maximize" / "minimize"), value_key (the summary key of
    the value), unit, target_speed_mps (null for speed), constraints (the
    boxes and limits above), baseline_value, baseline (its variables, value,
    feasible and metrics), best ({frequency_Hz, amplitudes_deg [3],
    phase_lag_deg, joint2_lead_deg, link_lengths_m [5], value, evaluation (0: the baseline,
    when no candidate beat it), the swim's metrics:
    surge_speed_mps, cost_of_transport, head_yaw_rms_deg, max_abs_roll_deg,
    max_abs_pitch_deg, max_abs_joint_deg, strouhal, tail_amplitude_m,
    mean_power_W; swim_command}; null if no candidate was feasible),
    improved (a candidate beat the feasible baseline),
    resimulated (the best swum by ``openloop.simulate``: surge_speed_mps,
    head_yaw_rms_deg, max_abs_roll_deg, max_abs_pitch_deg, max_abs_joint_deg,
    value (null for cost_of_transport: swim does not record actuator power),
    relative_difference of the surge speed), evaluations, generations, popsize,
    duration_s, seed, backend, design, history (one entry per evaluation:
    evaluation, generation, the variables, value, feasible, violation (0 when
    feasible), error, best_value so far), map (with ``--map``: the rows of
    the sweep around the best, ``robofish sweep``'s CSV columns plus feasible;
    else null), plot.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field

import numpy as np

from . import _common

OBJECTIVES = {
    # name: (summary key, sense, unit, needs a target speed)
    "speed": ("surge_speed_mps", "maximize", "m/s", False),
    "cost_of_transport": ("cost_of_transport", "minimize", "-", True),
    "head_steadiness": ("head_yaw_rms_deg", "minimize", "deg", True),
}
FREQUENCY_HZ = (1.5, 3.5)
AMPLITUDE_DEG = (0.0, 35.0)  # joints <= 35 deg (commanded servo amplitude)
PHASE_LAG_DEG = (0.0, 180.0)
JOINT2_LEAD_DEG = (-90.0, 90.0)  # joint 2's phase lead over the wave (params.Gait.joint2_lead_deg)
LINK_MIN_FRACTION = 0.02  # smallest tail link / tail length, as in kinematics.fit_link_lengths
SIGMA0 = 0.25  # CMA-ES initial step, in units of each variable's box width
METRICS = ("surge_speed_mps", "cost_of_transport", "head_yaw_rms_deg", "max_abs_roll_deg", "max_abs_pitch_deg",
           "max_abs_joint_deg", "strouhal", "tail_amplitude_m", "mean_power_W")
LARGE_VIOLATION = 1e6  # a swim that diverged or could not be built


@dataclass(frozen=True)
class Candidate:
    """One design: frequency (Hz), servo amplitudes (deg), phase lag and joint 2's lead (deg), link lengths l_1..l_5 (m)."""

    frequency_Hz: float
    amplitudes_deg: tuple[float, float, float]
    phase_lag_deg: float
    link_lengths_m: tuple[float, ...]
    joint2_lead_deg: float = 0.0

    @classmethod
    def from_dict(cls, d: dict) -> "Candidate":
        """The candidate of an :meth:`as_dict` (a JSON ``best`` or history entry)."""
        return cls(d["frequency_Hz"], tuple(d["amplitudes_deg"]), d["phase_lag_deg"], tuple(d["link_lengths_m"]),
                   d.get("joint2_lead_deg", 0.0))

    def as_dict(self) -> dict:
        return {"frequency_Hz": self.frequency_Hz, "amplitudes_deg": list(self.amplitudes_deg),
                "phase_lag_deg": self.phase_lag_deg, "joint2_lead_deg": self.joint2_lead_deg,
                "link_lengths_m": list(self.link_lengths_m)}

    def swim_command(self, duration: float) -> str:
        """The ``robofish swim`` line that re-simulates this design."""
        cmd = (f"robofish swim --frequency {self.frequency_Hz:.17g} "
               f"--amplitudes {','.join(f'{a:.17g}' for a in self.amplitudes_deg)} "
               f"--phase-lag {self.phase_lag_deg:.17g} --joint2-lead {self.joint2_lead_deg:.17g} "
               f"--duration {duration:g}")
        from ..params import DEFAULT

        if tuple(self.link_lengths_m) != tuple(DEFAULT.geometry.link_lengths):
            cmd += f" --link-lengths {','.join(f'{v:.17g}' for v in self.link_lengths_m)}"
        return cmd + " --json"


@dataclass(frozen=True)
class Problem:
    """What is optimised and under which limits (see the module docstring).

    Attributes:
        objective: a key of OBJECTIVES.
        target_speed_mps: the speed floor of cost_of_transport / head_steadiness (m/s).
        max_roll_deg, max_pitch_deg: attitude limits over the run (deg).
        design: also search the tail link lengths.
    """

    objective: str = "speed"
    target_speed_mps: float | None = None
    max_roll_deg: float = 10.0
    max_pitch_deg: float = 10.0
    design: bool = False
    base: object = field(default=None, repr=False)  # FishParams (default DEFAULT)

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}; got {self.objective!r}")
        if OBJECTIVES[self.objective][3] and self.target_speed_mps is None:
            raise ValueError(f"--objective {self.objective} needs --target-speed V (m/s), the slowest gait it may pick")

    @property
    def params(self):
        from ..params import DEFAULT

        return self.base or DEFAULT

    @property
    def dim(self) -> int:
        return 6 + (3 if self.design else 0)

    def decode(self, u) -> Candidate:
        """The candidate at unit-cube point u (dim,), every coordinate clipped to [0, 1]."""
        from .. import kinematics as kin

        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)

        def scale(x, box):
            return float(box[0] + x * (box[1] - box[0]))

        lengths = tuple(self.params.geometry.link_lengths)
        if self.design:
            wave = kin.CARP_WAVE
            tail = wave.tail_length * kin.fractions_from_unit(u[6:9], min_fraction=LINK_MIN_FRACTION)
            lengths = (wave.x_start,) + tuple(float(v) for v in tail)
        return Candidate(scale(u[0], FREQUENCY_HZ), tuple(scale(v, AMPLITUDE_DEG) for v in u[1:4]),
                         scale(u[4], PHASE_LAG_DEG), lengths, scale(u[5], JOINT2_LEAD_DEG))

    def encode(self, c: Candidate) -> np.ndarray:
        """Inverse of :meth:`decode` (values outside a box land on its edge)."""
        from .. import kinematics as kin

        def unit(v, box):
            return min(1.0, max(0.0, (v - box[0]) / (box[1] - box[0])))

        u = [unit(c.frequency_Hz, FREQUENCY_HZ)] + [unit(a, AMPLITUDE_DEG) for a in c.amplitudes_deg]
        u.append(unit(c.phase_lag_deg, PHASE_LAG_DEG))
        u.append(unit(c.joint2_lead_deg, JOINT2_LEAD_DEG))
        if self.design:
            tail = np.asarray(c.link_lengths_m[1:]) / kin.CARP_WAVE.tail_length
            u.extend(kin.unit_from_fractions(tail, min_fraction=LINK_MIN_FRACTION))
        return np.asarray(u, dtype=float)

    def fish(self, c: Candidate):
        """The FishParams that swim candidate c."""
        return self.params.replace(gait__frequency=c.frequency_Hz, gait__amplitudes_deg=c.amplitudes_deg,
                                   gait__phase_lag=math.radians(c.phase_lag_deg), gait__joint2_lead_deg=c.joint2_lead_deg,
                                   geometry__link_lengths=c.link_lengths_m)

    def baseline(self) -> Candidate:
        """The default gait and links, each value clipped into its box."""
        g = self.params.gait

        def clip(v, box):
            return float(min(box[1], max(box[0], v)))

        return Candidate(clip(g.frequency, FREQUENCY_HZ), tuple(clip(a, AMPLITUDE_DEG) for a in g.amplitudes_deg),
                         clip(math.degrees(g.phase_lag), PHASE_LAG_DEG), tuple(self.params.geometry.link_lengths),
                         clip(g.joint2_lead_deg, JOINT2_LEAD_DEG))

    def value(self, summary: dict) -> float:
        """The objective's value of a swim (its unit), NaN if the swim failed."""
        v = summary.get(OBJECTIVES[self.objective][0], math.nan)
        return float(v) if v is not None else math.nan

    def violation(self, summary: dict) -> float:
        """How far a swim breaks the constraints (sum of relative excesses, -); 0 = feasible."""
        if summary.get("error") or not math.isfinite(self.value(summary)):
            return LARGE_VIOLATION
        excess = [summary["max_abs_roll_deg"] / self.max_roll_deg - 1.0,
                  summary["max_abs_pitch_deg"] / self.max_pitch_deg - 1.0]
        if OBJECTIVES[self.objective][3]:
            excess.append(1.0 - summary["surge_speed_mps"] / self.target_speed_mps)
        return float(sum(max(0.0, e) for e in excess))

    def constraints(self) -> dict:
        out = {"frequency_Hz": list(FREQUENCY_HZ), "amplitudes_deg": list(AMPLITUDE_DEG),
               "phase_lag_deg": list(PHASE_LAG_DEG), "joint2_lead_deg": list(JOINT2_LEAD_DEG), "max_abs_roll_deg": self.max_roll_deg,
               "max_abs_pitch_deg": self.max_pitch_deg}
        if OBJECTIVES[self.objective][3]:
            out["min_surge_speed_mps"] = self.target_speed_mps
        if self.design:
            out["link_lengths"] = {"l1_m": self.baseline().link_lengths_m[0], "total_m": sum(self.baseline().link_lengths_m),
                                   "min_tail_fraction": LINK_MIN_FRACTION}
        return out


def fitness(values, violations, sense: str) -> list[float]:
    """CMA-ES fitness (minimised) of one generation by Deb's feasibility rules. Pure.

    Feasible candidates (violation 0) are ranked by value (negated for
    "maximize"); every infeasible one comes after all of them, ordered by its
    violation.
    """
    sign = -1.0 if sense == "maximize" else 1.0
    feas = [sign * v for v, g in zip(values, violations) if g == 0.0]
    worst = max(feas) if feas else 0.0
    return [sign * v if g == 0.0 else worst + 1.0 + g for v, g in zip(values, violations)]


def _better(a: float, b: float, sense: str) -> bool:
    return a > b if sense == "maximize" else a < b


def popsize_for(dim: int, budget: int) -> int:
    """cma's default population 4 + 3 ln(dim), shrunk (>= 4) so the budget holds >= 2 generations."""
    default = 4 + int(3 * math.log(dim))
    return max(4, min(default, budget // 2))


def optimize(problem: Problem, *, budget: int, duration: float, seed: int, backend, popsize: int | None = None,
             record_every: int = 5) -> dict:
    """Run CMA-ES and return the result dict (module docstring) without ``resimulated`` and ``plot``.

    Args:
        problem: objective, limits and variables.
        budget: candidates to simulate (>= 4); the baseline is one more.
        duration: simulated seconds per swim.
        seed: random seed (>= 0); cma's own seed is seed + 1 (cma reads 0 as "from the clock").
        backend: an execution backend (``execution.create``).
        popsize: candidates per generation (default :func:`popsize_for`).
        record_every: trajectory sampling of the summaries (steps).
    """
    import cma
    from tqdm import tqdm

    from ..execution import Job

    if budget < 4:
        raise ValueError(f"--budget must be >= 4 evaluations, got {budget}")
    key, sense, unit, _ = OBJECTIVES[problem.objective]
    pop = popsize or popsize_for(problem.dim, budget)
    mu = pop // 2
    base = problem.baseline()
    es = cma.CMAEvolutionStrategy(problem.encode(base), SIGMA0, {
        "bounds": [0.0, 1.0], "popsize": pop, "seed": int(seed) + 1, "verbose": -9, "maxfevals": budget,
    })
    history: list[dict] = []
    best, best_value, baseline = None, math.nan, None
    generation = 0
    bar = tqdm(total=budget + 1, desc=f"optimize {problem.objective}", unit="swim", disable=None)
    while len(history) < budget:
        n = min(pop, budget - len(history))
        if n < mu:  # too few left for a CMA-ES update
            break
        xs = es.ask(number=n)
        cands = [problem.decode(x) for x in xs]
        run = cands if baseline is not None else [base] + cands
        summaries = backend.run([Job(problem.fish(c)) for c in run], duration=duration, record_every=record_every,
                                progress=lambda k, done=bar.n: bar.update(done + k - bar.n))
        if baseline is None:
            s0 = summaries.pop(0)
            baseline = dict(base.as_dict(), value=problem.value(s0), feasible=problem.violation(s0) == 0.0,
                            **{m: s0.get(m) for m in METRICS}, error=s0.get("error"))
            if baseline["feasible"]:  # the search's start competes too (evaluation 0)
                best_value = baseline["value"]
                best = dict(base.as_dict(), value=best_value, evaluation=0, **{m: s0.get(m) for m in METRICS},
                            swim_command=base.swim_command(duration))
        values = [problem.value(s) for s in summaries]
        viol = [problem.violation(s) for s in summaries]
        es.tell(xs, fitness([v if math.isfinite(v) else 0.0 for v in values], viol, sense))
        generation += 1
        for c, s, v, g in zip(cands, summaries, values, viol):
            ev = len(history) + 1
            if g == 0.0 and (best is None or _better(v, best_value, sense)):
                best_value = v
                best = dict(c.as_dict(), value=v, evaluation=ev, **{m: s.get(m) for m in METRICS},
                            swim_command=c.swim_command(duration))
            history.append(dict(c.as_dict(), evaluation=ev, generation=generation, value=v, feasible=g == 0.0,
                                violation=0.0 if g == 0.0 else g, error=s.get("error"),
                                best_value=best_value if best is not None else None))
        if es.stop() and len(history) < budget:
            break
    bar.close()
    return {
        "objective": problem.objective, "sense": sense, "value_key": key, "unit": unit,
        "target_speed_mps": problem.target_speed_mps if OBJECTIVES[problem.objective][3] else None,
        "constraints": problem.constraints(),
        "baseline_value": baseline["value"], "baseline": baseline, "best": best,
        "improved": best is not None and best["evaluation"] > 0,
        "evaluations": len(history), "generations": generation, "popsize": pop, "duration_s": duration,
        "seed": seed, "backend": backend.name, "design": problem.design, "history": history,
    }


def resimulate(problem: Problem, best: dict, duration: float):
    """Swim the best design through ``openloop.simulate`` (the path of ``robofish swim``).

    Returns:
        (metrics dict, Trajectory).
    """
    from .. import openloop

    c = Candidate.from_dict(best)
    traj = openloop.simulate(problem.fish(c), gait="forward", duration=duration)
    s = traj.summary()
    s["head_yaw_rms_deg"] = openloop.head_yaw_rms_deg(traj)
    s["max_abs_joint_deg"] = openloop.max_abs_joint_deg(traj)
    key = OBJECTIVES[problem.objective][0]
    out = {k: s[k] for k in ("surge_speed_mps", "head_yaw_rms_deg", "max_abs_roll_deg", "max_abs_pitch_deg",
                             "max_abs_joint_deg")}
    out["value"] = s.get(key)
    u0 = best["surge_speed_mps"]
    out["relative_difference"] = abs(out["surge_speed_mps"] - u0) / abs(u0) if u0 else math.nan
    return out, traj


def design_map(problem: Problem, best: dict, backend, *, shape: tuple[int, int], duration: float) -> list[dict]:
    """``robofish sweep`` rows around the best design: frequency x amplitude scale of its gait.

    Frequencies span FREQUENCY_HZ; amplitude scales run from 0.25 up to the
    scale at which the largest servo amplitude reaches 35 deg, so every cell
    keeps the joint limit and the best sits at scale 1. ``shape`` is (number of
    frequencies, number of scales), each >= 2. The rows also carry
    "feasible" (the roll / pitch limits of ``problem``).
    """
    from . import sweep

    nf, na = shape
    c = Candidate.from_dict(best)
    top = min(5.0, AMPLITUDE_DEG[1] / max(max(c.amplitudes_deg), 1e-9))  # 5: the largest scale a gait takes
    points = sweep.plan(problem.fish(c), frequencies=list(np.linspace(*FREQUENCY_HZ, nf)),
                        amplitude_scales=list(np.linspace(min(0.25, top), top, na)))
    rows = sweep.collect(points, backend.run(sweep.jobs(points), duration=duration))
    limits = Problem(max_roll_deg=problem.max_roll_deg, max_pitch_deg=problem.max_pitch_deg)  # attitude only
    for r in rows:
        r["feasible"] = not r["error"] and limits.violation(r) == 0.0
    return rows


def _map_shape(text: str) -> tuple[int, int]:
    try:
        nf, na = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--map must be NFxNA, e.g. 9x7 (frequencies x amplitude scales), got {text!r}") from None
    if not (2 <= nf <= 100 and 2 <= na <= 100):
        raise argparse.ArgumentTypeError(f"--map needs 2..100 frequencies and 2..100 amplitude scales, got {text!r}")
    return nf, na


def write_plot(result: dict, traj, path: str, *, map_rows: list[dict] | None = None) -> None:
    """Convergence, the best gait's link angles and, with ``map_rows`` (:func:`design_map`), the speed and
    CoT maps around the best (Strouhal band 0.2-0.4 hatched, cells over the attitude limits crossed, the best
    starred at its frequency and scale 1); PNG, atomic."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..outputs import save_figure
    from .sweep import draw_map

    nrows = 2 if map_rows else 1
    fig, axes = plt.subplots(nrows, 2, figsize=(11, 4.2 * nrows), constrained_layout=True, squeeze=False)
    ax = axes[0, 0]
    hist = result["history"]
    ev = np.array([h["evaluation"] for h in hist])
    val = np.array([h["value"] if h["value"] is not None else np.nan for h in hist], dtype=float)
    feas = np.array([h["feasible"] for h in hist], dtype=bool)
    label = f"{result['objective'].replace('_', ' ')} ({result['unit']})"
    ax.plot(ev[feas], val[feas], "o", color="C0", ms=4, label="feasible")
    ax.plot(ev[~feas], val[~feas], "x", color="C3", ms=4, label="infeasible")
    so_far = np.array([h["best_value"] if h["best_value"] is not None else np.nan for h in hist], dtype=float)
    ax.step(ev, so_far, where="post", color="k", lw=1.2, label="best so far")
    if result["baseline_value"] is not None and math.isfinite(result["baseline_value"]):
        ax.axhline(result["baseline_value"], color="0.5", ls="--", lw=1,
                   label="baseline (default gait)" + ("" if result["baseline"]["feasible"] else ", infeasible"))
    ax.set_xlabel("evaluation")
    ax.set_ylabel(label)
    ax.set_title(f"CMA-ES, {result['evaluations']} swims of {result['duration_s']:g} s ({result['sense']})")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    b = result["best"]
    if traj is not None and b is not None:
        period = 1.0 / b["frequency_Hz"]
        sel = traj.t >= traj.t[-1] - 2.0 * period
        for j in range(4):
            ax.plot(traj.t[sel], np.degrees(traj.joint_angles[sel, j]), label=f"theta_{j + 2}" + (" (fin, passive)" if j == 3 else ""))
        ax.axhline(AMPLITUDE_DEG[1], color="0.6", ls=":", lw=1)
        ax.axhline(-AMPLITUDE_DEG[1], color="0.6", ls=":", lw=1)
        ax.set_title(f"best: {b['frequency_Hz']:.2f} Hz, Theta = {', '.join(f'{a:.1f}' for a in b['amplitudes_deg'])} deg, "
                     f"Delta = {b['phase_lag_deg']:.0f} deg", fontsize=9)
        ax.legend(fontsize=7, ncol=2)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("link angle (deg)")
    if map_rows:
        lag = map_rows[0]["phase_lag_rad"]
        bad = [r for r in map_rows if not r["feasible"]]
        for ax, key in zip(axes[1], ("surge_speed_mps", "cost_of_transport")):
            draw_map(fig, ax, map_rows, key, lag, ylabel="amplitude scale of the best gait (-)")
            target = result["target_speed_mps"]
            if target is not None:
                cs = ax.tricontour([r["frequency_Hz"] for r in map_rows], [r["amplitude_scale"] for r in map_rows],
                                   [r["surge_speed_mps"] for r in map_rows], levels=[target], colors="C1", linewidths=1.5)
                ax.clabel(cs, fmt=lambda v: f"U = {v:g} m/s", fontsize=7)
            if bad:
                ax.plot([r["frequency_Hz"] for r in bad], [r["amplitude_scale"] for r in bad], "x", color="r", ms=10,
                        mew=2.5, label="|roll| or |pitch| over the limit")
            ax.plot(b["frequency_Hz"], 1.0, "*", color="C1", mec="k", ms=16, label=f"optimised: {b[key]:.3g}")
            ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    save_figure(fig, path, dpi=100)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "optimize",
        help="design a gait (and link lengths) by CMA-ES: fastest, lowest cost of transport or steadiest head",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("--objective", choices=tuple(OBJECTIVES), default="speed",
                        help="speed (max surge speed), cost_of_transport or head_steadiness (min, at >= --target-speed)")
    parser.add_argument("--target-speed", metavar="V", type=_common.ranged_float("--target-speed", 0.0, 2.0, lo_open=True, unit="m/s"),
                        default=None, help="slowest surge speed (m/s) cost_of_transport and head_steadiness may pick")
    parser.add_argument("--budget", metavar="N", type=_common.ranged_int("--budget", 4, 100_000), default=64,
                        help="candidate swims of the search (default 64; the baseline is one more)")
    parser.add_argument("--duration", metavar="S", type=_common.ranged_float("--duration", 1.0, 600.0, unit="s"), default=5.0,
                        help="simulated time per swim (s, default 5)")
    parser.add_argument("--seed", metavar="N", type=_common.ranged_int("--seed", 0, 2**31 - 2), default=0, help="random seed (default 0)")
    parser.add_argument("--popsize", metavar="N", type=_common.ranged_int("--popsize", 4, 10_000), default=None,
                        help="candidates per generation (default 4 + 3 ln n, fewer for small budgets)")
    parser.add_argument("--design", action="store_true", help="also search the tail link lengths l_2..l_5")
    parser.add_argument("--max-roll", metavar="DEG", type=_common.ranged_float("--max-roll", 0.0, 90.0, lo_open=True, unit="deg"),
                        default=10.0, help="largest |roll| over a swim (deg, default 10)")
    parser.add_argument("--max-pitch", metavar="DEG", type=_common.ranged_float("--max-pitch", 0.0, 90.0, lo_open=True, unit="deg"),
                        default=10.0, help="largest |pitch| over a swim (deg, default 10)")
    _common.add_backend_arguments(parser)
    parser.add_argument("--plot", metavar="FILE", default=None,
                        help="PNG: convergence and the best gait's link angles (atomic)")
    parser.add_argument("--map", metavar="NFxNA", type=_map_shape, default=None,
                        help="add speed and CoT maps around the best to --plot: NF frequencies x NA amplitude scales "
                             "of its gait (NF x NA more swims), Strouhal band drawn, best starred")
    parser.add_argument("--force", action="store_true", help="replace the --plot FILE if it exists")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..outputs import check_output_path

    problem = Problem(objective=args.objective, target_speed_mps=args.target_speed, max_roll_deg=args.max_roll,
                      max_pitch_deg=args.max_pitch, design=args.design)
    if args.map is not None and args.plot is None:
        raise ValueError("--map draws on the --plot figure; give --plot FILE.png too")
    if args.plot is not None:
        check_output_path(args.plot, force=args.force, suffixes=(".png",), option="--plot")
    if args.popsize is not None and args.popsize > args.budget:
        raise ValueError(f"--popsize {args.popsize} exceeds --budget {args.budget}")
    map_rows = None
    with _common.open_backend(args) as backend:
        result = optimize(problem, budget=args.budget, duration=args.duration, seed=args.seed, backend=backend,
                          popsize=args.popsize)
        if args.map is not None and result["best"] is not None:
            map_rows = design_map(problem, result["best"], backend, shape=args.map, duration=args.duration)
    result["map"] = map_rows
    traj = None
    result["resimulated"] = None
    if result["best"] is not None:
        result["resimulated"], traj = resimulate(problem, result["best"], args.duration)
    result["plot"] = None
    if args.plot is not None:
        write_plot(result, traj, args.plot, map_rows=map_rows)
        result["plot"] = args.plot
    if args.json:
        _common.print_json(result)
        return 0
    b, unit = result["best"], result["unit"]
    print(f"robofish optimize {result['objective']} ({result['sense']}): {result['evaluations']} swims of "
          f"{args.duration:g} s in {result['generations']} generations of {result['popsize']} ({result['backend']})")
    print(f"  baseline (default gait): {result['baseline_value']:.4g} {unit}" + ("" if result["baseline"]["feasible"] else " (infeasible)"))
    if b is None:
        print("  no candidate met the constraints; loosen --max-roll / --max-pitch / --target-speed or raise --budget")
        return 0
    if not result["improved"]:
        print("  no candidate beat the baseline (raise --budget); the best is the baseline")
    print(f"  best (evaluation {b['evaluation']}): {b['value']:.4g} {unit} at {b['frequency_Hz']:.3f} Hz, "
          f"Theta = [{', '.join(f'{a:.2f}' for a in b['amplitudes_deg'])}] deg, Delta = {b['phase_lag_deg']:.1f} deg")
    if problem.design:
        print(f"  link lengths: [{', '.join(f'{v * 1e3:.1f}' for v in b['link_lengths_m'])}] mm")
    print(f"  surge {b['surge_speed_mps']:.3f} m/s, CoT {b['cost_of_transport']:.3f}, head yaw {b['head_yaw_rms_deg']:.2f} deg rms, "
          f"|roll| <= {b['max_abs_roll_deg']:.1f} deg, |pitch| <= {b['max_abs_pitch_deg']:.1f} deg")
    r = result["resimulated"]
    print(f"  re-simulated by swim: surge {r['surge_speed_mps']:.4f} m/s ({100 * r['relative_difference']:.2f} % off)")
    print(f"  {b['swim_command']}")
    if result["plot"]:
        print(f"wrote {result['plot']}")
    return 0
