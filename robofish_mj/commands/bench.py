"""``robofish bench``: how fast the simulation runs on this machine.

Measures, on the default fish (same model, same integrator for every rate):

* step rate (steps/s, one thread, no Python per step: ``mujoco.rollout`` of an
  open-loop forward swim) of bare MuJoCo (no callback), with the Python
  hydrodynamics callback and with the native (numba) one, and their ratios to bare;
* the closed-loop real-time factor (simulated s per wall s) of tracking P2 (64 s) with
  the autopilot (``robofish_mj.experiments.run_track``; compiled loop with numba), and
  what the physics alone gives at P2's swimming speed;
* batch scaling: a batch of fish through ``robofish_mj.openloop``'s rollout on 1 and N threads;
* the dm-control env's step rate with a fixed action against its physics' own (:func:`env_rate`);
* frame time of a 640x480 render (``robofish_mj.render``), skipped with a note
  when it or an OpenGL context is unavailable.

JSON keys (``--json``): machine {cpu, cores}, integrator, timestep_s, hull_forces (who evaluates the
hull's fluid forces with the callback installed; bare MuJoCo always uses its own fluid step),
step_rate {bare, python, native} (steps/s), ratio {python, native} (to bare),
native_compile_s, realtime {mode, sim_s, wall_s, setup_s, factor, factors, factor_with_setup,
bare_factor, x_bare, x_bare_median (median of each run's ratio to the bare run next to it), physics_factor,
overhead}, batch {nfish, threads, steps_per_s_1, steps_per_s_n,
speedup (best of each), speedup_median (of the rounds' ratios), cores_busy, cpu_per_step, bare {the same five for
bare MuJoCo}, x_bare_1, x_bare_n (see :func:`batch_scaling`)}, env {task, sim_s, n_sub, env_steps_per_s, physics_steps_per_s {loop, block}, ratio {loop,
block, turns} (wall clock), ratio_cpu {loop, block, turns} (CPU clock)}, render {ms_per_frame} or {skipped: reason}.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import NamedTuple

import numpy as np

from . import _common


def machine() -> dict:
    """CPU model name and core count."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count() or 1}


def _rollout_setup(params=None, nstep: int = 5000):
    import mujoco

    from .. import openloop
    from .. import model as fishmodel
    from ..params import DEFAULT

    p = params or DEFAULT
    m = fishmodel.load(p)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    ctrl = openloop.control_rows(m, p, "forward", nstep)
    return m, p, state, ctrl


def _rollout_clocks(m, state, ctrl, *, nfish: int = 1, nthread: int = 1) -> tuple:
    """(wall s, process CPU s) of one rollout of ``nfish`` copies of ``ctrl`` from ``state`` on ``nthread`` threads."""
    import mujoco
    from mujoco import rollout

    datas = [mujoco.MjData(m) for _ in range(nthread)]
    init = np.tile(state, (nfish, 1))
    ctl = np.tile(ctrl[None], (nfish, 1, 1))
    t0, c0 = time.perf_counter(), time.process_time()
    rollout.rollout([m] * nfish, datas if nthread > 1 else datas[0], init, ctl)
    return time.perf_counter() - t0, time.process_time() - c0


def _rollout_rate(m, state, ctrl, *, nfish: int = 1, nthread: int = 1, repeats: int = 3) -> float:
    """Best steps/s (all fish together) of ``repeats`` rollouts."""
    return max(nfish * ctrl.shape[0] / _rollout_clocks(m, state, ctrl, nfish=nfish, nthread=nthread)[0]
               for _ in range(repeats))


def step_rates(*, nstep: int = 5000, repeats: int = 3, python: bool = True) -> dict:
    """Step rates (steps/s, one thread) bare / Python callback / native callback on one model.

    Bare and native runs alternate ``repeats`` times and the best of each is kept (the machine's
    speed drifts between runs); the Python callback, 5x slower, runs once on a fifth of the steps.
    """
    from .. import hydro, native

    m, p, state, ctrl = _rollout_setup(nstep=nstep)
    out = {"integrator": p.integrator, "timestep_s": p.timestep, "hull_forces": p.fluid.hull_forces,
           "native_compile_s": None}
    rates = {"bare": 0.0}
    if python:
        with hydro.installed(m, p, native=False):
            rates["python"] = _rollout_rate(m, state, ctrl[: max(nstep // 5, 200)], repeats=1)
    for _ in range(max(1, int(repeats))):
        rates["bare"] = max(rates["bare"], _rollout_rate(m, state, ctrl, repeats=1))
        if native.available():
            t0 = time.perf_counter()
            with hydro.installed(m, p, native=True):
                if out["native_compile_s"] is None:
                    out["native_compile_s"] = time.perf_counter() - t0
                rates["native"] = max(rates.get("native", 0.0), _rollout_rate(m, state, ctrl, repeats=1))
    out["step_rate"] = rates
    out["ratio"] = {k: v / rates["bare"] for k, v in rates.items() if k != "bare"}
    return out


def _scaling(rounds: list, steps: int) -> dict:
    """Rates and ratios of alternated (1-thread, N-thread) rounds of (wall s, CPU s) doing ``steps`` steps each."""
    one = max(steps / w for (w, _), _ in rounds)
    many = max(steps / w for _, (w, _) in rounds)
    return {"steps_per_s_1": one, "steps_per_s_n": many, "speedup": many / one,
            "speedup_median": float(np.median([w1 / wn for (w1, _), (wn, _) in rounds])),
            "cores_busy": float(np.median([cn / wn for _, (wn, cn) in rounds])),
            "cpu_per_step": float(np.median([cn / c1 for (_, c1), (_, cn) in rounds]))}


def batch_scaling(*, nfish: int | None = None, nthread: int | None = None, nstep: int = 2000,
                  repeats: int = 3) -> dict:
    """Rollout throughput (steps/s, all fish) with the native callback on 1 and N threads, alternated
    ``repeats`` rounds with bare MuJoCo's (the default fish, no callback) on the same threads and fish: the
    best of each, the median of the rounds' ratios, and where the ratio goes.

    ``cores_busy``: the N-thread runs' CPU time over their wall time (N when no thread waits; the median
    round); ``cpu_per_step``: the N-thread run's CPU time over the 1-thread run's for the same work (1 when
    cores running side by side cost each other nothing). In one round, ratio = cores_busy / cpu_per_step x the
    1-thread run's wall over CPU time (1 when its thread never waits). ``bare`` holds the same for bare
    MuJoCo; ``x_bare_1`` / ``x_bare_n``: the callback batch's best steps/s over bare MuJoCo's, on 1 / N threads.
    """
    from .. import hydro, native
    from .. import model as fishmodel

    n = nthread or os.cpu_count() or 1
    nf = nfish or 4 * n
    m, p, state, ctrl = _rollout_setup(nstep=nstep)
    bare = fishmodel.load(p)  # its own model: MuJoCo's fluid step, and no callback installed while it runs
    rounds, bare_rounds = [], []
    for _ in range(repeats):  # interleaved: the machine's speed drifts between runs
        with hydro.installed(m, p, native=native.available()):
            rounds.append((_rollout_clocks(m, state, ctrl, nfish=nf, nthread=1),
                           _rollout_clocks(m, state, ctrl, nfish=nf, nthread=n)))
        bare_rounds.append((_rollout_clocks(bare, state, ctrl, nfish=nf, nthread=1),
                            _rollout_clocks(bare, state, ctrl, nfish=nf, nthread=n)))
    out = {"nfish": nf, "threads": n, **_scaling(rounds, nf * nstep), "bare": _scaling(bare_rounds, nf * nstep)}
    out["x_bare_1"] = out["steps_per_s_1"] / out["bare"]["steps_per_s_1"]
    out["x_bare_n"] = out["steps_per_s_n"] / out["bare"]["steps_per_s_n"]
    return out


def realtime(duration: float = 64.0, repeats: int = 3) -> dict:
    """Real-time factor of the closed loop on P2 (experiments.run_track, compiled loop when numba is there).

    ``factor`` = simulated s / wall s of stepping, the best of ``repeats`` runs (``factors``: all);
    ``setup_s`` is the first run's set-up (installing the native callbacks and loading the compiled
    loop: from numba's cache, or compiled the first time; near 0 when an earlier part of the process
    loaded them) and ``factor_with_setup`` counts it in. ``physics_factor`` is what the physics alone
    gives at that speed, measured between the runs (best of ``repeats``): native-hydrodynamics steps of
    the open-loop gait at P2's speed (0.4 m/s), from a state already swimming, through ``mujoco.rollout``
    (no Python per step). A reference, not a strict bound (another trajectory; ``overhead`` =
    physics_factor / factor - 1 can come out slightly negative). ``bare_factor`` is bare MuJoCo
    (the default fish, no callback, its forward gait through ``mujoco.rollout``) alternated with the
    runs, best of ``repeats``, and ``x_bare`` = factor / bare_factor.
    """
    from .. import hydro, native
    from ..control.speed_map import speed_to_drive
    from ..experiments import run_track

    physics = None
    if native.available():
        import mujoco
        from mujoco import rollout

        from .. import openloop

        m, p, state, _ = _rollout_setup(nstep=1)
        ctrl = openloop.control_rows(m, p, "forward", 12000, amplitude_scale=speed_to_drive(0.4))

        def physics() -> float:
            with hydro.installed(m, p, native=True):
                states, _ = rollout.rollout(m, mujoco.MjData(m), state, ctrl[:4000])
                return _rollout_rate(m, states[0, -1], ctrl[4000:], repeats=1) * p.timestep

    mb, pb, state_b, ctrl_b = _rollout_setup(nstep=5000)  # bare MuJoCo: the default fish, no callback
    factors, physics_rates, bare, setup, wall = [], [], [], None, None
    for _ in range(max(1, int(repeats))):
        res = run_track("p2", duration=duration)
        setup = res.setup_time_s if setup is None else setup
        factors.append(duration / res.wall_time_s)
        wall = res.wall_time_s if wall is None else min(wall, res.wall_time_s)
        bare.append(_rollout_rate(mb, state_b, ctrl_b, repeats=1) * pb.timestep)
        if physics is not None:
            physics_rates.append(physics())
    out = {"mode": "closed-loop P2 (experiments.run_track)", "sim_s": duration, "wall_s": wall, "setup_s": setup,
           "factor": max(factors), "factors": factors, "factor_with_setup": duration / (wall + setup),
           "bare_factor": max(bare), "x_bare": max(factors) / max(bare),
           "x_bare_median": float(np.median([f / b for f, b in zip(factors, bare)]))}
    if physics_rates:
        out["physics_factor"] = max(physics_rates)
        out["overhead"] = out["physics_factor"] / out["factor"] - 1.0
    return out


ENV_ACTION = np.array([1.0, 0.0, 0.0, 0.0])  # the gait at drive 1, no turn, ballast neutral


def env_load(task: str, seconds: float, *, legacy_step: bool = True):
    """The suite's ``task`` (seed 0; ``track`` on P2) with a ``seconds`` time limit, for timing."""
    from .. import tasks

    kw = {"random": 0, **({"path": "p2"} if task == "track" else {})}
    return tasks.load(task, kw, {"time_limit": seconds, "legacy_step": legacy_step})


def env_record(env, nsteps: int):
    """(a copy of the MjData after reset, (nsteps * n_sub, nu) ctrl rows the env applied) of one
    episode of ``nsteps`` ``env.step(ENV_ACTION)``."""
    import copy

    env.reset()
    data0 = copy.copy(env.physics.data.ptr)
    rows = []
    for _ in range(nsteps):
        env.step(ENV_ACTION)
        rows.append(np.array(env.task._plan))
    return data0, np.concatenate(rows)


class Clocks(NamedTuple):
    """Seconds a timed piece of work took: wall (``time.perf_counter``) and this thread's CPU
    (``time.thread_time``: without the time the shared machine gave to other work)."""

    wall: float
    cpu: float


def _clocks() -> tuple[float, float]:
    return time.perf_counter(), time.thread_time()


def _since(start: tuple[float, float]) -> Clocks:
    return Clocks(time.perf_counter() - start[0], time.thread_time() - start[1])


def env_time(env, nsteps: int) -> Clocks:
    """Seconds of ``nsteps`` ``env.step(ENV_ACTION)`` from a reset."""
    env.reset()
    t0 = _clocks()
    for _ in range(nsteps):
        env.step(ENV_ACTION)
    return _since(t0)


def loop_time(m, data0, plan: np.ndarray) -> Clocks:
    """Seconds of one ``mj_step`` per physics step from a copy of data0, ctrl = plan[i] before step i."""
    import copy

    import mujoco

    d = copy.copy(data0)
    ctrl = d.ctrl
    t0 = _clocks()
    for row in plan:
        ctrl[:] = row
        mujoco.mj_step(m, d)
    return _since(t0)


def block_time(m, data0, plan: np.ndarray, n_sub: int) -> Clocks:
    """Seconds of ``native.block.step_rows`` per control step from a copy of data0: the rows of
    ``n_sub`` physics steps and their ``mj_step`` calls in one native call (no Python per physics step).
    The env's default legacy_step order calls ``mj_step2`` + ``mj_step1`` instead: the same work
    (0.98x the time here, measured)."""
    import copy

    from ..native.block import BlockStepper

    d = copy.copy(data0)
    stepper = BlockStepper(m, d, np.arange(m.nu))
    t0 = _clocks()
    for k in range(0, plan.shape[0], n_sub):
        stepper.step(plan[k:k + n_sub], split=False)
    return _since(t0)


def interleaved_time(env, m, data0, plan: np.ndarray, n_sub: int, chunk: int = 10) -> tuple[Clocks, Clocks]:
    """(env, block) seconds: an episode of ``env.step(ENV_ACTION)`` from a reset, and :func:`block_time`'s
    work (the recorded ``plan`` from a copy of data0), timed in turns of ``chunk`` control steps each, so
    that the two meet the same moments of this shared machine, whose speed changes within a second."""
    import copy

    from ..native.block import BlockStepper

    stepper = BlockStepper(m, copy.copy(data0), np.arange(m.nu))
    nsteps = plan.shape[0] // n_sub
    env.reset()
    spent = np.zeros(4)  # env wall, env CPU, block wall, block CPU (s)
    for c in range(0, nsteps, chunk):
        stop = min(c + chunk, nsteps)
        t0 = _clocks()
        for _ in range(c, stop):
            env.step(ENV_ACTION)
        t1 = _clocks()
        for k in range(c * n_sub, stop * n_sub, n_sub):
            stepper.step(plan[k:k + n_sub], split=False)
        t2 = _clocks()
        spent += (t1[0] - t0[0], t1[1] - t0[1], t2[0] - t1[0], t2[1] - t1[1])
    return Clocks(spent[0], spent[1]), Clocks(spent[2], spent[3])


class EnvSetup(NamedTuple):
    """What the env's timings share: the model, physics steps per control step, control steps per
    episode, and the recorded episode (:func:`env_record`)."""

    m: object
    n_sub: int
    nsteps: int
    data0: object
    plan: np.ndarray


def env_setup(env, seconds: float) -> EnvSetup:
    """:class:`EnvSetup` of ``seconds`` of ``env``: one episode of ``ENV_ACTION`` recorded."""
    m = env.physics.model.ptr
    n_sub = int(round(env.control_timestep() / m.opt.timestep))
    nsteps = int(round(seconds / env.control_timestep()))
    return EnvSetup(m, n_sub, nsteps, *env_record(env, nsteps))


def env_rounds(env, setup: EnvSetup, repeats: int, extra=None) -> list[dict]:
    """``repeats`` alternating rounds of the env and its physics alone: per round, Clocks of
    ``"env"`` (:func:`env_time`) and ``"loop"`` (:func:`loop_time`), and where numba imports ``"block"``
    (:func:`block_time`) and ``"turns"`` ((env, block) of :func:`interleaved_time`); ``extra(round)``
    may add its own entries."""
    from .. import native

    m, n_sub, nsteps, data0, plan = setup
    rounds = []
    for _ in range(max(1, int(repeats))):
        r = {"env": env_time(env, nsteps), "loop": loop_time(m, data0, plan)}
        if native.available():
            r["block"] = block_time(m, data0, plan, n_sub)
            r["turns"] = interleaved_time(env, m, data0, plan, n_sub)
        if extra is not None:
            extra(r)
        rounds.append(r)
    return rounds


def env_rate(task: str = "swim", seconds: float = 3.0, repeats: int = 3) -> dict:
    """The dm-control env's step rate with a fixed action against its physics' own.

    The env (``tasks.load(task)``) steps ``seconds`` of ``ENV_ACTION``; its physics alone steps the
    same model, hydrodynamics and control rows, from the state of the recording's reset (the env's
    own resets draw their start afresh, a few mm away: the same work), for the same
    simulated time, once in a Python loop of ``mj_step`` and once as one ``native.block.step_rows``
    call per control step (``block``: the env's own stepper without the env). Rounds alternate
    (:func:`env_rounds`); medians of the per-round ratios env / physics (= physics time / env time,
    the same simulated time), by the wall clock (``ratio``) and by this thread's CPU clock
    (``ratio_cpu``). ``turns``: env / ``block`` timed in turns of 10 control steps
    (:func:`interleaved_time`), the steadiest of the three.
    """
    import statistics

    env = env_load(task, seconds)
    try:
        setup = env_setup(env, seconds)
        rounds = env_rounds(env, setup, repeats)
    finally:
        env.close()
    nsteps, n_sub = setup.nsteps, setup.n_sub
    env_s = statistics.median(r["env"].wall for r in rounds)
    kinds = [k for k in rounds[0] if k not in ("env", "turns")]
    out = {"task": task, "sim_s": seconds, "n_sub": n_sub, "env_steps_per_s": nsteps / env_s,
           "physics_steps_per_s": {k: nsteps * n_sub / statistics.median(r[k].wall for r in rounds) for k in kinds}}
    out["ratio"] = {k: statistics.median(r[k].wall / r["env"].wall for r in rounds) for k in kinds}
    out["ratio_cpu"] = {k: statistics.median(r[k].cpu / r["env"].cpu for r in rounds) for k in kinds}
    if "turns" in rounds[0]:
        out["ratio"]["turns"] = statistics.median(r["turns"][1].wall / r["turns"][0].wall for r in rounds)
        out["ratio_cpu"]["turns"] = statistics.median(r["turns"][1].cpu / r["turns"][0].cpu for r in rounds)
    return out


def frame_time(nframes: int = 20) -> dict:
    """ms per 640x480 frame, or {"skipped": reason}."""
    try:
        from ..render import FrameRenderer
    except ImportError as exc:
        return {"skipped": f"robofish_mj.render not available ({exc})"}
    import mujoco

    from .. import model as fishmodel

    m = fishmodel.load()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    try:
        with FrameRenderer(m, width=640, height=480) as r:
            r.render(d)
            t0 = time.perf_counter()
            for _ in range(nframes):
                r.render(d)
            return {"ms_per_frame": 1e3 * (time.perf_counter() - t0) / nframes, "size": [640, 480]}
    except Exception as exc:  # noqa: BLE001 - any GL failure is reported, not fatal
        return {"skipped": f"no OpenGL context ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"}


def register(subparsers) -> None:
    parser = subparsers.add_parser("bench", help="step rates, real-time factor, batch scaling, env rate, frame time",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--quick", action="store_true", help="shorter runs (noisier numbers)")
    parser.add_argument("--threads", type=_common.ranged_int("--threads", 1, 1024), default=None,
                        help="threads for the batch scaling (default: all cores)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    quick = args.quick
    res = {"machine": machine()}
    res.update(step_rates(nstep=2000 if quick else 5000, repeats=2 if quick else 3))
    res["realtime"] = realtime(10.0 if quick else 64.0, repeats=1 if quick else 3)
    res["batch"] = batch_scaling(nthread=args.threads, nstep=1000 if quick else 2000)
    res["env"] = env_rate("swim", 1.0 if quick else 3.0, repeats=2 if quick else 3)
    res["render"] = frame_time(5 if quick else 20)
    if args.json:
        _common.print_json(res)
        return 0
    mc = res["machine"]
    print(f"machine: {mc['cpu']}, {mc['cores']} cores; {res['integrator']}, dt = {res['timestep_s'] * 1e3:g} ms; "
          f"hull fluid forces from the {res['hull_forces']} (bare MuJoCo: its own fluid step)")
    sr, ratio = res["step_rate"], res["ratio"]
    print(f"step rate, bare MuJoCo:          {sr['bare']:9.0f} steps/s")
    if "python" in sr:
        print(f"step rate, Python hydrodynamics: {sr['python']:9.0f} steps/s  ({ratio['python']:.2f}x bare)")
    if "native" in sr:
        print(f"step rate, native hydrodynamics: {sr['native']:9.0f} steps/s  ({ratio['native']:.2f}x bare; "
              f"install {res['native_compile_s']:.2f} s: numba cache load, or compile the first time)")
    else:
        print("step rate, native hydrodynamics: skipped (numba not installed)")
    rt = res["realtime"]
    print(f"real-time factor, {rt['mode']}: {rt['factor']:.1f}x, best of {len(rt['factors'])} "
          f"({rt['sim_s']:g} s in {rt['wall_s']:.2f} s; "
          f"{rt['factor_with_setup']:.1f}x with the {rt['setup_s']:.2f} s set-up)")
    print(f"  = {rt['x_bare']:.2f}x bare MuJoCo, best of each ({rt['bare_factor']:.1f}x real time: the default fish, "
          f"no callback, alternated with the runs); median of the runs' own ratios {rt['x_bare_median']:.2f}x")
    if "physics_factor" in rt:
        print(f"  physics alone at P2's speed: {rt['physics_factor']:.1f}x real time "
              f"(the closed loop's control: {100 * rt['overhead']:+.0f} % on top)")
    b = res["batch"]
    for label, r in ((f"batch of {b['nfish']} fish", b), ("  bare MuJoCo, the same rounds", b["bare"])):
        print(f"{label}: {r['steps_per_s_1']:.0f} steps/s on 1 thread, {r['steps_per_s_n']:.0f} on {b['threads']} "
              f"({r['speedup']:.2f}x best of each; median of the rounds' ratios {r['speedup_median']:.2f}x: "
              f"{r['cores_busy']:.2f} cores busy, each step {r['cpu_per_step']:.2f}x the CPU time it takes alone)")
    print(f"  the batch at {b['x_bare_1']:.2f}x bare MuJoCo's steps/s on 1 thread, {b['x_bare_n']:.2f}x on {b['threads']}")
    e = res["env"]
    how = {"loop": "per step in Python", "block": "in native blocks", "turns": "in native blocks, timed in turns"}
    physics = ", ".join(f"{e['ratio'][k]:.2f}x ({e['ratio_cpu'][k]:.2f}x by the CPU clock) its physics stepped "
                        f"{how[k]}" + (f" ({e['physics_steps_per_s'][k]:.0f} steps/s)" if k in e["physics_steps_per_s"]
                                       else "") for k in e["ratio"])
    print(f"dm-control env ({e['task']}, fixed action): {e['env_steps_per_s']:.0f} env steps/s of {e['n_sub']} "
          f"physics steps; {physics}")
    r = res["render"]
    print(f"frame time 640x480: {r['ms_per_frame']:.1f} ms" if "ms_per_frame" in r else f"frame time: skipped ({r['skipped']})")
    return 0
