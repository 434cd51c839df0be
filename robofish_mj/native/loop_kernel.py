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
``ring_push`` / ``ring_mean``, ``unwrap_turns``) and :func:`robofish_mj.model.euler_zyx`.
The tail drive is :func:`robofish_mj.taildrive.drive_controls_core` on the
pattern's Fourier coefficients, at the phase integrated step by step from the
frequency :func:`~robofish_mj.taildrive.split_drive_core` gives the speed command
(both compiled from the functions the per-step loop calls). What Python keeps:
reading the path and the set points at the sample times (vectorised, before each
stretch), the divergence checks and progress between stretches, and the autopilot objects, whose memory is copied in and out
(:class:`~robofish_mj.control.autopilot.Autopilot` stays the reference and the
state of record). ``tests/test_native.py`` checks the result against the per-step loop.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from .. import taildrive
from ..control import core
from ..model import euler_zyx as _euler_zyx
from . import _ffi
from ._ffi import available, mujoco_library

__all__ = ["available", "run_samples", "step_times", "REC_COLUMNS",
           "I_NB", "I_RECORD_EVERY", "I_STEP0", "I_SPEED_COUNT", "I_FILTER_COUNT", "I_PATH", "F_YAW_PREV",
           "F_YAW_TURNS"]

# Columns of the record rows the kernel writes: t (s), position NED (m), euler (rad, yaw wrapped),
# u (m/s), command (4), ballast qpos (m, 2), chain joint angles (rad, 4), drive (frequency Hz, amplitude scale).
REC_COLUMNS = {"t": (0, 1), "position": (1, 4), "euler": (4, 7), "u": (7, 8), "command": (8, 12),
               "ballast": (12, 14), "joint_angles": (14, 18), "drive": (18, 20)}
NREC = 20
# Per-sample input columns: predicted sample time t (s), path(t) (3), path(t + look-ahead) (3),
# path'(t) (3), tangent (pitch, yaw) (2), set points (speed, yaw, pitch, roll; NaN = open loop) (4), the
# turning bias fed forward (rad; 0 in set-point mode).
S_T, S_HERE, S_AHEAD, S_VEL, S_TAN, S_SET, S_FF, NS = 0, 1, 4, 7, 10, 12, 16, 17

# iprm (int64): mjData byte offsets, ids, counters (the counters are read and written back).
(I_TIME, I_QPOS, I_CTRL, I_XMAT, I_SITE_XPOS, I_HEAD, I_CB, I_OBJTYPE, I_NB, I_RECORD_EVERY, I_STEP0,
 I_SPEED_COUNT, I_FILTER_COUNT, I_PATH, I_LOOKAHEAD, I_ALONG, I_WIN, I_BALLAST_ACT, I_BALLAST_QPOS, I_CHAIN_QPOS,
 I_NACT, I_ACTS) = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 19, 21, 23, 27, 28)
MAX_ACTS = 8
NI = I_ACTS + MAX_ACTS
# fprm (float64): dt (s), time offset (s), zeta (1/s), v_max (m/s), min distance (m), yaw filter memory (rad),
# then the last references (speed, yaw, pitch, roll, speed feedback), the beat phase (rad, read and written),
# the ramp time (s) and the drive split's (f_ref, f_min, f_max (Hz), theta_max, joint limit (rad)).
# and the last sample's turning bias fed forward (rad, written).
F_DT, F_OFFSET, F_ZETA, F_VMAX, F_MIND, F_YAW_PREV, F_YAW_TURNS, F_REFS, F_PHASE, F_RAMP, F_SPLIT, F_FF, NF = (
    0, 1, 2, 3, 4, 5, 6, 7, 12, 13, 14, 19, 20)
# Return codes of run_samples besides the number of steps taken (>= 0).
LOST_TIME, RESET = -1, -2


def step_times(t_abs0: float, dt: float, nstep: int) -> np.ndarray:
    """d.time after 0..nstep steps from t_abs0 (s), (nstep + 1,): MuJoCo adds dt once per step, in this order."""
    return np.add.accumulate(np.concatenate(([float(t_abs0)], np.full(int(nstep), float(dt)))))


if _ffi.numba is not None:
    import numba

    from ._ffi import as_voidptr as _ptr
    from ._ffi import call_objvel, call_passive, jit_same_source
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
    euler_zyx = numba.njit(cache=True)(_euler_zyx)
    split_drive_core = numba.njit(cache=True)(taildrive.split_drive_core)
    drive_controls_core = numba.njit(cache=True)(taildrive.drive_controls_core)
    ramp_core = numba.njit(cache=True)(taildrive.ramp_core)

    @numba.njit(cache=True)
    def _read_state(m, d, iprm, fns, vel, rn, out):
        """out[0:8] = position NED (3), euler NED (3), u, (unused): what FishState reads (NED flips)."""
        site_xpos = numba.carray(_ptr(_load(d + iprm[I_SITE_XPOS]) + 24 * iprm[I_CB]), (3,), np.float64)
        xm = numba.carray(_ptr(_load(d + iprm[I_XMAT]) + 72 * iprm[I_HEAD]), (3, 3), np.float64)
        call_objvel(fns[0], m, d, iprm[I_OBJTYPE], iprm[I_CB], vel.ctypes.data, 1)
        f = (1.0, -1.0, -1.0)  # NED_FLIP = diag(1, -1, -1): R_ned = F R F
        for i in range(3):
            out[i] = f[i] * site_xpos[i]
            for j in range(3):
                rn[i, j] = f[i] * f[j] * xm[i, j]
        roll, pitch, yaw = euler_zyx(rn)
        out[3], out[4], out[5] = roll, pitch, yaw
        out[6] = vel[3]  # body-x velocity at the centre of buoyancy (m/s)

    @numba.njit(cache=True)
    def run_samples(m, d, fns, iprm, fprm, gains, rlc, speed_buf, filter_buf, samples, drive_cos, drive_sin,
                    bias_gain, rate_gain, rec):
        """Run samples.shape[0] autopilot samples of I_NB physics steps each; see the module docstring.

        Returns the number of physics steps taken, or LOST_TIME (d.time is not the predicted
        sample time) or RESET (MuJoCo reset a bad state: d.time went back). Updates the
        memory in iprm / fprm / rlc / speed_buf / filter_buf; rows of ``rec`` are written at
        every step count that is a multiple of I_RECORD_EVERY (counted from iprm[I_STEP0]).
        """
        time = numba.carray(_ptr(d + iprm[I_TIME]), (1,), np.float64)
        ctrl = numba.carray(_ptr(_load(d + iprm[I_CTRL])), (1 << 20,), np.float64)
        qpos = numba.carray(_ptr(_load(d + iprm[I_QPOS])), (1 << 20,), np.float64)
        nb, every, nact = iprm[I_NB], iprm[I_RECORD_EVERY], iprm[I_NACT]
        dt, offset = fprm[F_DT], fprm[F_OFFSET]
        vel = np.zeros(6)
        rn = np.zeros((3, 3))
        st = np.zeros(8)
        row3 = np.zeros(3)
        row1 = np.zeros(1)
        refs = np.zeros(4)
        feedback = np.zeros(4)
        tail = np.zeros(drive_cos.shape[1])
        two_pi = 2.0 * np.pi
        step = iprm[I_STEP0]
        nrec = 0
        taken = 0
        for k in range(samples.shape[0]):
            t = time[0] - offset
            if abs(t - samples[k, S_T]) > 1e-9:
                return LOST_TIME
            # measurement: closedloop.ClosedLoop.measure
            _read_state(m, d, iprm, fns, vel, rn, st)
            yaw_c, fprm[F_YAW_TURNS] = unwrap_turns(st[5], fprm[F_YAW_PREV], fprm[F_YAW_TURNS])
            fprm[F_YAW_PREV] = st[5]
            row3[0], row3[1], row3[2] = st[3], st[4], yaw_c
            iprm[I_FILTER_COUNT] = ring_push(filter_buf, iprm[I_FILTER_COUNT], row3)
            cnt = iprm[I_FILTER_COUNT]
            roll_f = ring_mean(filter_buf, cnt, 0, iprm[I_WIN])
            pitch_f = ring_mean(filter_buf, cnt, 1, iprm[I_WIN + 1])
            yaw_f = remainder_2pi(ring_mean(filter_buf, cnt, 2, iprm[I_WIN + 2]))
            # autopilot sample: Autopilot._sample
            row1[0] = st[6]
            iprm[I_SPEED_COUNT] = ring_push(speed_buf, iprm[I_SPEED_COUNT], row1)
            v_fb = ring_mean(speed_buf, iprm[I_SPEED_COUNT], 0, speed_buf.shape[0])
            if iprm[I_PATH] != 0:
                s = samples[k]
                v_ref, psi_ref, theta_ref = path_references_core(
                    st[0], st[1], st[2], s[S_HERE], s[S_HERE + 1], s[S_HERE + 2], s[S_AHEAD], s[S_AHEAD + 1],
                    s[S_AHEAD + 2], s[S_VEL], s[S_VEL + 1], s[S_VEL + 2], s[S_TAN], s[S_TAN + 1], fprm[F_ZETA],
                    fprm[F_VMAX], iprm[I_LOOKAHEAD] != 0, iprm[I_ALONG] != 0, fprm[F_MIND])
                refs[0], refs[1], refs[2], refs[3] = v_ref, psi_ref, theta_ref, 0.0
            else:
                for c in range(4):
                    refs[c] = samples[k, S_SET + c]
            feedback[0], feedback[1], feedback[2], feedback[3] = v_fb, yaw_f, pitch_f, roll_f
            for c in range(4):
                if refs[c] == refs[c]:  # NaN = open loop: hold the output
                    g = gains[c]
                    u, e, s_, sat = rlc_core(rlc[c, 0], rlc[c, 1], refs[c], feedback[c], g[0], g[1], g[2], g[3],
                                             g[4], g[5], g[6], g[7], g[8], g[9], g[10] != 0.0)
                    rlc[c, 0], rlc[c, 1], rlc[c, 2], rlc[c, 3] = u, e, s_, 1.0 if sat else 0.0
                fprm[F_REFS + c] = refs[c]
            fprm[F_REFS + 4] = v_fb
            # nb physics steps: closedloop.ClosedLoop._apply + mj_step
            b = rlc[1, 0]
            if samples[k, S_FF] != 0.0:  # Autopilot._current_command
                b = turn_with_feedforward(b, samples[k, S_FF], gains[1, 6], gains[1, 7])
            fprm[F_FF] = samples[k, S_FF]
            f, a = split_drive_core(rlc[0, 0], b, fprm[F_SPLIT], fprm[F_SPLIT + 1], fprm[F_SPLIT + 2],
                                    fprm[F_SPLIT + 3], fprm[F_SPLIT + 4])
            omega = two_pi * f
            for j in range(nb):
                fprm[F_PHASE] += omega * dt
                sr, dsr = ramp_core(time[0] - offset + dt, fprm[F_RAMP])
                drive_controls_core(fprm[F_PHASE], omega, sr, dsr, drive_cos, drive_sin, bias_gain, rate_gain, a, b,
                                    tail)
                for q in range(nact):
                    ctrl[iprm[I_ACTS + q]] = tail[q]
                ctrl[iprm[I_BALLAST_ACT]] = rlc[2, 0]
                ctrl[iprm[I_BALLAST_ACT + 1]] = rlc[3, 0]
                t_before = time[0]
                call_passive(fns[1], m, d)  # mj_step(m, d): same void(m, d) signature
                taken += 1
                step += 1
                if time[0] < t_before + 0.5 * dt:
                    iprm[I_STEP0] = step
                    return RESET
                if step % every == 0:
                    _read_state(m, d, iprm, fns, vel, rn, st)
                    out = rec[nrec]
                    out[0] = time[0] - offset
                    for i in range(7):
                        out[1 + i] = st[i]
                    for c in range(4):
                        out[8 + c] = rlc[c, 0]
                    out[9] = b
                    out[12] = qpos[iprm[I_BALLAST_QPOS]]
                    out[13] = qpos[iprm[I_BALLAST_QPOS + 1]]
                    for i in range(4):
                        out[14 + i] = qpos[iprm[I_CHAIN_QPOS + i]]
                    out[18], out[19] = f, a
                    nrec += 1
        iprm[I_STEP0] = step
        return taken


if _ffi.numba is not None:
    _here = Path(__file__).resolve().parent
    _ffi.drop_stale_cache(
        "robofish_native_loop.stamp",
        [_here / "loop_kernel.py", _here / "_ffi.py", _here.parent / "model.py", _here.parent / "control" / "core.py",
         _here.parent / "taildrive.py"],
        [wrap_scalar, tangent_core, pursuit_core, path_references_core, rlc_core, ring_push, ring_mean, unwrap_turns,
         remainder_2pi, turn_with_feedforward, euler_zyx, split_drive_core, drive_controls_core, ramp_core, _read_state, run_samples],
    )


def functions() -> np.ndarray:
    """[mj_objectVelocity, mj_step] addresses (int64), as run_samples takes them."""
    lib = mujoco_library()
    return np.array([ctypes.cast(lib.mj_objectVelocity, ctypes.c_void_p).value,
                     ctypes.cast(lib.mj_step, ctypes.c_void_p).value], dtype=np.int64)
