"""Many open-loop swims at once: ``mujoco.rollout`` over threads with the native callback.

``simulate`` is the batched twin of :func:`robofish_mj.swim.simulate` (the
reference; ``tests/test_native.py`` checks that the two agree). Each fish has
its own params, gait and amplitude scale; fish with equal params share one
compiled model. Controls are the open-loop tail controls of
:func:`robofish_mj.swim.tail_controls`, precomputed for every step; the rollout
integrates all fish across ``nthread`` threads (the native callback runs
without the GIL; the Python callback would serialise them, so the Python path
runs on one thread).

Read-outs. ``mujoco.rollout`` returns the physics state after every step,
``state`` of shape (nbatch, nstep, nstate) with nstate =
``mj_stateSize(m, mjSTATE_FULLPHYSICS)`` (time, qpos, qvel, act, ...). The NED
trajectory is rebuilt from it sample by sample with the readers of
:class:`robofish_mj.swim.FishState`, on an MjData put in the condition
``swim.simulate`` reads after ``mj_step``: the step's forward pass at the state
before it (fin thrust, actuator power, site and body poses and velocities),
then qpos/qvel/time of the state after it. So positions and velocities lag
time and joint angles by one step, in both paths. Memory: nbatch x nstep x nstate x 8 bytes for the states
(26 doubles a step for this model: 20 fish x 20 s at 1 ms = 83 MB).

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

import numpy as np

from . import hydro
from . import model as fishmodel
from .params import DEFAULT, FishParams, check_range
from .swim import GAITS, DivergenceError, FishState
from .swim import open_loop_controls as swim_open_loop_controls
from .trajectory import Trajectory

__all__ = ["FishRun", "simulate", "open_loop_controls", "fish_mass", "head_yaw_rms_deg", "max_abs_joint_deg",
           "failed_summary", "FAILED_KEYS", "batch_inputs"]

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
        gait: gait name (swim.GAITS).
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


def open_loop_controls(model, params: FishParams, gait: str, nstep: int, *, amplitude_scale: float = 1.0) -> np.ndarray:
    """Controls of every actuator for ``nstep`` steps, as ``swim.simulate`` applies them.

    The control of step i is evaluated at its end, t = (i + 1) dt; ballast
    controls stay 0 (the rest keyframe).

    Returns:
        (nstep, nu) array.
    """
    ids = fishmodel.ids(model)
    t_ctrl = (np.arange(nstep) + 1) * model.opt.timestep
    servo, motor = swim_open_loop_controls(params, gait, t_ctrl, amplitude_scale=amplitude_scale)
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
    """Check and broadcast :func:`simulate`'s inputs (shared by every batch backend).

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


def simulate(
    params: FishParams | list | tuple | None = None,
    *,
    gaits: str | list | tuple = "forward",
    amplitude_scales: float | list | tuple = 1.0,
    duration: float = 20.0,
    nthread: int | None = None,
    record_every: int = 1,
    native: bool | None = None,
    errors: str = "raise",
) -> list[FishRun]:
    """Swim a batch of fish open loop from rest, in parallel.

    The batch size nbatch is the longest of ``params``, ``gaits`` and
    ``amplitude_scales``; each of them is one value (shared) or nbatch values.

    Args:
        params: FishParams or a sequence of them (default DEFAULT).
        gaits: gait name(s) from swim.GAITS.
        amplitude_scales: joint-amplitude scale(s) (-), in [0, 5].
        duration: simulated time (s) of every fish, 0 < duration <= 3600.
        nthread: rollout threads (default os.cpu_count(); 1 for the Python path).
        record_every: keep every k-th step in the trajectories (summaries use them).
        native: as for ``hydro.installed`` (None = native if numba is importable).
        errors: "raise" (DivergenceError on the first fish that blows up) or
            "record" (that fish gets ``error`` set and NaN summaries).

    Returns:
        nbatch :class:`FishRun`, in input order.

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
    ctrl = np.zeros((nbatch, nstep, m0.nu))
    for i, (key, g, a) in enumerate(zip(keys, glist, alist)):
        m, p = models[key]
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        mujoco.mj_getState(m, d, init[i], spec)
        ctrl[i] = open_loop_controls(m, p, g, nstep, amplitude_scale=a)

    with ExitStack() as stack:
        hyd = {key: stack.enter_context(hydro.installed(m, p, native=native)) for key, (m, p) in models.items()}
        all_native = all(h.native for h in hyd.values())
        nth = 1 if not all_native else (nthread or os.cpu_count() or 1)
        nth = max(1, min(int(nth), nbatch))
        datas = [mujoco.MjData(m0) for _ in range(nth)]
        wall0 = time.perf_counter()
        state, _ = rollout.rollout([models[k][0] for k in keys], datas if nth > 1 else datas[0], init, ctrl)
        for h in hyd.values():
            h.check()
        wall_roll = time.perf_counter() - wall0
        runs = []
        for i, (key, g, a) in enumerate(zip(keys, glist, alist)):
            m, p = models[key]
            run = FishRun(params=p, gait=g, amplitude_scale=a)
            try:
                _check_states(state[i], m, nstep)
                traj, power = _reconstruct(m, p, hyd[key], init[i], state[i], ctrl[i], record_every, spec)
                traj.wall_time_s = wall_roll / nbatch
                run.trajectory, run.power = traj, power
                run.summary = _summary(traj, power, p)
            except DivergenceError as exc:
                if errors == "raise":
                    raise DivergenceError(f"fish {i} (gait {g}, amplitude x{a:g}): {exc}") from None
                run.error = str(exc)
                run.summary = failed_summary()
            runs.append(run)
    return runs


def _hashable(p) -> bool:
    try:
        hash(p)
        return True
    except TypeError:
        return False


def _check_states(states: np.ndarray, m, nstep: int) -> None:
    """DivergenceError if a rollout state is non-finite, huge, or MuJoCo reset it (time went back)."""
    nq, nv = m.nq, m.nv
    t = states[:, 0]
    bad = ~np.all(np.isfinite(states), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise DivergenceError(f"simulation diverged at step {k + 1}: state is NaN/inf")
    qvel = states[:, 1 + nq:1 + nq + nv]
    big = np.max(np.abs(qvel), axis=1) > 1e3
    if big.any():
        k = int(np.argmax(big))
        raise DivergenceError(f"simulation diverged at t = {t[k]:.3f} s: |qvel| = {np.max(np.abs(qvel[k])):.3g}")
    expected = (np.arange(nstep) + 1) * m.opt.timestep
    off = np.abs(t - expected) > 0.5 * m.opt.timestep
    if off.any():
        k = int(np.argmax(off))
        raise DivergenceError(f"simulation diverged at step {k + 1}: MuJoCo reset the state (time {t[k]:.3f} s)")


def _reconstruct(m, p, h, init, states, ctrl, every, spec):
    """Trajectory and actuator power of one fish from its rollout states (see module doc)."""
    import mujoco

    d = mujoco.MjData(m)
    reader = FishState(m)
    ids = reader.ids
    acts = list(ids.servos) + list(ids.motors)
    nstep = states.shape[0]
    samples = list(range(every, nstep + 1, every))
    n = len(samples) + 1
    t = np.zeros(n)
    pos, eul, tip = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    vel, q = np.zeros((n, 6)), np.zeros((n, 4))
    thrust, power, bal = np.zeros(n), np.zeros(n), np.zeros((n, 2))

    def sample(k, before, u, after):
        # The MjData as swim.simulate reads it after mj_step: the step's forward pass at
        # the state before it (callback, actuator forces, kinematics: site/body poses and
        # velocities), then qpos/qvel/time advanced by the integrator. mj_setState of the
        # state after the step reproduces that without recomputing derived quantities.
        mujoco.mj_setState(m, d, before, spec)
        d.ctrl[:] = u
        mujoco.mj_forward(m, d)
        h.check()
        thrust[k] = h.last[6]
        power[k] = float(np.dot(d.actuator_force[acts], d.actuator_velocity[acts]))
        if after is not None:
            mujoco.mj_setState(m, d, after, spec)
        t[k] = d.time
        pos[k] = reader.position_ned(d)
        eul[k] = reader.euler_ned(d)
        vel[k] = reader.velocity_body(d)
        q[k] = reader.joint_angles(d)
        tip[k] = reader.tail_tip_ned(d)
        bal[k] = reader.ballast(d)

    # sample 0: the state at rest after swim's first mj_forward (keyframe controls: 0)
    sample(0, init, np.zeros(m.nu), None)
    for k, s in enumerate(samples, start=1):
        sample(k, init if s == 1 else states[s - 2], ctrl[s - 1], states[s - 1])
    eul[:, 2] = np.unwrap(eul[:, 2])
    traj = Trajectory(
        t=t, position_ned=pos, euler_ned=eul, velocity_body=vel, joint_angles=q, fin_thrust=thrust,
        tail_tip_ned=tip, frequency=p.gait.frequency, model="mujoco", extra={"ballast": bal, "power_W": power},
        **fishmodel.snout_geometry(p),
    )
    return traj, power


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
