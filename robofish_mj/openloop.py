"""Open-loop swims on the MuJoCo model, one fish or many: the runs behind ``robofish swim``.

A gait (robofish_mj.gait) drives the tail; the hydrodynamics are installed for the run; the
result is a :class:`robofish_mj.trajectory.Trajectory` in the paper's NED frames.

* :func:`simulate` - one fish: a batch of one through :func:`simulate_batch` (``mujoco.rollout``),
  or (``stepped=True``, RK4, or to name a blow-up's time) stepped one physics step at a time by
  :class:`OpenLoop` on the plant (``robofish_mj.plant``). The two give the same trajectory to
  the bit (tests/test_openloop.py).
* :func:`simulate_batch` - many fish at once, each with its own params, gait and amplitude scale;
  fish with equal params share one compiled model.

Controls are the open-loop tail controls of :func:`tail_controls`, evaluated at the end of
each step and precomputed for every step (:func:`control_rows`); the rollout
integrates all fish across ``nthread`` threads (the native callback runs
without the GIL; the Python callback would serialise them, so the Python path
runs on one thread).

Read-outs. ``mujoco.rollout`` returns the physics state after every step,
``state`` of shape (nbatch, nstep, nstate) with nstate =
``mj_stateSize(m, mjSTATE_FULLPHYSICS)`` (time, qpos, qvel, act, ...), and the
sensor values of every step, ``sensordata`` (nbatch, nstep, nsensordata). A sample
is what :class:`OpenLoop` reads after ``mj_step``: time and qpos of the state after
the step, and the sensors of the step's forward pass at the state before it
(:meth:`robofish_mj.plant.FishState.from_sensors`: pose, velocities and the fin's
trailing edge in NED). So positions and velocities lag time and joint angles by one
step, in both paths. Fin thrust (the callback's read-out) and actuator power are not
sensors: they come from that forward pass, recomputed on an MjData set to the state
before the step. Memory: nbatch x CHUNK_STEPS x (nstate + nsensordata + nu) x 8 bytes
for a chunk's states, sensors and controls (26 + 16 + 8 = 50 doubles a step for this
model: 20 fish, 10 000 steps = 80 MB),
plus the recorded samples.

Cost of transport (dimensionless): CoT = P / (m g U), P the mean over the
summary window of the net mechanical power of the tail actuators,
sum_i tau_i qdot_i (W; negative work counts as recovered), m the fish's mass,
g gravity and U the surge speed (m/s); inf when U <= 0.
"""

from __future__ import annotations

import math
import os
import time
from contextlib import ExitStack
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import gait as gaits
from . import hydro
from . import model as fishmodel
from . import taildrive
from .params import DEFAULT, FishParams, check_int, check_range
from .plant import MAX_QVEL, DivergenceError, FishState, Plant
from .plant import warning_names as plant_warnings
from .trajectory import Trajectory

__all__ = [
    "GAITS",
    "OpenLoop",
    "open_loop_controls",
    "control_rows",
    "simulate",
    "simulate_batch",
    "tail_controls",
    "DivergenceError",
    "FishRun",
    "fish_mass",
    "head_yaw_rms_deg",
    "max_abs_joint_deg",
    "failed_summary",
    "FAILED_KEYS",
    "batch_inputs",
    "CHUNK_STEPS",
    "PROGRESS_STEPS",
]

GAITS = gaits.PATTERNS + tuple(gaits.SHAPED) + gaits.SCHEDULES
CHUNK_STEPS = 10_000  # physics steps per rollout call of simulate_batch (bounds the memory of its states)
PROGRESS_STEPS = 1000  # physics steps per rollout call when progress is reported


def tail_controls(t, params: FishParams, pattern: str, *, amplitude_scale: float = 1.0, bias: float | None = None):
    """Actuator controls of the tail drive at time(s) t at the gait's own frequency: (servo (…,3), motor (…,3)).

    ``pattern`` is one of gait.PATTERNS or a shaped gait (``wave``: the fitted
    body wave, servo drive only). The unused drive gets zeros. ``bias``
    defaults to the pattern's turning bias (rad). The drive is
    :func:`robofish_mj.taildrive.tail_drive` at phase 2 pi f t.
    """
    check_range("amplitude_scale", amplitude_scale, 0.0, 5.0)
    pname = gaits.SHAPED.get(pattern, (pattern, "sine"))[0]
    b = gaits.pattern_drive(pname, params.gait)[1] if bias is None else bias
    check_range("bias", b, -math.pi / 2, math.pi / 2, unit="rad")
    drive = taildrive.tail_drive(params, pattern)
    t = np.asarray(t, dtype=float)
    omega = 2.0 * math.pi * params.gait.frequency
    ctrl = drive.controls(omega * t, omega, t, amplitude_scale, b)
    return ctrl[..., :3], ctrl[..., 3:]


def open_loop_controls(params: FishParams, gait: str, t, *, amplitude_scale: float = 1.0):
    """Servo and motor controls, each (n, 3), of an open-loop gait at times t (s), shape (n,).

    ``gait`` is a pattern, a shaped gait (``wave``) or ``paper`` (D14 schedule);
    ``amplitude_scale`` multiplies the tail-beat amplitude (-).
    """
    if gait not in GAITS:
        raise ValueError(f"gait must be one of {', '.join(GAITS)}; got {gait!r}")
    t = np.asarray(t, dtype=float)
    kw = {"amplitude_scale": amplitude_scale}
    if gait != "paper":
        return tail_controls(t, params, gait, **kw)
    servo, motor = np.zeros(t.shape + (3,)), np.zeros(t.shape + (3,))
    patterns = np.array([gaits.paper_schedule(float(tt)) for tt in t])
    for pat in gaits.PATTERNS:
        mask = patterns == pat
        if mask.any():
            servo[mask], motor[mask] = tail_controls(t[mask], params, pat, **kw)
    # Blend each switch (e.g. +15 deg -> -15 deg of bias at 50 s) over the gait's ramp time, so
    # the servos are not slammed (an instant switch gave a 0.75 N thrust spike).
    rt = params.gait.ramp_time
    for (ts, _), (_, old) in zip(gaits.PAPER_SCHEDULE[1:], gaits.PAPER_SCHEDULE[:-1]):
        sel = (t >= ts) & (t < ts + rt)
        if rt > 0 and sel.any():
            w = gaits.ramp(t[sel] - ts, rt)[0][:, None]
            s_old, m_old = tail_controls(t[sel], params, old, **kw)
            servo[sel] = (1.0 - w) * s_old + w * servo[sel]
            motor[sel] = (1.0 - w) * m_old + w * motor[sel]
    return servo, motor


class OpenLoop:
    """An open-loop swim from rest, stepped one physics step at a time.

    Use as a context manager (it installs the hydrodynamics for its model).
    ``step()`` advances one step; ``advance_to(t)`` steps until simulated time t;
    functions in ``on_step`` are called after every step with this object (the
    recorder of :func:`simulate`'s stepped path is one).

    Attributes:
        model, data: the MjModel and MjData.
        hydro: the installed :class:`robofish_mj.hydro.Hydro` (inside the block).
        nstep: steps in ``duration``.  i: steps done.
    """

    def __init__(self, params: FishParams | None = None, *, gait: str = "forward", duration: float = 20.0,
                 native: bool = True):
        self.params = p = params or DEFAULT
        if gait not in GAITS:
            raise ValueError(f"gait must be one of {', '.join(GAITS)}; got {gait!r}")
        self.gait = gait
        self.duration = check_range("duration", duration, 0.0, 3600.0, lo_open=True, unit="s")
        self.plant = Plant(p, native=native)
        self.model, self.data = self.plant.model, self.plant.data
        self.reader = self.plant.state
        self.dt = self.plant.dt
        self.nstep = int(round(self.duration / self.dt))
        # control held over each step, evaluated at its end
        self.servo, self.motor = open_loop_controls(p, gait, (np.arange(self.nstep) + 1) * self.dt)
        self._servo_ids, self._motor_ids = list(self.reader.ids.servos), list(self.reader.ids.motors)
        self.i = 0
        self.on_step: list[Callable[["OpenLoop"], None]] = []
        self.hydro = None

    def __enter__(self) -> "OpenLoop":
        self.hydro = self.plant.__enter__().hydro
        self.plant.forward()
        return self

    def __exit__(self, *exc) -> None:
        self.plant.__exit__(*exc)

    @property
    def done(self) -> bool:
        return self.i >= self.nstep

    def step(self) -> None:
        """One physics step with the gait's controls; raises DivergenceError on blow-up."""
        d = self.data
        d.ctrl[self._servo_ids] = self.servo[self.i]
        d.ctrl[self._motor_ids] = self.motor[self.i]
        self.plant.step()
        self.i += 1
        if self.i == self.nstep:
            self.plant.check()
        for f in self.on_step:
            f(self)

    def advance_to(self, t: float) -> None:
        """Step until simulated time t (s) or the end of the run."""
        while self.i < self.nstep and self.data.time < t - 0.5 * self.dt:
            self.step()

    def finish(self) -> None:
        """Step to the end of the run."""
        while self.i < self.nstep:
            self.step()


class _Record:
    """The recorded samples of one open-loop swim: time, qpos and the model's sensors (read out in NED
    at the end, :meth:`robofish_mj.plant.FishState.from_sensors`), fin thrust and tail power per sample."""

    def __init__(self, model, params: FishParams, nsample: int) -> None:
        self.params, self.reader, self.k = params, FishState(model), 0
        ids = self.reader.ids
        self.acts = list(ids.servos) + list(ids.motors)
        n = nsample
        self.t, self.thrust, self.power = np.zeros(n), np.zeros(n), np.zeros(n)
        self.qpos, self.sensors = np.zeros((n, model.nq)), np.zeros((n, model.nsensordata))

    def forces(self, k: int, data, hydro_last) -> None:
        """Sample k's fin thrust (N) and net tail-actuator power (W) from the step's forward pass."""
        self.thrust[k] = hydro_last[6]
        self.power[k] = float(np.dot(data.actuator_force[self.acts], data.actuator_velocity[self.acts]))

    def state(self, k: int, t: float, qpos: np.ndarray, sensordata: np.ndarray) -> None:
        """Sample k: the time (s), qpos and sensordata after a step (MjData's, or a rollout's)."""
        self.t[k], self.qpos[k], self.sensors[k] = t, qpos, sensordata
        self.k = max(self.k, k + 1)

    def trajectory(self, *, limiter: float, wall_s: float = 0.0) -> Trajectory:
        """The samples taken so far as a Trajectory (yaw unwrapped); ``extra`` holds ballast, power_W and
        limiter_active_fraction (``limiter``)."""
        k, ids = self.k, self.reader.ids
        s = self.reader.from_sensors(self.sensors[:k])
        s.euler[:, 2] = np.unwrap(s.euler[:, 2])
        qpos = self.qpos[:k]
        return Trajectory(
            t=self.t[:k], position_ned=s.position, euler_ned=s.euler, velocity_body=s.velocity,
            joint_angles=qpos[:, list(ids.chain_qpos)], fin_thrust=self.thrust[:k], tail_tip_ned=s.tail_tip,
            frequency=self.params.gait.frequency, wall_time_s=wall_s, model="mujoco", qpos=qpos,
            extra={"ballast": qpos[:, list(ids.ballast_qpos)], "power_W": self.power[:k],
                   "limiter_active_fraction": limiter},
            **fishmodel.snout_geometry(self.params),
        )


class _Recorder:
    """Samples an OpenLoop into a :class:`_Record` every ``every`` steps (an ``on_step`` function)."""

    def __init__(self, run: OpenLoop, every: int, progress):
        self.every, self.progress = every, progress
        self.record = _Record(run.model, run.params, run.nstep // every + 1)

    def sample(self, run: OpenLoop) -> None:
        k = run.i // self.every
        d = run.data
        self.record.forces(k, d, run.hydro.last)
        self.record.state(k, d.time, d.qpos, d.sensordata)

    def __call__(self, run: OpenLoop) -> None:
        if run.i % self.every == 0:
            self.sample(run)
            if self.progress is not None and run.i % 1000 == 0:
                self.progress(run.data.time)

    def trajectory(self, run: OpenLoop, wall: float) -> Trajectory:
        return self.record.trajectory(limiter=run.hydro.limiter_active_fraction(), wall_s=wall)


def simulate(
    params: FishParams | None = None,
    *,
    gait: str = "forward",
    duration: float = 20.0,
    progress: Callable[[float], None] | None = None,
    record_every: int = 1,
    stepped: bool = False,
    native: bool = True,
) -> Trajectory:
    """Swim open loop from rest and record the run.

    Args:
        params: the fish (default DEFAULT); ``params.servo.drive`` picks servo or raw torque.
        gait: "none", "forward", "ccw", "cw", "wave" or "paper" (the 80 s schedule of Fig. 11, D14).
        duration: simulated time (s), 0 < duration <= 3600.
        progress: called with the simulated time (s) now and then.
        record_every: keep every k-th step in the trajectory.
        stepped: True = step an :class:`OpenLoop` one ``mj_step`` at a time (the same trajectory
            to the bit); False (default) = a batch of one (:func:`simulate_batch`). RK4 is always
            stepped, and a swim that diverges is rerun stepped, to name the step's time and MuJoCo's cause.
        native: the hydrodynamics path, as for ``hydro.installed`` (True = compiled where numba imports).

    Returns:
        Trajectory (model="mujoco"); ``extra`` holds "ballast" (n, 2) and "limiter_active_fraction".

    Raises:
        ValueError: unknown gait or bad duration.
        DivergenceError: if the state blows up.
    """
    record_every = check_int("record_every", record_every, 1)
    if params is not None and not isinstance(params, FishParams):
        raise ValueError(f"params must be robofish_mj.params.FishParams (one fish; simulate_batch takes many), "
                         f"got {type(params).__name__}")
    # RK4: the stepped path reads the derived quantities of the last Runge-Kutta stage, the rollout
    # reader those of the state (up to 0.3 % apart in the summaries), so RK4 keeps the stepped path.
    if not stepped and (params or DEFAULT).integrator != "RK4":
        run = simulate_batch(params, gaits=gait, duration=duration, nthread=1, record_every=record_every,
                             native=native, progress=progress, errors="record")[0]
        if run.error is None:
            return run.trajectory
        # it diverged: the stepped swim below raises with the step's time and MuJoCo's cause
    run = OpenLoop(params, gait=gait, duration=duration, native=native)
    rec = _Recorder(run, record_every, progress)
    wall0 = time.perf_counter()
    with run:
        rec.sample(run)
        run.on_step.append(rec)
        run.finish()
    return rec.trajectory(run, time.perf_counter() - wall0)


# The metrics of a summary that are NaN for a fish that diverged (errors="record").
FAILED_KEYS = (
    "surge_speed_mps", "mean_speed_mps", "mean_thrust_N", "strouhal", "tail_amplitude_m", "mean_power_W",
    "cost_of_transport", "max_abs_roll_deg", "max_abs_pitch_deg", "head_yaw_rms_deg", "max_abs_joint_deg",
)


@dataclass
class FishRun:
    """One fish of a batch.

    Attributes:
        params: its FishParams.
        gait: gait name (GAITS).
        amplitude_scale: multiplies the gait's joint amplitudes (-).
        trajectory: the NED trajectory (None if it diverged and errors="record").
        summary: ``Trajectory.summary()`` plus "mean_power_W" (net tail-actuator
            power), "cost_of_transport" (-), "mass_kg", "head_yaw_rms_deg"
            (:func:`head_yaw_rms_deg`) and "max_abs_joint_deg"
            (:func:`max_abs_joint_deg`); NaN metrics (FAILED_KEYS) if it diverged.
        power: net tail-actuator power per sample (W), (n,).
        error: why it failed (errors="record"), else None.
    """

    params: FishParams
    gait: str
    amplitude_scale: float
    trajectory: Trajectory | None = None
    summary: dict = field(default_factory=dict)
    power: np.ndarray | None = None
    error: str | None = None


def fish_mass(params: FishParams) -> float:
    """Total mass of the fish (kg), ballasts included."""
    return fishmodel.derive(params).total_mass


def control_rows(model, params: FishParams, gait: str, nstep: int, *, amplitude_scale: float = 1.0,
                 first: int = 0) -> np.ndarray:
    """Controls of every actuator for ``nstep`` steps, as :class:`OpenLoop` applies them.

    The control of step i (counted from ``first``) is evaluated at its end, t = (first + i + 1) dt;
    ballast controls stay 0 (the rest keyframe).

    Returns:
        (nstep, nu) array.
    """
    ids = fishmodel.ids(model)
    t_ctrl = (np.arange(nstep) + first + 1) * model.opt.timestep
    servo, motor = open_loop_controls(params, gait, t_ctrl, amplitude_scale=amplitude_scale)
    ctrl = np.zeros((nstep, model.nu))
    ctrl[:, list(ids.servos)] = servo
    ctrl[:, list(ids.motors)] = motor
    return ctrl


def _broadcast(name: str, value, n: int) -> list:
    seq = list(value) if isinstance(value, (list, tuple)) else [value]
    if len(seq) == 1:
        return seq * n
    if len(seq) != n:
        raise ValueError(f"{name} has {len(seq)} entries; allowed: 1 or the batch size {n}")
    return seq


def batch_inputs(params, gaits, amplitude_scales, duration, record_every, errors) -> tuple[list, list, list, float]:
    """Check and broadcast :func:`simulate_batch`'s inputs (shared by every batch backend).

    Returns:
        (params, gaits, amplitude_scales, duration): three lists of the batch size and the duration (s).

    Raises:
        ValueError: what is wrong and what is allowed.
    """
    plist = params if isinstance(params, (list, tuple)) else [params]
    plist = [p or DEFAULT for p in plist]
    for p in plist:
        if not isinstance(p, FishParams):
            raise ValueError(f"params must be robofish_mj.params.FishParams, got {type(p).__name__}")
    glist = gaits if isinstance(gaits, (list, tuple)) else [gaits]
    alist = amplitude_scales if isinstance(amplitude_scales, (list, tuple)) else [amplitude_scales]
    nbatch = max(len(plist), len(glist), len(alist))
    if nbatch < 1:
        raise ValueError("the batch is empty: give at least one params, gait and amplitude scale")
    plist, glist, alist = (_broadcast(n, v, nbatch) for n, v in (("params", plist), ("gaits", glist), ("amplitude_scales", alist)))
    for g in glist:
        if g not in GAITS:
            raise ValueError(f"gait must be one of {', '.join(GAITS)}; got {g!r}")
    alist = [check_range("amplitude_scale", a, 0.0, 5.0) for a in alist]
    duration = check_range("duration", duration, 0.0, 3600.0, lo_open=True, unit="s")
    if not (isinstance(record_every, int) and record_every >= 1):
        raise ValueError(f"record_every must be an integer >= 1, got {record_every!r}")
    if errors not in ("raise", "record"):
        raise ValueError(f"errors must be 'raise' or 'record', got {errors!r}")
    dts = {p.timestep for p in plist}
    if len(dts) != 1:
        raise ValueError(f"all fish of a batch need the same timestep, got {sorted(dts)} s")
    return plist, glist, alist, duration


def simulate_batch(
    params: FishParams | list | tuple | None = None,
    *,
    gaits: str | list | tuple = "forward",
    amplitude_scales: float | list | tuple = 1.0,
    duration: float = 20.0,
    nthread: int | None = None,
    record_every: int = 1,
    native: bool = True,
    errors: str = "raise",
    progress: Callable[[float], None] | None = None,
) -> list[FishRun]:
    """Swim a batch of fish open loop from rest, in parallel.

    The batch size nbatch is the longest of ``params``, ``gaits`` and
    ``amplitude_scales``; each of them is one value (shared) or nbatch values.

    Args:
        params: FishParams or a sequence of them (default DEFAULT).
        gaits: gait name(s) from GAITS.
        amplitude_scales: joint-amplitude scale(s) (-), in [0, 5].
        duration: simulated time (s) of every fish, 0 < duration <= 3600.
        nthread: rollout threads (default os.cpu_count(); 1 for the Python path).
        record_every: keep every k-th step in the trajectories (summaries use them).
        native: as for ``hydro.installed`` (True = compiled where numba imports).
        errors: "raise" (DivergenceError on the first fish that blows up) or
            "record" (that fish gets ``error`` set and NaN summaries).
        progress: called with the simulated time (s) every PROGRESS_STEPS steps (the rollout then runs
            in chunks of that many steps).

    The rollout runs in chunks of CHUNK_STEPS steps, each from the states the last one
    ended in, and each chunk is read out before the next, so memory stays bounded by one
    chunk whatever the duration. The constraint solver's warm start restarts at a chunk
    boundary (MuJoCo's rollout returns no warm start), which differs from one long rollout
    at round-off only, and only while a joint sits on its limit.

    Returns:
        nbatch :class:`FishRun`, in input order; ``trajectory.extra["limiter_active_fraction"]``
        counts the rollout's callback evaluations of the fish's model (fish with equal params share it).

    Raises:
        ValueError: bad sizes, gaits or ranges.
        DivergenceError: a fish blew up (errors="raise").
    """
    import mujoco
    from mujoco import rollout

    plist, glist, alist, duration = batch_inputs(params, gaits, amplitude_scales, duration, record_every, errors)
    nbatch = len(plist)

    # one model per distinct params (compiled before the callback is installed)
    models: dict = {}
    keys = []
    for p in plist:
        key = p if _hashable(p) else id(p)
        if key not in models:
            models[key] = (fishmodel.load(p), p)
        keys.append(key)
    m0 = models[keys[0]][0]
    nstep = int(round(duration / m0.opt.timestep))
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(m0, spec)
    init = np.zeros((nbatch, nstate))
    for i, key in enumerate(keys):
        m, p = models[key]
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        mujoco.mj_getState(m, d, init[i], spec)

    with ExitStack() as stack:
        hyd = {key: stack.enter_context(hydro.installed(m, p, native=native)) for key, (m, p) in models.items()}
        all_native = all(h.native for h in hyd.values())
        nth = 1 if not all_native else (nthread or os.cpu_count() or 1)
        nth = max(1, min(int(nth), nbatch))
        datas = [mujoco.MjData(m0) for _ in range(nth)]
        readers = [_Samples(models[key][0], models[key][1], hyd[key], nstep, record_every, init[i])
                   for i, key in enumerate(keys)]
        counts = {key: np.zeros(2) for key in models}  # limiter counters of the rollout's evaluations
        failed: dict = {}
        wall_roll = 0.0
        prev = init.copy()
        chunk = CHUNK_STEPS if progress is None else PROGRESS_STEPS
        for c0 in range(0, nstep, chunk):
            n = min(chunk, nstep - c0)
            ctrl = np.stack([control_rows(models[key][0], models[key][1], g, n, amplitude_scale=a, first=c0)
                             for key, g, a in zip(keys, glist, alist)])
            before = {key: h.last[11:13].copy() for key, h in hyd.items()}
            wall0 = time.perf_counter()
            state, sensors = rollout.rollout([models[k][0] for k in keys], datas if nth > 1 else datas[0], prev, ctrl)
            wall_roll += time.perf_counter() - wall0
            for key, h in hyd.items():
                h.check()
                counts[key] += h.last[11:13] - before[key]
            warned = plant_warnings(datas[0]) if nbatch == 1 else []  # one fish, one data: its warnings
            for i, key in enumerate(keys):
                if i in failed:
                    continue
                try:
                    if warned:
                        raise DivergenceError(f"simulation diverged between t = {c0 * m0.opt.timestep:.3f} and "
                                              f"{(c0 + n) * m0.opt.timestep:.3f} s: MuJoCo warned {', '.join(warned)}")
                    _check_states(state[i], models[key][0], c0)
                    readers[i].add(state[i], sensors[i], ctrl[i], c0, prev[i])
                except DivergenceError as exc:
                    if errors == "raise":
                        raise DivergenceError(f"fish {i} (gait {glist[i]}, amplitude x{alist[i]:g}): {exc}") from None
                    failed[i] = str(exc)
            prev = state[:, -1].copy()
            if progress is not None:
                progress((c0 + n) * m0.opt.timestep)
        runs = []
        for i, (key, g, a) in enumerate(zip(keys, glist, alist)):
            p = models[key][1]
            run = FishRun(params=p, gait=g, amplitude_scale=a)
            if i in failed:
                run.error, run.summary = failed[i], failed_summary()
            else:
                n_eval, n_cap = counts[key]
                traj, power = readers[i].trajectory(limiter=float(n_cap / n_eval) if n_eval > 0 else math.nan)
                traj.wall_time_s = wall_roll / nbatch
                run.trajectory, run.power = traj, power
                run.summary = _summary(traj, power, p)
            runs.append(run)
    return runs


def _hashable(p) -> bool:
    try:
        hash(p)
        return True
    except TypeError:
        return False


def _check_states(states: np.ndarray, m, first: int = 0) -> None:
    """DivergenceError ("simulation diverged at t = T s: CAUSE", T the step's time) if a rollout state
    (n, nstate) of steps first+1 .. first+n is non-finite, huge, or MuJoCo reset it (time went back)."""
    nq, nv = m.nq, m.nv
    dt = m.opt.timestep
    t = states[:, 0]
    expected = (np.arange(states.shape[0]) + first + 1) * dt
    bad = ~np.all(np.isfinite(states), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise DivergenceError(f"simulation diverged at t = {expected[k]:.3f} s: state is NaN/inf")
    qvel = states[:, 1 + nq:1 + nq + nv]
    big = np.max(np.abs(qvel), axis=1) > MAX_QVEL
    if big.any():
        k = int(np.argmax(big))
        raise DivergenceError(f"simulation diverged at t = {expected[k]:.3f} s: |qvel| = "
                              f"{np.max(np.abs(qvel[k])):.3g} > {MAX_QVEL:g}")
    off = np.abs(t - expected) > 0.5 * dt
    if off.any():
        k = int(np.argmax(off))
        raise DivergenceError(f"simulation diverged at t = {expected[k]:.3f} s: MuJoCo reset the state")


class _Samples:
    """The trajectory and actuator power of one fish, read out of its rollout states chunk by chunk
    (see the module doc for the MjData each sample is read from)."""

    def __init__(self, m, p, h, nstep: int, every: int, init: np.ndarray) -> None:
        import mujoco

        self.m, self.h, self.every = m, h, every
        self.d = mujoco.MjData(m)
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.record = _Record(m, p, nstep // every + 1)
        # sample 0: the state at rest after the first mj_forward (keyframe controls: 0)
        self._sample(0, init, np.zeros(m.nu), None, None)

    def _sample(self, k, before, u, after, sensors) -> None:
        # The sample OpenLoop records after mj_step: fin thrust and actuator power from the step's
        # forward pass at the state before it (recomputed here: the callback's read-out is not a
        # sensor), the sensors of that pass (the rollout returns them) and time and qpos of the state
        # after it. Sample 0 (``after`` None) is the state at rest after the first mj_forward.
        import mujoco

        m, d, h = self.m, self.d, self.h
        mujoco.mj_setState(m, d, before, self.spec)
        d.ctrl[:] = u
        mujoco.mj_forward(m, d)
        h.check()
        self.record.forces(k, d, h.last)
        if after is None:
            self.record.state(k, d.time, d.qpos, d.sensordata)
        else:  # mjSTATE_FULLPHYSICS begins with time, then qpos
            self.record.state(k, after[0], after[1:1 + m.nq], sensors)

    def add(self, states: np.ndarray, sensors: np.ndarray, ctrl: np.ndarray, first: int, prev: np.ndarray) -> None:
        """Samples of the steps first+1 .. first+n (states, sensordata and controls: (n, nstate),
        (n, nsensordata) and (n, nu)); ``prev`` is the state before them."""
        e = self.every
        for s in range((first // e + 1) * e, first + states.shape[0] + 1, e):
            j = s - first  # 1-based step within the chunk
            self._sample(s // e, prev if j == 1 else states[j - 2], ctrl[j - 1], states[j - 1], sensors[j - 1])

    def trajectory(self, *, limiter: float) -> tuple[Trajectory, np.ndarray]:
        traj = self.record.trajectory(limiter=limiter)
        return traj, traj.extra["power_W"]


def failed_summary() -> dict:
    """The summary of a fish that did not finish: NaN for every metric of FAILED_KEYS."""
    return {k: math.nan for k in FAILED_KEYS}


def head_yaw_rms_deg(traj: Trajectory) -> float:
    """Head yaw oscillation (deg): RMS of the head's yaw about its least-squares line.

    Over the summary window (second half, whole tail beats); the line takes out
    a steady turn, so what is left is the recoil wobble a head camera sees. 0
    for a head that does not yaw-oscillate.
    """
    half = traj._whole_cycles(traj.second_half())
    if half.sum() < 3:
        return math.nan
    t = traj.t[half]
    yaw = np.unwrap(traj.euler_ned[half, 2])
    fit = np.polyval(np.polyfit(t - t[0], yaw, 1), t - t[0])
    return float(np.degrees(np.sqrt(np.mean((yaw - fit) ** 2))))


def max_abs_joint_deg(traj: Trajectory) -> float:
    """Largest |theta_2..theta_4| of the driven tail joints over the run (deg)."""
    return float(np.degrees(np.max(np.abs(traj.joint_angles[:, :3]))))


def _summary(traj: Trajectory, power: np.ndarray, p: FishParams) -> dict:
    s = traj.summary()
    half = traj._whole_cycles(traj.second_half())
    mean_power = float(np.mean(power[half])) if half.any() else 0.0
    mass = fish_mass(p)
    u = s["surge_speed_mps"]
    s["mean_power_W"] = mean_power
    s["mass_kg"] = mass
    s["cost_of_transport"] = mean_power / (mass * p.fluid.gravity * u) if u > 1e-6 else math.inf
    s["head_yaw_rms_deg"] = head_yaw_rms_deg(traj)
    s["max_abs_joint_deg"] = max_abs_joint_deg(traj)
    return s
