"""What every robofish task shares: the registry, the actions, the initial pose, the Environment.

Actions (``action`` task option):

* ``"command"`` (default): the autopilot's four manipulated variables (docs/decisions.md, "Control channels"),
  a BoundedArray of shape (4,), in this order (``COMMAND_NAMES``):

  ====================  =========  ===================  ====================================
  name                  unit       bounds               what it does
  ====================  =========  ===================  ====================================
  speed_drive           -          [0, 2.5]             tail-beat frequency x amplitude, 1 = the gait
  turn_bias_rad         rad        [-20 deg, +20 deg]   beta_turn on every tail joint; > 0 turns psi up
  ballast_x_m           m          [-0.015, 0.015]      x-ballast from neutral; > 0 forward = nose down
  ballast_y_m           m          [-0.012, 0.012]      y-ballast from neutral; > 0 starboard = roll > 0
  ====================  =========  ===================  ====================================

  Finite values outside the bounds are clipped (both action modes); a NaN or
  +-inf entry, or a wrong shape, raises ValueError before anything is applied
  (the state is left as it was). The task turns the command into
  actuator controls before *every* physics step, as ``closedloop.ClosedLoop``
  does: the speed drive is split into a tail-beat frequency and an amplitude
  (``taildrive.split_drive``: frequency first), the beat phase advances by
  2 pi f dt per step, and the tail references are ``taildrive.TailDrive`` at
  that phase at the end of the step; ballast position references held.
* ``"torque"``: raw control of the model's enabled actuators for RL, held over
  the control step: the three tail actuators of the active drive (servo group:
  angle references in rad with the default servo drive; motors in N m with
  ``servo.drive="torque"``) followed by the two ballast servos (m). Bounds are
  the actuators' ctrlrange.

Divergence: a step whose state blows up (NaN, inf, |qvel| > 1e3, any MuJoCo
warning) raises ``robofish_mj.tasks.DivergenceError`` ("simulation diverged at
t = T s: CAUSE"; also a dm_control ``PhysicsError``); call ``reset()`` after it.

Timing: control timestep 0.01 s (= the autopilot's T_s, D11): 10 physics
steps of 1 ms per action.

Read-out timing: with dm_control's default ``legacy_step=True`` the observations
are of the state after the step. ``closedloop.ClosedLoop`` (the CLI) reads the
kinematics right after ``mj_step``, one physics step (1 ms) stale;
environment_kwargs ``{"legacy_step": False}`` reproduces that timing exactly.

Initial state: ``random`` (an int seed or a numpy RandomState) draws a small
perturbation, uniform in +-``position_noise`` (m) on each NED axis and
+-``heading_noise`` (rad) in yaw. Same seed + same actions -> the same
trajectory, bit for bit.
"""

from __future__ import annotations

import inspect
import math
from collections import OrderedDict
from pathlib import Path
from typing import NamedTuple

import numpy as np
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import containers, rewards
from dm_env import specs

from .. import native as _native
from .. import taildrive
from ..params import DEFAULT, FishParams
from ..plant import place
from ..taildrive import tail_drive
from .physics import Physics

__all__ = [
    "SUITE",
    "ACTIONS",
    "COMMAND_NAMES",
    "COMMAND_UNITS",
    "COMMAND_MINIMUM",
    "COMMAND_MAXIMUM",
    "CONTROL_TIMESTEP",
    "FishEnvironment",
    "FishTask",
    "make_environment",
    "tolerance",
]

SUITE = containers.TaggedTasks()

CONTROL_TIMESTEP = 0.01  # s, one action per autopilot sample T_s (D11)
ACTIONS = ("command", "torque")
COMMAND_NAMES = ("speed_drive", "turn_bias_rad", "ballast_x_m", "ballast_y_m")
COMMAND_UNITS = ("-", "rad", "m", "m")
# D10 channel limits (= robofish_mj.control.autopilot's RLC output limits).
COMMAND_MINIMUM = np.array([0.0, -math.radians(20.0), -0.015, -0.012])
COMMAND_MAXIMUM = np.array([2.5, math.radians(20.0), 0.015, 0.012])
POSITION_NOISE = 0.01  # m, default half-width of the initial position perturbation per axis
HEADING_NOISE = math.radians(2.0)  # rad, default half-width of the initial yaw perturbation
GAIT = "forward"  # tail pattern the command modulates


def _plan_numpy(drive, phase: float, step: float, t0: float, dt: float, omega: float, amp: float, bias: float,
                n: int) -> tuple[np.ndarray, np.ndarray]:
    """(phases (n,), tail controls (n, NACT)) of the coming n steps: the phase advanced step by step
    (an accumulated sum, as ClosedLoop), the tail drive at each step's end time."""
    steps = np.full(n, step)
    steps[0] = phase + step
    phases = np.add.accumulate(steps)
    if drive.ramp_time <= 0.0 or t0 + dt >= drive.ramp_time:  # past the ramp: s = 1, s' = 0 exactly
        return phases, _ramped_controls(drive, phases, omega, amp, bias)
    return phases, drive.controls(phases, omega, t0 + dt * np.arange(1, n + 1), amp, bias)


_plan_native = None  # numba kernel of the plan (the closed loop's scalar cores), when numba imports
if _native.numba is not None:
    _nb = _native.numba
    _ramp_core = _nb.njit(cache=True)(taildrive.ramp_core)
    _drive_controls_core = _nb.njit(cache=True)(taildrive.drive_controls_core)
    _split_drive_core = _nb.njit(cache=True)(taildrive.split_drive_core)

    @_nb.njit(cache=True)
    def _plan_kernel(action, bounds, phase, t0, consts, drive, cols, phases, plan, ctrl):
        """Check, clip and plan a control step of the command ``action`` [speed drive, bias (rad), ballast x,
        y (m)]: NaN (nothing written) if an entry is not finite; else the action clipped to bounds[0]..bounds[1]
        into bounds[2] (FishTask._check_action's values), the drive split into f and a
        (taildrive.split_drive_core), then per step the phase + 2 pi f dt (the accumulated sum of
        _plan_numpy) and the tail drive at the step's end time (taildrive's scalar cores, as the compiled
        closed loop) into plan's tail columns, the ballast references into theirs and into ctrl; the
        other columns, where cols[2] says there are some, hold ctrl.

        bounds (3, 4): [minimum, maximum, the clipped command written]; consts: [dt (s), ramp time (s),
        TailDrive.split_args (5)]; drive: the TailDrive's cos (nh rows), sin (nh rows), bias_gain and
        rate_gain stacked, (2 nh + 2, nact); cols: [nh, ntail, 1 if other actuators hold their ctrl else 0,
        the ntail tail actuator ids, the ballast actuator ids]. Returns omega = 2 pi f (rad/s).
        """
        for j in range(action.shape[0]):
            if not math.isfinite(action[j]):
                return math.nan
        command = bounds[2]
        for j in range(action.shape[0]):  # np.clip's comparisons for finite a (the same bits, signed zeros too)
            v = action[j] if action[j] > bounds[0, j] else bounds[0, j]
            command[j] = v if v < bounds[1, j] else bounds[1, j]
        nh, ntail = cols[0], cols[1]
        cos, sin, bias_gain, rate_gain = drive[:nh], drive[nh:2 * nh], drive[2 * nh], drive[2 * nh + 1]
        dt, ramp_time, bias = consts[0], consts[1], command[1]
        f, amp = _split_drive_core(command[0], bias, consts[2], consts[3], consts[4], consts[5], consts[6])
        omega = 2.0 * math.pi * f
        step = omega * dt
        out, dw = np.empty(drive.shape[1]), np.empty(drive.shape[1])
        nb = cols.shape[0] - 3 - ntail
        for k in range(phases.shape[0]):
            if cols[2] == 1:
                plan[k, :] = ctrl
            phase = phase + step
            phases[k] = phase
            s, ds = _ramp_core(t0 + dt * (k + 1), ramp_time)
            _drive_controls_core(phase, omega, s, ds, cos, sin, bias_gain, rate_gain, amp, bias, out, dw)
            for j in range(ntail):
                plan[k, cols[3 + j]] = out[j]
            for j in range(nb):
                plan[k, cols[3 + ntail + j]] = command[2 + j]
        for j in range(nb):
            ctrl[cols[3 + ntail + j]] = command[2 + j]
        return omega

    _here = Path(__file__).resolve().parent.parent
    _native.drop_stale_cache("robofish_task_plan.stamp", [_here / "tasks" / "base.py", _here / "taildrive.py"],
                             [_plan_kernel, _ramp_core, _drive_controls_core, _split_drive_core])
    _plan_native = _plan_kernel


def substeps(dt: float) -> int:
    """Physics steps of dt (s) in one control step of CONTROL_TIMESTEP (the nearest whole number, >= 1)."""
    return max(1, int(round(CONTROL_TIMESTEP / dt)))


class _PlanSetup(NamedTuple):
    """What planning a control step needs besides the command (FishTask._plan_setup), for one MjData."""

    data: object  # the MjData it was set up for
    ctrl: np.ndarray  # its ctrl
    tail: np.ndarray  # tail actuator ids (servos, then motors)
    ballast: np.ndarray  # ballast actuator ids
    full: bool  # whether tail and ballast cover every actuator (no held rows to copy)
    drive: object  # the TailDrive
    fused: bool  # whether _plan_kernel checks and clips the action (FishTask's own _check_action, a (4,) spec)
    bounds: np.ndarray  # (3, 4) [minimum, maximum (the spec's if fused, else +-inf), the clipped command], _plan_kernel's
    consts: np.ndarray  # [dt (s), ramp time (s), TailDrive.split_args], as _plan_kernel takes them
    packed: np.ndarray  # the drive's cos, sin, bias_gain, rate_gain stacked, as _plan_kernel takes them
    cols: np.ndarray  # [nh, ntail, 1 if other actuators hold their ctrl, tail ids, ballast ids], _plan_kernel's
    opt: object  # the model's options (a view: a later change of dt shows)
    plan: np.ndarray  # (nstep, nu) the planned rows, rewritten every control step
    phases: np.ndarray  # (nstep,) the planned steps' phases (rad), rewritten every control step


def _ramped_controls(drive, phases: np.ndarray, omega: float, amp: float, bias: float) -> np.ndarray:
    """``drive.controls(phases, omega, t, amp, bias)`` where the start-up ramp is over (s = 1, s' = 0).

    The same operations in the same order as :meth:`TailDrive.controls` less the ramp's
    (1 * x and 0 * x + y are exact), so the same controls to the bit; tests/test_tasks.py checks it.
    """
    h = np.arange(drive.cos.shape[0])
    arg = phases[:, None] * h
    c, sn = np.cos(arg), np.sin(arg)
    w = c @ drive.cos + sn @ drive.sin
    dw = (-sn * h) @ drive.cos + (c * h) @ drive.sin
    wave = amp * w + bias * drive.bias_gain
    return wave + drive.rate_gain * (amp * omega * dw)


# np.clip's ufunc itself (np.clip reaches it through three Python layers): the same values
_clip = getattr(getattr(getattr(np, "_core", None), "umath", None), "clip", None) or np.clip

_GAUSSIAN_SCALE: dict = {}


def tolerance(x: float, bounds: tuple[float, float], margin: float, value_at_margin: float = 0.1) -> float:
    """``dm_control.utils.rewards.tolerance(x, bounds, margin, sigmoid="gaussian", value_at_margin)`` of a
    scalar, to the bit (the same operations on floats; tests/test_tasks.py checks it), without its
    per-call numpy array work."""
    lower, upper = bounds
    if lower <= x <= upper:
        return 1.0
    if not margin > 0.0:
        return float(rewards.tolerance(x, bounds=bounds, margin=margin, sigmoid="gaussian",
                                       value_at_margin=value_at_margin))
    scale = _GAUSSIAN_SCALE.get(value_at_margin)
    if scale is None:
        if not 0.0 < value_at_margin < 1.0:
            raise ValueError(f"value_at_margin must be in (0, 1), got {value_at_margin}")
        scale = _GAUSSIAN_SCALE[value_at_margin] = float(np.sqrt(-2 * np.log(value_at_margin)))
    dist = (lower - x if x < lower else x - upper) / margin
    u = dist * scale  # Python floats: numpy's float64 products, without numpy scalars
    return float(np.exp(-0.5 * (u * u)))


class FishTask(base.Task):
    """Base of the robofish tasks: actions, initial pose, common observations.

    Subclasses set the start (``initial_pose``), add their observations
    (``task_observations``) and define ``get_reward``.

    Args:
        action: "command" (default) or "torque" (see the module docstring).
        random: seed or numpy RandomState for the initial-state noise (None = fresh entropy).
        position_noise: half-width of the uniform initial position perturbation per NED axis (m).
        heading_noise: half-width of the uniform initial yaw perturbation (rad).
    """

    native_plan = True  # plan the tail controls with the numba kernel (taildrive's scalar cores) when numba imports

    def __init__(self, *, action: str = "command", random=None, position_noise: float = POSITION_NOISE,
                 heading_noise: float = HEADING_NOISE) -> None:
        if action not in ACTIONS:
            raise ValueError(f"action must be one of {', '.join(map(repr, ACTIONS))}; got {action!r}")
        for name, v in (("position_noise", position_noise), ("heading_noise", heading_noise)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        super().__init__(random=random)
        self.action_mode = action
        self.position_noise = float(position_noise)
        self.heading_noise = float(heading_noise)
        self._command = np.zeros(4)
        self._plan = None  # (n, nu) ctrl rows for the physics steps of the coming control step
        self._sub = 0
        self._phase = 0.0  # beat phase of the tail drive (rad), integrated step by step
        self._phases = np.zeros(0)  # the planned steps' phases (rad)
        self._omega = 0.0  # phase rate of the current command (rad/s)
        self._spec = None
        self._readout = None  # physics.readout() of the state after the current control step (see after_step)
        self._readout_memo = None  # (Readout, compute, value): per_readout's value for the held read-out
        self._drive_cache = None  # (params, TailDrive): tail_drive's lru_cache hashes the whole FishParams
        self._plan_cols = None  # _PlanSetup: what planning needs besides the command
        self.initial_position = np.zeros(3)  # NED m, after noise (set each episode)
        self.initial_yaw = 0.0

    # --- what subclasses define ---------------------------------------------------
    def initial_pose(self, physics) -> tuple[np.ndarray, float, float, float]:
        """(position NED (3,) m, yaw rad, pitch rad, surge speed m/s) before noise. Default: origin, at rest."""
        return np.zeros(3), 0.0, 0.0, 0.0

    def task_observations(self, physics) -> OrderedDict:
        """Targets / errors of the task, added after the common observations."""
        return OrderedDict()

    # --- episode ----------------------------------------------------------------
    def initialize_episode(self, physics) -> None:
        """Keyframe 'rest', then the task's pose + noise, velocity along the body x axis."""
        m, d = physics.model.ptr, physics.data.ptr
        pos, yaw, pitch, speed = self.initial_pose(physics)
        pos = np.asarray(pos, dtype=float) + self.random.uniform(-1.0, 1.0, 3) * self.position_noise
        yaw = float(yaw) + float(self.random.uniform(-1.0, 1.0)) * self.heading_noise
        self.initial_position, self.initial_yaw = pos, yaw
        ids = physics.fish_ids
        place(m, d, ids, pos, yaw, pitch, speed)
        self._command = np.zeros(4)
        self._plan = None
        self._sub = 0
        self._phase = 0.0
        self._servo_ids, self._motor_ids = list(ids.servos), list(ids.motors)
        self._ballast_ids = list(ids.ballasts)
        self._spec = None
        self._readout = None
        self._plan_cols = None
        if self.action_mode == "command":
            physics.substep_control = self._drive
            physics.substep_plan = self
            self._apply_command(physics, np.array([0.0, 0.0, 0.0, 0.0]))
        else:
            physics.substep_control = None
            physics.substep_plan = None
            d.ctrl[:] = 0.0
        super().initialize_episode(physics)  # dm_control's calls after_step, before the reset's forward:
        self._readout = self._readout_memo = None  # nothing read here is kept

    # --- actions ----------------------------------------------------------------
    def action_spec(self, physics):
        """BoundedArray of the action mode (module docstring): finite values are clipped to
        [minimum, maximum]; NaN / +-inf entries raise ValueError in ``before_step``."""
        if self._spec is None:  # one task, one physics: the spec depends only on the model
            self._spec = self._make_action_spec(physics)
        return self._spec

    def _make_action_spec(self, physics):
        if self.action_mode == "command":
            return specs.BoundedArray(
                shape=(4,), dtype=np.float64, minimum=COMMAND_MINIMUM.copy(), maximum=COMMAND_MAXIMUM.copy(),
                name=", ".join(f"{n} [{u}]" for n, u in zip(COMMAND_NAMES, COMMAND_UNITS)))
        ids = self._torque_actuators(physics)
        rng = physics.model.actuator_ctrlrange[ids]
        names = [physics.model.id2name(i, "actuator") for i in ids]
        return specs.BoundedArray(shape=(len(ids),), dtype=np.float64, minimum=rng[:, 0].copy(),
                                  maximum=rng[:, 1].copy(), name=", ".join(names))

    def _torque_actuators(self, physics) -> list[int]:
        ids = physics.fish_ids
        tail = ids.servos if physics.params.servo.drive == "servo" else ids.motors
        return list(tail) + list(ids.ballasts)

    def _check_action(self, physics, action) -> np.ndarray:
        spec = self._spec if self._spec is not None else self.action_spec(physics)
        a = np.asarray(action, dtype=float)
        if a.shape != spec.shape:
            raise ValueError(f"action must have shape {spec.shape} ({spec.name}), got {a.shape}")
        if not math.isfinite(sum(a.tolist())) and not np.all(np.isfinite(a)):  # a finite sum: all finite
            raise _not_finite(a)
        return _clip(a, spec.minimum, spec.maximum)

    def before_step(self, action, physics) -> None:
        self._readout = None
        if self.action_mode == "torque":
            physics.data.ctrl[self._torque_actuators(physics)] = self._check_action(physics, action)
            return
        self._apply_command(physics, action)

    def _apply_command(self, physics, action) -> None:
        """Check and clip the command ``action`` (``_check_action``'s rules and values), then plan the
        controls of the coming control step: a (n, nu) ctrl row per physics step.

        Tail servo (or motor) references come from the tail drive at the end of each
        coming step, its phase advanced step by step (as ClosedLoop); the ballast
        references are held. A rejected action changes nothing.
        """
        d = physics.mj_data
        setup = self._plan_cols
        if setup is None or setup.data is not d or setup.opt.timestep != setup.consts[0]:  # new data, or dt changed
            setup = self._plan_cols = self._plan_setup(physics)
        if _plan_native is not None and self.native_plan:
            if setup.fused:  # FishTask's own check of a (4,) spec: the kernel checks and clips
                a = np.asarray(action, dtype=float)
                if a.shape != (4,):
                    self._check_action(physics, a)  # raises its error
            else:  # an overriding check (or spec) first; the kernel's bounds are then infinite
                a = np.asarray(self._check_action(physics, action), dtype=float)
                if a.shape != (4,):
                    raise ValueError(f"the checked command must have shape (4,) ({', '.join(COMMAND_NAMES)}), "
                                     f"got {a.shape}")
            omega = _plan_native(a, setup.bounds, self._phase, d.time, setup.consts, setup.packed, setup.cols,
                                 setup.phases, setup.plan, setup.ctrl)  # checked, clipped and planned
            if omega != omega:  # a non-finite entry: nothing written
                raise _not_finite(a)
            self._command, self._phases, self._omega = setup.bounds[2], setup.phases, omega
        else:
            self._command = a = self._check_action(physics, action)
            drive, consts, plan, ctrl = setup.drive, setup.consts, setup.plan, setup.ctrl
            if not setup.full:  # the rows' other actuators hold their ctrl
                plan[:] = ctrl
            bias, dt = float(a[1]), consts[0]
            f, amp = drive.split(float(a[0]), bias)
            self._omega = omega = 2.0 * math.pi * f
            self._phases, rows = _plan_numpy(drive, self._phase, omega * dt, d.time, dt, omega, amp, bias,
                                             plan.shape[0])
            plan[:, setup.tail] = rows
            plan[:, setup.ballast] = a[2:4]
            ctrl[setup.ballast] = a[2:4]
        self._plan, self._sub = setup.plan, 0

    def _plan_setup(self, physics) -> _PlanSetup:
        """What planning needs besides the command, for this physics' MjData and time step."""
        d, m = physics.mj_data, physics.mj_model
        tail = np.array(self._servo_ids + self._motor_ids, dtype=np.int64)
        ballast = np.array(self._ballast_ids, dtype=np.int64)
        full = np.array_equal(np.sort(np.concatenate([tail, ballast])), np.arange(m.nu))
        dt = m.opt.timestep
        drive = self._tail_drive(physics)
        spec = self.action_spec(physics)
        fused = getattr(self._check_action, "__func__", None) is _FISH_CHECK_ACTION and spec.shape == (4,)
        lo, hi = (np.broadcast_to(spec.minimum, (4,)), np.broadcast_to(spec.maximum, (4,))) if fused \
            else (np.full(4, -np.inf), np.full(4, np.inf))
        consts = np.array([dt, drive.ramp_time, *drive.split_args])
        packed = np.vstack([drive.cos, drive.sin, drive.bias_gain, drive.rate_gain])
        cols = np.concatenate([[drive.cos.shape[0], tail.size, 0 if full else 1], tail, ballast]).astype(np.int64)
        n = substeps(dt)
        return _PlanSetup(d, d.ctrl, tail, ballast, full, drive, fused, np.array([lo, hi, np.zeros(4)]), consts,
                          packed, cols, m.opt, np.empty((n, m.nu)), np.empty(n))

    def _tail_drive(self, physics):
        """tail_drive(physics.params, GAIT), remembered for this params object."""
        params = physics.params
        c = self._drive_cache
        if c is None or c[0] is not params:
            c = self._drive_cache = (params, tail_drive(params, GAIT))
        return c[1]

    def substep_rows(self, physics, nstep: int):
        """Physics.substep_plan: the planned ctrl rows of the coming nstep steps, if ``_drive`` would write them.

        None when the hook is not this task's own ``_drive`` (replaced, or overridden by a
        subclass) or the plan has fewer than nstep rows left (then the hook runs per step).
        """
        hook = physics.substep_control
        if getattr(hook, "__func__", None) is not FishTask._drive or getattr(hook, "__self__", None) is not self:
            return None
        plan, k = self._plan, self._sub
        if plan is None or k + nstep > plan.shape[0]:
            return None
        return plan if k == 0 and nstep == plan.shape[0] else plan[k:k + nstep]

    def substep_advance(self, physics, nstep: int) -> None:
        """Physics.substep_plan: nstep planned rows were applied; as nstep calls of ``_drive``."""
        k = self._sub + nstep
        self._phase = float(self._phases[k - 1])
        self._sub = k

    def _drive(self, physics) -> None:
        """substep_control hook: write the planned controls for the physics step about to run."""
        k = self._sub
        ctrl = physics.data.ctrl
        if k < self._plan.shape[0]:
            ctrl[:] = self._plan[k]
            self._phase = float(self._phases[k])
        else:  # stepped past the planned control step (physics.step called directly)
            a = self._command
            drive = self._tail_drive(physics)
            f, amp = drive.split(float(a[0]), float(a[1]))
            self._phase += 2.0 * math.pi * f * physics.timestep()
            c = drive.controls(self._phase, 2.0 * math.pi * f, physics.time() + physics.timestep(), amp, float(a[1]))
            ctrl[self._servo_ids] = c[:3]
            ctrl[self._motor_ids] = c[3:]
        self._sub = k + 1

    @property
    def command(self) -> np.ndarray:
        """The command (clipped) applied over the current control step, (4,) (command mode)."""
        return self._command.copy()

    # --- observations -------------------------------------------------------------
    def after_step(self, physics) -> None:
        """Read the state once for this control step's reward and observation (``readout``): the
        read-outs the step took in its native call where it did (``Physics.step_readout``). dm_control
        calls it right after the step; a caller that edits the state in between calls ``forward``."""
        r = physics.step_readout()
        self._readout = r if r is not None else physics.readout()

    def readout(self, physics):
        """The common read-outs (``Physics.readout``) of the current state: those read after this
        control step's physics (kept from ``after_step`` until ``get_observation`` returns), else fresh."""
        r = self._readout
        if r is None:
            r = physics.readout()
        return r

    def per_readout(self, physics, compute):
        """``compute(physics, readout)`` of :meth:`readout`'s read-outs, computed once for the read-out
        held from ``after_step`` to the end of ``get_observation``: the reward and the observation of one
        control step share it (the task's errors). Task attributes (targets) are read once per control
        step; outside that span, and for another ``compute`` in between, it is computed afresh. The
        value must not be edited."""
        r = self._readout
        if r is None:  # no read-out held: a fresh one, nothing kept
            return compute(physics, physics.readout())
        memo = self._readout_memo
        if memo is None or memo[0] is not r or memo[1] != compute:
            memo = self._readout_memo = (r, compute, compute(physics, r))
        return memo[2]

    def get_observation(self, physics) -> OrderedDict:
        """Common read-outs (NED, SI) then the task's own; every entry a finite float64 array."""
        r = self._readout = self.readout(physics)  # kept for task_observations
        out = OrderedDict()  # the read-outs are fresh float64 (n,) arrays already
        out["position"] = r.position  # NED m, centre of buoyancy
        out["euler"] = r.euler  # roll, pitch, yaw (rad)
        out["velocity"] = r.velocity  # u, v, w (m/s), p, q, r (rad/s), body NED
        out["joint_angles"] = r.joint_angles  # theta_2..theta_5 (rad)
        out["ballast"] = r.ballast  # dl_x, dl_y (m)
        out["fin_thrust"] = np.array([r.fin_thrust])  # N
        for k, v in self.task_observations(physics).items():
            out[k] = v if type(v) is np.ndarray and v.ndim == 1 and v.dtype == np.float64 \
                else np.asarray(v, dtype=np.float64).reshape(-1)
        self._readout = self._readout_memo = None  # used up: later calls read the state afresh
        return out

    def get_termination(self, physics):
        return None


_FISH_CHECK_ACTION = FishTask._check_action  # the check _plan_kernel repeats (an override is called instead)


def _not_finite(a: np.ndarray) -> ValueError:
    return ValueError(f"action must be finite, got {a.tolist()}")


class FishEnvironment(control.Environment):
    """``dm_control.rl.control.Environment`` whose ``close()`` releases the hydrodynamics callback.

    The step limit is rounded to an integer number of control steps when
    time_limit / control_timestep is an integer up to round-off, so the last
    time step comes exactly at time_limit (0.3 / 0.01 = 29.999999999999996).
    """

    def __init__(self, physics, task, **kwargs):
        super().__init__(physics, task, **kwargs)
        n = self._step_limit
        if math.isfinite(n) and abs(n - round(n)) < 1e-6:
            self._step_limit = round(n)

    def close(self) -> None:
        """Release the hydrodynamics callback; the environment cannot be stepped meaningfully afterwards."""
        self._physics.close()

    def __del__(self):
        try:
            self._physics.close()
        except Exception:  # noqa: BLE001
            pass


def make_environment(task: FishTask, *, params: FishParams | None, time_limit: float,
                     environment_kwargs: dict | None) -> FishEnvironment:
    """Physics + task -> FishEnvironment with control_timestep 0.01 s and ``time_limit`` (s) unless overridden."""
    kw = dict(environment_kwargs or {})
    allowed = set(inspect.signature(control.Environment.__init__).parameters) - {"self", "physics", "task"}
    bad = sorted(set(kw) - allowed)
    if bad:
        raise ValueError(f"unknown environment_kwargs {bad}; allowed: {', '.join(sorted(allowed))}")
    kw.setdefault("time_limit", time_limit)
    tl = kw["time_limit"]
    if not isinstance(tl, (int, float)) or not tl > 0:
        raise ValueError(f"time_limit must be a number of seconds > 0, got {tl!r}")
    if "n_sub_steps" not in kw:
        kw.setdefault("control_timestep", CONTROL_TIMESTEP)
    if params is not None and not isinstance(params, FishParams):
        raise ValueError(f"params must be a robofish_mj.params.FishParams, got {type(params).__name__}")
    physics = Physics.from_params(params or DEFAULT)
    return FishEnvironment(physics, task, **kw)
