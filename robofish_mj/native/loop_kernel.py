"""The closed loop compiled: autopilot samples, tail drive and ``mj_step`` in one numba function.

:meth:`robofish_mj.closedloop.ClosedLoop.run` spends most of its time in Python
between physics steps (the measurement, four RLC channels, guidance, the tail
references). Here a whole stretch of autopilot samples runs in machine code:
for each sample it reads the measurement from mjData (the poses the per-step
loop reads), runs the attitude and speed filters, the path references and the
four reaching-law channels, writes the tail and ballast controls and calls
``mj_step`` once per physics step, recording every ``record_every`` steps.

One source (ARCHITECTURE rule 12): every law is the Python function the
reference loop calls, compiled here with ``numba.njit``: the cores of
:mod:`robofish_mj.control.core` (``rlc_core``, ``path_references_core``,
``ring_push`` / ``ring_mean``, ``unwrap_turns``), and the read-outs are
:func:`robofish_mj.native.block.read_state`, which the dm-control tasks read through too.
The tail drive is :func:`robofish_mj.taildrive.drive_controls_core` on the
pattern's Fourier coefficients, at the phase integrated step by step from the
frequency :func:`~robofish_mj.taildrive.split_drive_core` gives the speed command
(both compiled from the functions the per-step loop calls). What Python keeps:
reading the path and the set points at the sample times (vectorised, before each
stretch), the divergence checks and progress between stretches, and the autopilot objects, whose memory is copied in and out
(:class:`~robofish_mj.control.autopilot.Autopilot` stays the reference and the
state of record). ``tests/test_native.py`` checks the result against the per-step loop.

The kernel's inputs and outputs are NumPy structured arrays, read and written by field name:
:data:`PARAMS` (one row: mjData offsets, ids, options and the memory a stretch carries on),
:data:`SAMPLE` (one per autopilot sample) and :data:`RECORD` (one per recorded step).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import taildrive
from ..control import core
from ..hydro_core import LAST_SIZE
from ..plant import step_times
from . import _ffi
from ._ffi import available

__all__ = ["available", "run_samples", "step_times", "PARAMS", "SAMPLE", "RECORD", "MAX_ACTS", "MAX_NQ",
           "LOST_TIME", "RESET"]

MAX_ACTS = 8  # tail actuators the kernel drives
MAX_NQ = 16  # qpos entries a record row holds (a robofish model has 13)
_I, _F = np.int64, np.float64
# What run_samples reads from and writes back into its one-row parameter array ("read/written": the
# memory the stretch carries on; the rest is constant over a run).
PARAMS = np.dtype([
    # mjData byte offsets (data_field_offsets)
    ("time_offset_bytes", _I), ("qpos_offset", _I), ("ctrl_offset", _I), ("site_xpos_offset", _I),
    ("te_site", _I),  # the fin's trailing edge (site id)
    ("nq", _I),  # qpos entries recorded
    ("last_addr", _I),  # address of Hydro.last (float64): the fin read-out of the step's forward pass
    ("steps_per_sample", _I), ("record_every", _I),
    ("step", _I),  # physics steps taken since the run began (read/written)
    ("speed_count", _I), ("filter_count", _I),  # ring-buffer counters (read/written)
    ("path_mode", _I), ("lookahead", _I), ("along_track", _I),  # 0/1 flags of the guidance
    ("windows", _I, 3),  # attitude filter windows (roll, pitch, yaw), samples
    ("ballast_act", _I, 2),
    ("nact", _I), ("acts", _I, MAX_ACTS),  # the tail actuators, in the drive's order
    ("dt", _F),  # physics step (s)
    ("time_offset", _F),  # d.time at the run's t = 0 (s)
    ("zeta", _F), ("v_max", _F), ("min_distance", _F),  # guidance: 1/s, m/s, m
    ("yaw_prev", _F), ("yaw_turns", _F),  # yaw unwrapping memory (rad, turns; read/written)
    ("references", _F, 5),  # last references (speed, yaw, pitch, roll; NaN = open loop) and speed feedback (written)
    ("phase", _F),  # the beat phase (rad, read/written)
    ("ramp_time", _F),  # s
    ("split", _F, 5),  # the drive split's f_ref, f_min, f_max (Hz), theta_max, joint limit (rad)
    ("turn_ff", _F),  # the last sample's turning bias fed forward (rad, written)
])
# One autopilot sample's inputs: its predicted time (s), path(t), path(t + look-ahead), path'(t) (NED, m, m/s),
# the tangent (pitch, yaw) (rad), the set points (speed, yaw, pitch, roll; NaN = open loop) and the turning
# bias fed forward (rad; 0 in set-point mode).
SAMPLE = np.dtype([("t", _F), ("here", _F, 3), ("ahead", _F, 3), ("velocity", _F, 3), ("tangent", _F, 2),
                   ("setpoint", _F, 4), ("turn_ff", _F)])
# One record row: t (s), position NED (m), euler (rad, yaw wrapped), body velocity [u, v, w, p, q, r] (m/s, rad/s),
# command (4), ballast qpos (m, 2), chain joint angles (rad, 4), drive (frequency Hz, amplitude scale), the fin's
# trailing edge NED (m), the fin thrust (N) and qpos (its first PARAMS.nq entries).
RECORD = np.dtype([("t", _F), ("position", _F, 3), ("euler", _F, 3), ("velocity", _F, 6), ("command", _F, 4),
                   ("ballast", _F, 2), ("joint_angles", _F, 4), ("drive", _F, 2), ("tail_tip", _F, 3),
                   ("fin_thrust", _F), ("qpos", _F, MAX_NQ)])
# Return codes of run_samples besides the number of steps taken (>= 0).
LOST_TIME, RESET = -1, -2


if _ffi.numba is not None:
    import numba

    from ._ffi import as_voidptr as _ptr
    from ._ffi import call_passive, jit_same_source
    from .block import READ_SIZE, read_state
    from ._ffi import load_i64 as _load

    _same = jit_same_source
    wrap_scalar = numba.njit(cache=True)(core.wrap_scalar)
    tangent_core = numba.njit(cache=True)(core.tangent_core)
    pursuit_core = _same(core.pursuit_core, tangent_core=tangent_core, wrap_scalar=wrap_scalar)
    path_references_core = _same(core.path_references_core, pursuit_core=pursuit_core, wrap_scalar=wrap_scalar)
    rlc_core = _same(core.rlc_core, wrap_scalar=wrap_scalar)
    turn_with_feedforward = numba.njit(cache=True)(core.turn_with_feedforward)
    ring_push = numba.njit(cache=True)(core.ring_push)
    ring_mean = numba.njit(cache=True)(core.ring_mean)
    unwrap_turns = numba.njit(cache=True)(core.unwrap_turns)
    remainder_2pi = numba.njit(cache=True)(core.remainder_2pi)
    split_drive_core = numba.njit(cache=True)(taildrive.split_drive_core)
    drive_controls_core = numba.njit(cache=True)(taildrive.drive_controls_core)
    ramp_core = numba.njit(cache=True)(taildrive.ramp_core)

    @numba.njit(cache=True)
    def run_samples(m, d, fns, read_cfg, prm, gains, rlc, speed_buf, filter_buf, samples, drive_cos, drive_sin,
                    bias_gain, rate_gain, rec):
        """Run len(samples) autopilot samples of ``steps_per_sample`` physics steps each; see the module docstring.

        Args:
            m, d: mjModel and mjData addresses.
            fns: ``native.block.functions()``: libmujoco addresses, mj_step first.
            read_cfg: ``native.block.StateReader(model, data, ids).cfg``: what ``read_state`` reads.
            prm: (1,) PARAMS; its read/written fields carry the memory on.
            gains: (4, 11) the speed, yaw, pitch and roll channels' ``rlc_core`` arguments.
            rlc: (4, 4) the channels' (u, e_prev, s, saturated) memory (read/written).
            speed_buf, filter_buf: the speed (n, 1) and attitude (n, 3) ring buffers (read/written).
            samples: (n,) SAMPLE.
            drive_cos, drive_sin, bias_gain, rate_gain: the tail drive (``TailDrive.core_args``).
            rec: RECORD rows, written at every step count that is a multiple of ``record_every``.

        Returns:
            The number of physics steps taken, or LOST_TIME (d.time is not the predicted
            sample time) or RESET (MuJoCo reset a bad state: d.time went back).
        """
        p = prm[0]
        time = numba.carray(_ptr(d + p.time_offset_bytes), (1,), np.float64)
        ctrl = numba.carray(_ptr(_load(d + p.ctrl_offset)), (1 << 20,), np.float64)
        qpos = numba.carray(_ptr(_load(d + p.qpos_offset)), (1 << 20,), np.float64)
        site_xpos = numba.carray(_ptr(_load(d + p.site_xpos_offset)), (1 << 20,), np.float64)
        last = numba.carray(_ptr(p.last_addr), (LAST_SIZE,), np.float64)
        nb, every, nact = p.steps_per_sample, p.record_every, p.nact
        dt, offset = p.dt, p.time_offset
        vel = np.zeros(6)
        rn = np.zeros((3, 3))
        st = np.zeros(READ_SIZE)  # read_state: position 0:3, euler 12:15, velocity 15:21, joints 21:25, ballast 25:27
        row3 = np.zeros(3)
        row1 = np.zeros(1)
        refs = np.zeros(4)
        feedback = np.zeros(4)
        tail = np.zeros(drive_cos.shape[1])
        dw = np.zeros(drive_cos.shape[1])  # drive_controls_core's scratch
        two_pi = 2.0 * np.pi
        step = p.step
        nrec = 0
        taken = 0
        for k in range(samples.shape[0]):
            s = samples[k]
            t = time[0] - offset
            if abs(t - s.t) > 1e-9:
                return LOST_TIME
            # measurement: closedloop.ClosedLoop.measure
            read_state(read_cfg, vel, rn, st)
            yaw_c, p.yaw_turns = unwrap_turns(st[14], p.yaw_prev, p.yaw_turns)
            p.yaw_prev = st[14]
            row3[0], row3[1], row3[2] = st[12], st[13], yaw_c
            p.filter_count = ring_push(filter_buf, p.filter_count, row3)
            cnt = p.filter_count
            roll_f = ring_mean(filter_buf, cnt, 0, p.windows[0])
            pitch_f = ring_mean(filter_buf, cnt, 1, p.windows[1])
            yaw_f = remainder_2pi(ring_mean(filter_buf, cnt, 2, p.windows[2]))
            # autopilot sample: Autopilot._sample
            row1[0] = st[15]  # surge u at the centre of buoyancy (m/s)
            p.speed_count = ring_push(speed_buf, p.speed_count, row1)
            v_fb = ring_mean(speed_buf, p.speed_count, 0, speed_buf.shape[0])
            if p.path_mode != 0:
                here, ahead, vel_p, tan = s.here, s.ahead, s.velocity, s.tangent
                v_ref, psi_ref, theta_ref = path_references_core(
                    st[0], st[1], st[2], here[0], here[1], here[2], ahead[0], ahead[1], ahead[2],
                    vel_p[0], vel_p[1], vel_p[2], tan[0], tan[1], p.zeta, p.v_max, p.lookahead != 0,
                    p.along_track != 0, p.min_distance)
                refs[0], refs[1], refs[2], refs[3] = v_ref, psi_ref, theta_ref, 0.0
            else:
                for c in range(4):
                    refs[c] = s.setpoint[c]
            feedback[0], feedback[1], feedback[2], feedback[3] = v_fb, yaw_f, pitch_f, roll_f
            for c in range(4):
                if refs[c] == refs[c]:  # NaN = open loop: hold the output
                    g = gains[c]
                    u, e, s_, sat = rlc_core(rlc[c, 0], rlc[c, 1], refs[c], feedback[c], g[0], g[1], g[2], g[3],
                                             g[4], g[5], g[6], g[7], g[8], g[9], g[10] != 0.0)
                    rlc[c, 0], rlc[c, 1], rlc[c, 2], rlc[c, 3] = u, e, s_, 1.0 if sat else 0.0
                p.references[c] = refs[c]
            p.references[4] = v_fb
            # nb physics steps: closedloop.ClosedLoop._apply + mj_step
            b = rlc[1, 0]
            if s.turn_ff != 0.0:  # Autopilot._current_command
                b = turn_with_feedforward(b, s.turn_ff, gains[1, 6], gains[1, 7])
            p.turn_ff = s.turn_ff
            sp = p.split
            f, a = split_drive_core(rlc[0, 0], b, sp[0], sp[1], sp[2], sp[3], sp[4])
            omega = two_pi * f
            for j in range(nb):
                p.phase += omega * dt
                sr, dsr = ramp_core(time[0] - offset + dt, p.ramp_time)
                drive_controls_core(p.phase, omega, sr, dsr, drive_cos, drive_sin, bias_gain, rate_gain, a, b, tail,
                                    dw)
                for q in range(nact):
                    ctrl[p.acts[q]] = tail[q]
                ctrl[p.ballast_act[0]] = rlc[2, 0]
                ctrl[p.ballast_act[1]] = rlc[3, 0]
                t_before = time[0]
                call_passive(fns[0], m, d)  # mj_step(m, d): same void(m, d) signature
                taken += 1
                step += 1
                if time[0] < t_before + 0.5 * dt:
                    p.step = step
                    return RESET
                if step % every == 0:
                    read_state(read_cfg, vel, rn, st)
                    r = rec[nrec]
                    r.t = time[0] - offset
                    for i in range(3):
                        r.position[i] = st[i]
                        r.euler[i] = st[12 + i]
                    for i in range(6):
                        r.velocity[i] = st[15 + i]
                    te = 3 * p.te_site
                    r.tail_tip[0], r.tail_tip[1], r.tail_tip[2] = site_xpos[te], -site_xpos[te + 1], -site_xpos[te + 2]
                    r.fin_thrust = last[6]
                    for i in range(p.nq):
                        r.qpos[i] = qpos[i]
                    for c in range(4):
                        r.command[c] = rlc[c, 0]
                    r.command[1] = b
                    for i in range(2):
                        r.ballast[i] = st[25 + i]
                    for i in range(4):
                        r.joint_angles[i] = st[21 + i]
                    r.drive[0], r.drive[1] = f, a
                    nrec += 1
        p.step = step
        return taken


if _ffi.numba is not None:
    _here = Path(__file__).resolve().parent
    _ffi.drop_stale_cache(
        "robofish_native_loop.stamp",
        [_here / "loop_kernel.py", _here / "_ffi.py", _here / "block.py", _here.parent / "model.py",
         _here.parent / "control" / "core.py", _here.parent / "taildrive.py", _here.parent / "hydro_core.py"],
        [wrap_scalar, tangent_core, pursuit_core, path_references_core, rlc_core, ring_push, ring_mean, unwrap_turns,
         remainder_2pi, turn_with_feedforward, split_drive_core, drive_controls_core, ramp_core, run_samples],
    )

