"""The dm-control Physics of the robofish: named read-outs in the paper's NED frames.

Rule 1 of ARCHITECTURE.md (dm_control ``suite/swimmer.py``): this class only
returns named quantities; initial state, observations, rewards and termination
live in the Tasks (robofish_mj.tasks.*). Besides the read-outs it owns two
pieces of plumbing that belong to the simulated world, not to a task:

* the hydrodynamics callback (buoyancy + caudal-fin forces, robofish_mj.hydro):
  installed for this physics' model when the Physics is built (or reloaded,
  copied, unpickled) and released by :meth:`close` (or when the object is
  garbage-collected). After ``close`` the model feels no hydrodynamics.
* an optional ``substep_control`` hook: a callable(physics) run before every
  physics step (``step(n)`` runs n of them). A Task sets it to write the tail
  gait at the physics time of each step; the Physics never decides what goes
  into ``ctrl`` itself. When the hook's controls for the coming steps are known
  in advance, the Task also sets ``substep_plan`` (see :class:`SubstepPlan`):
  ``step(n)`` then runs the n steps in one native call
  (``robofish_mj.native.block.step_read``: the per-step loop itself, ctrl rows
  and MuJoCo steps, compiled; the same calls, so the same trajectory and the
  same divergence report to the bit), with no Python per sub-step, and reads
  the state they leave in the same call (:meth:`Physics.step_readout`).
* divergence detection: every step / forward (``check_invalid_state``) raises
  :class:`DivergenceError` (a ``plant.DivergenceError`` and a dm_control
  ``PhysicsError``) naming the simulated time and the cause when MuJoCo warns
  (any ``data.warning``: a NaN/inf/huge qpos, qvel or qacc, after which MuJoCo
  has reset the state), the state is non-finite or |qvel| > ``plant.MAX_QVEL``,
  and re-raises an exception the Python hydrodynamics callback swallowed.
  Inside dm_control's ``suppress_physics_errors()`` it logs instead. After the
  error the episode is over: call ``reset()``.

Frames (docs/model.md, "Frames and states"): earth NED (x north, y east, z down = depth), body x
forward, y starboard, z down; Euler angles zyx (roll phi, pitch theta, yaw psi),
rad. MuJoCo's own world is z up, y port (``robofish_mj.model.NED_FLIP``).
"""

from __future__ import annotations

import contextlib
import logging
import math

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control as _control

from .. import hydro, plant
from .. import model as fishmodel
from ..model import NED_FLIP
from ..params import DEFAULT, FishParams
from ..plant import FishState, Readout, advance

__all__ = ["Physics", "DivergenceError", "SubstepPlan", "Readout"]


class DivergenceError(plant.DivergenceError, _control.PhysicsError):
    """A task's simulation blew up: "simulation diverged at t = T s: CAUSE".

    Both a :class:`robofish_mj.plant.DivergenceError` and dm_control's
    ``PhysicsError`` (what RL loops catch to restart an episode).
    """


_RK4 = mujoco.mjtIntegrator.mjINT_RK4.value


class SubstepPlan:
    """What ``Physics.step`` asks of a ``substep_plan`` (duck-typed; FishTask implements it).

    ``substep_rows(physics, nstep)``: the (nstep, nu) ctrl rows the ``substep_control`` hook would
    write before each of the coming nstep physics steps whatever the state, or None (then the
    hook runs per step). ``substep_advance(physics, nstep)``: account for nstep rows applied, as
    nstep calls of the hook would (the hook's own bookkeeping).
    """

    def substep_rows(self, physics, nstep: int):  # pragma: no cover - protocol
        return None

    def substep_advance(self, physics, nstep: int) -> None:  # pragma: no cover - protocol
        pass


class Physics(dm_mujoco.Physics):
    """A robofish ``dm_control.mujoco.Physics`` with the hydrodynamics installed.

    Build one with :meth:`from_params`. Every read-out is of the current state
    (call after a step or ``forward``).
    """

    # Class-level defaults: dm_control's copy() / unpickling build instances without __init__.
    _params: FishParams | None = None
    _hydro_stack: contextlib.ExitStack | None = None
    _hydro: hydro.Hydro | None = None
    _state: FishState | None = None
    mj_model = None  # the raw mujoco.MjModel (= model.ptr), set with the data
    mj_data = None  # the raw mujoco.MjData (= data.ptr)
    substep_control = None  # callable(physics) -> None, run before each physics step; set by a Task
    substep_plan = None  # a SubstepPlan for substep_control (its rows known ahead), or None; set by a Task
    _block = None  # native.block.BlockStepper of this model / data (built on first use)
    _reader = None  # native.block.StateReader of this model / data, False without numba (built on first use)
    _block_ok: bool | None = None  # whether the native block stepping is available (numba)
    _diverged_at: float | None = None  # s, time of the step after which MuJoCo reset a bad state
    _stepped = None  # (read_state output, d.time) of the state the last native block step left (step_readout)

    def __init__(self, data, params: FishParams | None = None):
        """Args: data: a ``dm_control.mujoco.wrapper.MjData``; params: the FishParams the model was built with."""
        self._params = params or DEFAULT
        super().__init__(data)

    @classmethod
    def from_params(cls, params: FishParams | None = None, *, scene: bool = True) -> "Physics":
        """Compile the robofish model (``robofish_mj.model.load``) and wrap it.

        Args:
            params: the fish (default ``robofish_mj.params.DEFAULT``).
            scene: True for scene.xml (water, floor, lights), False for the fish alone.
        """
        p = params or DEFAULT
        mj_model = fishmodel.load(p, scene=scene)  # compile before the callback is installed
        return cls(wrapper.MjData(wrapper.MjModel(mj_model)), params=p)

    # --- plumbing -------------------------------------------------------------------
    def _reload_from_data(self, data):
        model_ptr = data.model.ptr
        if self._hydro is None or self._hydro.address != model_ptr._address:
            self.close()
            stack = contextlib.ExitStack()
            self._hydro = stack.enter_context(hydro.installed(model_ptr, self._params or DEFAULT))
            self._hydro_stack = stack
            self._state = FishState(model_ptr)
        self._block = self._reader = self._stepped = None
        super()._reload_from_data(data)
        self.mj_model, self.mj_data = data.model.ptr, data.ptr

    def close(self) -> None:
        """Release the hydrodynamics callback for this model (idempotent). Stepping afterwards is bare MuJoCo."""
        stack, self._hydro_stack = self._hydro_stack, None
        self._hydro = None
        if stack is not None:
            stack.close()

    def free(self):
        self.close()
        super().free()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown: modules may be gone
            pass

    def copy(self, share_model=False):
        """A copy (see dm_control); it gets its own hydrodynamics installation and the same params."""
        new_data = self.data._make_copy(share_model=share_model)  # pylint: disable=protected-access
        cls = self.__class__
        new = cls.__new__(cls)
        new._warnings_cause_exception = True
        new._params = self._params
        new.substep_control = None
        new.substep_plan = None
        new._reload_from_data(new_data)
        return new

    def __getstate__(self):
        return (self.data, self._params)

    def __setstate__(self, state):
        data, params = state
        self._params = params
        super().__setstate__(data)

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps, calling ``substep_control(self)`` before each one (if set).

        With a hook this is dm_control's own stepping (legacy_step: mj_step2 then
        mj_step1 per step, RK4: mj_step then a final mj_step1), one step at a time,
        with one invalid-state check around the whole call. Where ``substep_plan``
        knows the hook's rows for these steps, the same steps run in one native call
        instead (:meth:`_block_step`; same result to the bit, no Python per step).
        """
        self._stepped = None
        hook = self.substep_control
        if hook is None:
            super().step(nstep)
            return
        plan = self.substep_plan
        if plan is not None and nstep > 0:
            rows = plan.substep_rows(self, nstep)
            if rows is not None and self._block_step(plan, rows):
                return
        self._step_loop(hook, nstep)

    def _step_loop(self, hook, nstep: int) -> None:
        """The per-step loop: hook, then one physics step, nstep times, checked as a whole."""
        m, d = self.model.ptr, self.data.ptr
        dt = m.opt.timestep
        split = self.legacy_step and self.model.opt.integrator != _RK4
        with self.check_invalid_state():
            for _ in range(nstep):
                hook(self)
                t = d.time
                advance(m, d, 1, split=split)  # split: mj_step1 of this state ran at the end of the previous call
                if d.time <= t:  # MuJoCo met a bad state and reset the data: stop, report this step
                    self._diverged_at = t + dt
                    return
            if self.legacy_step and not split:
                advance(m, d, 0, split=True)  # RK4: the final mj_step1 of legacy_step

    def _native_ok(self) -> bool:
        """Whether native.block's compiled stepping and read-outs are available (numba)."""
        if self._block_ok is None:
            from ..native import block as native_block

            type(self)._block_ok = native_block.available()
        return self._block_ok

    def _stepper(self):
        """The native.block.BlockStepper of this model / data (all actuators), or None without numba."""
        if not self._native_ok():
            return None
        b = self._block
        if b is None:
            from ..native.block import BlockStepper

            m = self.mj_model
            b = self._block = BlockStepper(m, self.mj_data, np.arange(m.nu), self._native_reader())
        return b

    def forward(self) -> None:
        """dm_control's ``forward``; the read-out the last step took (:meth:`step_readout`) is dropped."""
        self._stepped = None
        super().forward()

    def set_state(self, physics_state, sig=None) -> None:
        """dm_control's ``set_state``; the read-out the last step took (:meth:`step_readout`) is dropped."""
        self._stepped = None
        super().set_state(physics_state, sig)

    def reset(self, keyframe_id=None) -> None:
        """dm_control's ``reset``; the read-out the last step took (:meth:`step_readout`) is dropped."""
        self._stepped = None
        super().reset(keyframe_id)

    def _block_step(self, plan, rows: np.ndarray) -> bool:
        """Step len(rows) physics steps in one native call, ctrl = rows[k] before step k, and read the
        state they leave (:meth:`step_readout`).

        ``native.block.step_read`` runs the per-step loop of :meth:`step` itself (legacy_step:
        ``mj_step2`` then ``mj_step1`` per step; else ``mj_step``), stopping where MuJoCo reset a bad
        state, so the same trajectory and the same divergence report to the bit, then the read-outs
        of :meth:`readout`; ``plan.substep_advance`` then does the hook's bookkeeping. False (nothing
        done) where this path does not apply: RK4 in legacy_step order (it ends on one more
        ``mj_step1``, which the check covers), no numba, or where ``BlockStepper.usable`` says no (a
        callback through the bindings' Python trampoline, or MuJoCo's arena over half used). True:
        done and checked.
        """
        stepper = self._block if self._block is not None else self._stepper()
        if stepper is None or not stepper.usable():
            return False
        legacy = self.legacy_step
        if legacy and stepper.opt.integrator == _RK4:
            return False
        t0 = stepper.data.time
        k, flat = stepper.step_read(rows, split=legacy)
        plan.substep_advance(self, abs(k))
        h = self._hydro
        if flat is not None and (h is None or h.error is None):
            self._stepped = (flat, stepper.data.time)
            return True  # done, and the state passed _check_state's quick test (in the kernel)
        # k < 0: MuJoCo reset the state in step -k - 1, the last one taken: report that step
        self._check_state(stepper.warnings, t0, float(stepper.out[0]) + stepper.opt.timestep if k < 0 else None)
        return True

    @contextlib.contextmanager
    def check_invalid_state(self):
        """Raise :class:`DivergenceError` (time and cause) if the block leaves the state invalid.

        Invalid: a new MuJoCo warning, a non-finite state, |qvel| > plant.MAX_QVEL, or an
        exception swallowed by the Python hydrodynamics callback (re-raised as RuntimeError).
        Inside ``suppress_physics_errors()`` the message is logged instead of raised.
        """
        d = self.data.ptr
        before, t0 = np.array(d.warning.number), float(d.time)
        self._diverged_at = None
        yield
        self._check_state(before, t0, self._diverged_at)

    def _check_state(self, before, t0: float, diverged_at: float | None) -> None:
        """check_invalid_state's test after a block that started at t0 with warning counts ``before``."""
        d = self.data.ptr
        t = diverged_at if diverged_at is not None else float(d.time)
        if d.time < t0 and diverged_at is None:  # reset inside dm_control's own stepping
            t = t0
        h = self._hydro
        if h is not None and h.error is not None:
            try:
                h.check()
            except RuntimeError as exc:
                raise RuntimeError(f"at t = {t:.3f} s: {exc}") from exc.__cause__
        # fast accept (no new warning, finite qpos, |qvel| <= MAX_QVEL: a NaN fails both tests), else the full check
        if not (d.warning.number != before).any() and np.abs(d.qvel).max() <= plant.MAX_QVEL \
                and math.isfinite(d.qpos.sum()):
            return
        try:
            plant.check_finite(d, t, before=before)
        except plant.DivergenceError as exc:
            if self._warnings_cause_exception:
                raise DivergenceError(str(exc)) from None
            logging.warning("%s", exc)

    @property
    def params(self) -> FishParams:
        """The FishParams the model was built with."""
        return self._params or DEFAULT

    @property
    def hydro(self) -> hydro.Hydro | None:
        """The installed :class:`robofish_mj.hydro.Hydro` (None after :meth:`close`)."""
        return self._hydro

    @property
    def fish_ids(self) -> fishmodel.FishIds:
        """Name -> id lookups of the model (ARCHITECTURE rule 2)."""
        return self._state.ids

    # --- read-outs (NED) ----------------------------------------------------------
    def readout(self) -> Readout:
        """All common read-outs of the current state at once (:class:`Readout`), from precomputed
        indices; the same values as the methods below (which a task may cache per control step)."""
        reader = self._native_reader()
        if reader is False:
            return self._state.read(self.data.ptr, self.fin_thrust())
        return Readout.from_flat(reader.read(), self.fin_thrust())

    def step_readout(self) -> Readout | None:
        """:meth:`readout` of the state the last :meth:`step` left, taken inside its native call, once;
        None where that step took none (the per-step loop, a failed check), where :meth:`forward`,
        :meth:`set_state` or :meth:`reset` ran since, or where the time has changed.

        For the caller that runs right after :meth:`step` (FishTask's ``after_step``, which dm_control
        calls next): ``qpos`` written in between without a ``forward`` is not seen (nor would
        :meth:`readout` see it in the positions and rotations, which ``forward`` computes).
        """
        stepped, self._stepped = self._stepped, None
        if stepped is None or stepped[1] != self.mj_data.time:
            return None
        return Readout.from_flat(stepped[0], self.fin_thrust())

    def _native_reader(self):
        """The native.block.StateReader of this model / data (the compiled FishState.read), or False
        without numba; built once (``_reader``)."""
        if self._reader is not None:
            return self._reader
        if not self._native_ok():
            self._reader = False
            return False
        from ..native.block import StateReader

        self._reader = StateReader(self.mj_model, self.mj_data, self._state.ids)
        return self._reader

    def position_ned(self) -> np.ndarray:
        """Centre of buoyancy in NED (m), (3,)."""
        return self._state.position_ned(self.data.ptr)

    def depth(self) -> float:
        """Depth of the centre of buoyancy, z_NED (m, positive down)."""
        return float(self.position_ned()[2])

    def rotation_ned(self) -> np.ndarray:
        """Body-to-earth rotation in NED axes, (3, 3)."""
        return self._state.rotation_ned(self.data.ptr)

    def euler_ned(self) -> np.ndarray:
        """[roll phi, pitch theta, yaw psi] (rad), zyx, NED; yaw in (-pi, pi], (3,)."""
        return np.array(self._state.euler_ned(self.data.ptr))

    def velocity_body(self) -> np.ndarray:
        """nu = [u, v, w, p, q, r] in the NED body frame at the centre of buoyancy (m/s, rad/s), (6,)."""
        return self._state.velocity_body(self.data.ptr)

    def surge_speed(self) -> float:
        """u, body-x velocity (m/s)."""
        return float(self.velocity_body()[0])

    def joint_angles(self) -> np.ndarray:
        """Tail angles theta_2..theta_5 (rad, joints 2-4 and the passive fin), > 0 toward starboard, (4,)."""
        return self._state.joint_angles(self.data.ptr)

    def ballast(self) -> np.ndarray:
        """Ballast displacements [dl_x (forward), dl_y (starboard)] (m), (2,)."""
        return self._state.ballast(self.data.ptr)

    def tail_tip_ned(self) -> np.ndarray:
        """Fin trailing edge in NED (m), (3,)."""
        return self._state.tail_tip_ned(self.data.ptr)

    def fin_thrust(self) -> float:
        """Fin force along the head's forward axis (N) at the last callback evaluation (0 after close)."""
        return float(self._hydro.last[6]) if self._hydro is not None else 0.0

    def fin_force(self) -> np.ndarray:
        """Total fin force (lift + reactive) in NED earth axes (N) at the last evaluation, (3,)."""
        if self._hydro is None:
            return np.zeros(3)
        last = self._hydro.last
        return NED_FLIP @ (last[0:3] + last[3:6])
