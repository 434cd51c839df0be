"""The closed loop on the MuJoCo model: Autopilot (robofish_mj.control) driving the carp.

:class:`ClosedLoop` owns an :class:`~robofish_mj.control.Autopilot` and a
:class:`~robofish_mj.plant.Plant`, and turns the autopilot's
:class:`~robofish_mj.control.Command` into MuJoCo controls once per physics step
(``step_control``, which a dm-control task may call from ``before_step`` on its own
data). :meth:`ClosedLoop.run` steps the plant with the hydrodynamics installed: per step
in Python, or whole stretches of autopilot samples in the compiled loop
(``robofish_mj.native.loop_kernel``), with the same result to round-off.

The runs on it (step tests, stairs, path tracking; the paper's Tables 1-3) are in
:mod:`robofish_mj.experiments`.
"""

from __future__ import annotations

import ctypes
import math
import time
from dataclasses import replace
from typing import Callable

import numpy as np

from . import hydro, taildrive
from . import model as fishmodel
from .control.autopilot import Autopilot, AutopilotConfig, Command, Measurement, References, next_sample_time
from .control.filters import BEAT_WINDOW, AttitudeFilter
from .control.rlc import RLCState
from .control.speed_map import speed_to_drive
from .native import loop_kernel as native_loop
from .native.block import StateReader, arena_headroom, functions as native_functions
from .params import DEFAULT, FishParams, check_int
from .plant import CHECK_EVERY, DivergenceError, Plant, check_finite, place
from .trajectory import Trajectory

__all__ = ["ClosedLoop"]


class ClosedLoop:
    """An autopilot wired to the MuJoCo carp's actuators.

    Args:
        params: the fish (default DEFAULT).
        config: autopilot gains (default AutopilotConfig()).
        ideal_ballast: True = no rate limit on the ballast commands (D17).
        pattern: tail gait the speed and yaw channels modulate (default "forward").

    Attributes:
        plant: the :class:`~robofish_mj.plant.Plant` it steps; ``model``, ``data`` and ``state``
            (its FishState read-outs) are the plant's (a task may pass its own data to step_control).
        autopilot: the :class:`Autopilot`; call ``follow`` / ``hold`` on it (or use the helpers).
    """

    def __init__(self, params: FishParams | None = None, *, config: AutopilotConfig | None = None,
                 ideal_ballast: bool = False, pattern: str = "forward", model=None,
                 yaw_window: float = BEAT_WINDOW, tilt_window: float = 0.0) -> None:
        self.params = params or DEFAULT
        cfg = config or AutopilotConfig()
        if ideal_ballast:
            cfg = replace(cfg, pitch=replace(cfg.pitch, rate_limit=None), roll=replace(cfg.roll, rate_limit=None))
        self.config = cfg
        self.pattern = pattern
        self.drive = taildrive.tail_drive(self.params, pattern)
        self._phase = 0.0  # beat phase (rad) of the controls last written: integrated, 2 pi f dt per step
        self._ctrl = np.zeros(taildrive.NACT)
        self._dw = np.zeros(taildrive.NACT)  # drive_controls_core's scratch
        self.plant = Plant(self.params, model=model)
        self.model, self.data = self.plant.model, self.plant.data
        self.state = self.plant.state
        self.ids = self.state.ids
        self.autopilot = Autopilot(cfg)
        self._servo_ids = list(self.ids.servos)
        self._motor_ids = list(self.ids.motors)
        self._ballast_ids = list(self.ids.ballasts)
        self._dt = float(self.model.opt.timestep)
        self._next_sample = -math.inf
        self._t_offset = 0.0
        # Beat-averaged attitude feedback over yaw_window (yaw) and tilt_window (pitch, roll) seconds.
        self.filter = AttitudeFilter((tilt_window, tilt_window, yaw_window), cfg.sample_time)

    # --- set-up --------------------------------------------------------------------
    def reset(self, position=(0.0, 0.0, 0.0), yaw: float = 0.0, pitch: float = 0.0, *, speed: float = 0.0,
              command: Command | None = None, data=None) -> None:
        """Put the fish at ``position`` (NED, m; the centre of buoyancy) with heading yaw/pitch (rad).

        Args:
            speed: initial surge speed (m/s) along the body x axis.
            command: the autopilot's initial outputs u(-1); default: the amplitude
                scale that gives ``speed`` and zero bias / ballast.
            data: the MjData to reset (default self.data).
        """
        import mujoco

        m, d = self.model, (self.data if data is None else data)
        place(m, d, self.ids, position, yaw, pitch, speed)
        if command is None:
            command = Command(speed_drive=speed_to_drive(speed) if speed > 0 else 1.0)
        self.autopilot.reset(command=command)
        self.filter.reset(yaw)
        self._next_sample = -math.inf
        self._t_offset = float(d.time)
        self._phase = 0.0
        self._apply(d, command)
        mujoco.mj_forward(m, d)

    def measure(self, data=None) -> Measurement:
        """The autopilot's Measurement now, with the attitude beat-averaged (call once per T_s)."""
        d = self.data if data is None else data
        u = float(self.state.velocity_body(d)[0])
        filt = self.filter(self.state.euler_ned(d))
        return Measurement(self.state.position_ned(d), filt, u)

    # --- the loop ------------------------------------------------------------------
    def step_control(self, data=None) -> Command:
        """Sample the autopilot (once per T_s) and write the tail and ballast controls for the next step.

        Call before each ``mj_step``. The tail gait is evaluated at the end of the
        coming step (as ``openloop.simulate`` does).
        """
        d = self.data if data is None else data
        t = float(d.time) - self._t_offset
        if t >= self._next_sample - 1e-9:
            cmd = self.autopilot.update(t, self.measure(d))
            self._next_sample = t + self.config.sample_time
        else:
            cmd = self.autopilot.command
        self._apply(d, cmd, t + self._dt)
        return cmd

    def _apply(self, d, cmd: Command, t: float | None = None) -> None:
        """Write ``cmd``'s controls for the step ending at t (s); the phase advances by 2 pi f dt first.
        t None: the controls at the present time and phase (reset)."""
        f, a = self.drive.split(cmd.speed_drive, cmd.turn_bias_rad)
        omega = 2.0 * math.pi * f
        if t is None:
            t = float(d.time) - self._t_offset
        else:
            self._phase += omega * self._dt
        s, ds = taildrive.ramp_core(t, self.drive.ramp_time)
        taildrive.drive_controls_core(self._phase, omega, s, ds, *self.drive.core_args, a, cmd.turn_bias_rad,
                                      self._ctrl, self._dw)
        d.ctrl[self._servo_ids] = self._ctrl[:3]
        d.ctrl[self._motor_ids] = self._ctrl[3:]
        d.ctrl[self._ballast_ids] = (cmd.ballast_x_m, cmd.ballast_y_m)

    def run(self, duration: float, *, record_every: int = 10, progress: Callable[[float], None] | None = None,
            native: bool = True) -> Trajectory:
        """Step ``duration`` seconds with the hydrodynamics installed and record every ``record_every`` steps.

        Args:
            native: True (default) = whole stretches of autopilot samples in the compiled loop
                (``robofish_mj.native.loop_kernel``: the same laws in machine code, the same result to
                round-off, tests/test_native.py) wherever it applies (:meth:`compiled_refusal` says why
                not), else per step in Python; False = per step in Python (the reference).

        Returns:
            A :class:`~robofish_mj.trajectory.Trajectory` (t from the reset, s; yaw unwrapped; ``qpos`` for
            replay; ``frequency`` the median tail-beat frequency the speed command used). ``extra``:
            command (n, 4) the autopilot's outputs, ballast (n, 2) m, drive (n, 2) = the tail-beat
            frequency (Hz) and amplitude scale (-) the speed command was split into, compiled (bool),
            setup_time_s (s to install the callbacks and load the compiled loop: numba loads it from
            its cache or compiles it the first time; not in ``wall_time_s``) and limiter_active_fraction (-).
        """
        if not isinstance(native, bool):
            raise ValueError(f"native must be True or False, got {native!r}")
        record_every = check_int("record_every", record_every, 1)
        m, d, plant = self.model, self.data, self.plant
        nstep = int(round(duration / self._dt))
        nrec = nstep // record_every + 1
        rec = np.zeros(nrec, dtype=native_loop.RECORD)
        nq = m.nq
        if nq > native_loop.MAX_NQ:
            raise ValueError(f"the closed loop records at most {native_loop.MAX_NQ} qpos entries; this model has {nq}")
        st = self.state
        wall0 = time.perf_counter()
        k = 0

        def record(cmd) -> None:
            nonlocal k
            r = rec[k]
            r["t"] = d.time - self._t_offset
            r["position"], r["euler"] = st.position_ned(d), st.euler_ned(d)
            r["velocity"], r["joint_angles"] = st.velocity_body(d), st.joint_angles(d)
            r["command"], r["ballast"] = cmd.as_tuple(), st.ballast(d)
            r["drive"] = self.drive.split(cmd.speed_drive, cmd.turn_bias_rad)
            r["tail_tip"], r["fin_thrust"] = st.tail_tip_ned(d), plant.hydro.last[6]
            r["qpos"][:nq] = d.qpos
            k += 1

        nb = self._steps_per_sample
        with plant:
            plant.forward()  # the read-outs of the first row (fin thrust) with the hydrodynamics installed
            why = self.compiled_refusal(record_every) if native else None
            compiled = _CompiledStretch(self, nb, record_every, self._tail_acts) if native and why is None else None
            setup = time.perf_counter() - wall0
            record(self.autopilot.command)
            i = 0
            while i < nstep:
                t = d.time - self._t_offset
                # (the compiled loop steps MuJoCo outside the bindings: only while an arena overflow cannot come)
                if compiled is not None and t >= self._next_sample - 1e-9 and arena_headroom(d):
                    # whole samples up to the plant's next full check or the run's end
                    nsample = min(nstep - i, plant.steps_to_check) // nb
                    if nsample > 0:
                        rows = compiled.run(i, nsample)
                        rec[k:k + len(rows)] = rows
                        k += len(rows)
                        plant.took(nsample * nb)  # the compiled loop stepped the plant's data
                        i_new = i + nsample * nb
                        if progress is not None and i_new // CHECK_EVERY > i // CHECK_EVERY:
                            progress(d.time - self._t_offset)
                        i = i_new
                        continue
                cmd = self.step_control(d)  # samples the autopilot when due; tail and ballast ctrl
                plant.step()  # a reset state at once, the full check every CHECK_EVERY steps
                i += 1
                if progress is not None and i % CHECK_EVERY == 0:
                    progress(d.time - self._t_offset)
                if i % record_every == 0:
                    record(cmd)
            plant.check()
            limiter = plant.hydro.limiter_active_fraction()
        rec = rec[:k]
        euler = rec["euler"].copy()
        euler[:, 2] = np.unwrap(euler[:, 2])
        drive = rec["drive"].copy()
        return Trajectory(
            t=rec["t"].copy(), position_ned=rec["position"].copy(), euler_ned=euler, velocity_body=rec["velocity"].copy(),
            joint_angles=rec["joint_angles"].copy(), fin_thrust=rec["fin_thrust"].copy(),
            tail_tip_ned=rec["tail_tip"].copy(), frequency=float(np.median(drive[:, 0])),
            wall_time_s=time.perf_counter() - wall0 - setup, model="mujoco", qpos=rec["qpos"][:, :nq].copy(),
            extra={"command": rec["command"].copy(), "ballast": rec["ballast"].copy(), "drive": drive,
                   "compiled": compiled is not None, "setup_time_s": setup, "limiter_active_fraction": limiter},
            **fishmodel.snout_geometry(self.params))

    @property
    def _steps_per_sample(self) -> int:
        """Physics steps per autopilot sample (the nearest whole number)."""
        return int(round(self.config.sample_time / self._dt))

    @property
    def _tail_acts(self) -> list:
        """The tail actuators, in the drive's order (servos, then motors)."""
        return self._servo_ids + self._motor_ids

    def compiled_refusal(self, record_every: int = 10) -> str | None:
        """Why :meth:`run` cannot use the compiled loop here (what it needs), or None if it can."""
        import mujoco

        nb, acts = self._steps_per_sample, self._tail_acts

        prev = mujoco.get_mjcb_control()
        if prev is not None and not isinstance(prev, ctypes._CFuncPtr):
            return "no Python control callback (mjcb_control)"
        if not native_loop.available():
            return "numba"
        h = self.plant.hydro  # None outside a run: then what the plant will install (numba is there)
        if not (h.native if h is not None else self.plant.native):
            return "the native hydrodynamics callback"
        if nb <= 1 or abs(nb * self._dt - self.config.sample_time) > 1e-12 or record_every % nb:
            return "a sample time of a whole number (> 1) of physics steps and record_every a multiple of it"
        if self.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
            return "an integrator other than RK4"
        if len(acts) > native_loop.MAX_ACTS:
            return f"at most {native_loop.MAX_ACTS} tail actuators"
        if not _drive_in_range(self.config):
            return "speed/yaw output limits within the gait's ranges"
        return None

    def recoil(self, traj: Trajectory, *, skip_s: float = 2.0) -> dict:
        """Head yaw, snout and surge-ripple amplitudes (:meth:`robofish_mj.trajectory.Trajectory.recoil`)
        of a record of :meth:`run`, after its first ``skip_s`` seconds, per beat of the median tail-beat
        frequency the speed command used there (the cycles the recoil is measured over)."""
        mask = traj.t >= traj.t[0] + skip_s
        f = float(np.median(traj.extra["drive"][mask, 0])) if np.any(mask) else self.params.gait.frequency
        return {**replace(traj, frequency=f).recoil(mask), "median_frequency_Hz": f}


def _drive_in_range(cfg: AutopilotConfig) -> bool:
    """Whether every speed / yaw output the RLC can hold lies inside gait.servo_references's checked ranges
    (amplitude scale [0, 5], bias +-pi/2 rad): the compiled loop applies them without that check."""
    return 0.0 <= cfg.speed.u_min and cfg.speed.u_max <= 5.0 and -math.pi / 2 <= cfg.yaw.u_min and \
        cfg.yaw.u_max <= math.pi / 2


class _CompiledStretch:
    """Runs stretches of a ClosedLoop's samples in :func:`robofish_mj.native.loop_kernel.run_samples`.

    Copies the autopilot's and the attitude filter's memory in and out around each
    stretch, so the Python objects stay the state of record (a stretch may be followed
    by per-step Python steps, or by another stretch).
    """

    def __init__(self, loop: "ClosedLoop", nb: int, record_every: int, acts: list) -> None:
        self.loop, self.nb, self.record_every = loop, nb, record_every
        m, ids = loop.model, loop.ids
        nl = native_loop
        offs = hydro.data_field_offsets(m)
        self.prm = np.zeros(1, dtype=nl.PARAMS)
        p = self.prm[0]  # a view: writes go into the array
        p["time_offset_bytes"], p["qpos_offset"], p["ctrl_offset"] = offs["time"], offs["qpos"], offs["ctrl"]
        p["site_xpos_offset"] = offs["site_xpos"]
        p["te_site"], p["nq"], p["last_addr"] = ids.fin_te, m.nq, loop.plant.hydro.last.ctypes.data
        p["steps_per_sample"], p["record_every"] = nb, record_every
        p["ballast_act"] = loop._ballast_ids
        p["nact"] = len(acts)
        p["acts"][:len(acts)] = acts
        p["dt"], p["split"], p["ramp_time"] = loop._dt, loop.drive.split_args, loop.drive.ramp_time
        self.gains = np.array([[float(x) for x in getattr(loop.config, name).core_args] for name in
                               ("speed", "yaw", "pitch", "roll")])
        self.fns = native_functions()  # mj_step first, as run_samples calls it
        self.read_cfg = StateReader(m, loop.data, ids).cfg
        self.drive_args = loop.drive.core_args
        # load (or compile) the kernel now, in the set-up: a call with no samples
        nl.run_samples(m._address, loop.data._address, self.fns, self.read_cfg, self.prm.copy(), self.gains,
                       np.zeros((4, 4)), np.zeros((1, 1)), np.zeros((1, 3)), np.zeros(0, nl.SAMPLE),
                       *self.drive_args, np.zeros(0, nl.RECORD))

    def run(self, i: int, nsample: int) -> np.ndarray:
        """nsample samples from step i on (the first one due now); returns the record rows, (n,) RECORD."""
        nl, loop, d = native_loop, self.loop, self.loop.data
        ap, prm = loop.autopilot, self.prm
        p = prm[0]
        nb, offset = self.nb, loop._t_offset
        ts = nl.step_times(d.time, loop._dt, nsample * nb)[:-1:nb] - offset  # the sample times (s)
        samples = np.zeros(nsample, dtype=nl.SAMPLE)
        samples["t"] = ts
        path_mode = ap.mode == "path"
        p["path_mode"] = 1 if path_mode else 0
        if path_mode:
            here, ahead, vel, tangent, turn_ff = ap.path_samples(ts)
            samples["turn_ff"], samples["here"], samples["ahead"] = turn_ff, here, ahead
            samples["velocity"], samples["tangent"] = vel, tangent
            samples["setpoint"] = math.nan
            zeta, v_max, look, along, min_distance = ap.path_options
            p["zeta"], p["v_max"], p["min_distance"] = zeta, v_max, min_distance
            p["lookahead"], p["along_track"] = int(look), int(along)
        else:
            samples["setpoint"] = ap.setpoint_samples(ts)
        mem = ap.state()
        rlc = np.array([[c.u, c.e_prev, c.s, float(c.saturated)] for c in mem.controllers])
        speed_buf, speed_count = mem.speed_buffer, mem.speed_count
        fbuf, fcount, yaw_prev, yaw_turns, nwin = loop.filter.state()
        p["speed_count"], p["filter_count"], p["windows"], p["step"] = speed_count, fcount, nwin, i
        p["time_offset"], p["yaw_prev"], p["yaw_turns"], p["phase"] = offset, yaw_prev, yaw_turns, loop._phase
        rec = np.zeros((i + nsample * nb) // self.record_every - i // self.record_every, dtype=nl.RECORD)
        t_abs0 = float(d.time)
        taken = nl.run_samples(loop.model._address, d._address, self.fns, self.read_cfg, prm, self.gains, rlc,
                               speed_buf, fbuf, samples, *self.drive_args, rec)
        if taken == nl.RESET:
            t_bad = t_abs0 + (int(p["step"]) - i) * loop._dt
            check_finite(d, t_bad)
            raise DivergenceError(f"simulation diverged at t = {t_bad:.3f} s: MuJoCo reset the state")
        if taken != nsample * nb:
            raise RuntimeError(f"native closed loop lost the sample clock at t = {d.time - offset:.6f} s "
                               f"(code {taken}); reset() the loop, run it with native=False and report this")
        refs = p["references"]
        t0 = float(ts[0]) if mem.t0 is None else mem.t0
        ap.load_state(replace(
            mem, controllers=tuple(RLCState(float(u), float(e), float(sv), bool(sat)) for u, e, sv, sat in rlc),
            speed_buffer=speed_buf, speed_count=int(p["speed_count"]),
            references=References(*(None if math.isnan(x) else float(x) for x in refs[:4]), speed_feedback=float(refs[4])),
            turn_ff=float(p["turn_ff"]), t0=t0, t_last=float(ts[-1]),
            next_sample=next_sample_time(t0, float(ts[-1]), loop.config.sample_time)))
        loop.filter.restore(int(p["filter_count"]), float(p["yaw_prev"]), float(p["yaw_turns"]))
        loop._phase = float(p["phase"])
        loop._next_sample = float(ts[-1]) + loop.config.sample_time
        return rec
