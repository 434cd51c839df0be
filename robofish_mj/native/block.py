"""A control step in one native call: a row of ctrl, then one physics step, for each row.

The dm-control tasks act every 10 physics steps, but the tail's servo references change
every step (the beat). Written from Python every step they cost more than the physics. The
task plans the rows of a whole control step at once (``robofish_mj.taildrive``), and
:func:`step_rows`, a numba function, runs the per-step loop itself: ``d.ctrl[acts] = rows[k]``,
then ``mj_step`` (or, in dm_control's ``legacy_step`` order, ``mj_step2`` then ``mj_step1``),
called through libmujoco's addresses, stopping after a step in which MuJoCo reset a bad state
(``d.time`` did not advance), as the Python loop does. The same calls in the same order as that
loop, so the same trajectory to the bit (``tests/test_tasks.py`` checks it), with no Python per
physics step and no control callback to install. :func:`step_read` adds the common read-outs of the
state it leaves (:func:`read_state`), so a task's control step is one call.

It runs without the GIL. It calls MuJoCo outside the bindings, which turn MuJoCo's own errors
(``mju_error``, e.g. "mj_stackAlloc: out of memory") into Python exceptions only around their own
calls: here such an error ends the process. :meth:`BlockStepper.usable` says where it may run: no
callback installed through the bindings' Python trampoline (ctypes and numba callbacks are fine;
ctypes takes the GIL back for a Python one), and MuJoCo's arena at most half used so far (its
overflow is the error a step can meet). Elsewhere the caller steps through the bindings.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco
import numpy as np

from . import _ffi
from ._ffi import available, data_field_offsets, mujoco_library

__all__ = ["BlockStepper", "StateReader", "available", "arena_headroom", "step_rows", "read_state", "step_read",
           "READ_SIZE"]

READ_SIZE = 27  # entries of read_state's output


if _ffi.numba is not None:
    import numba

    from ..model import euler_zyx as _euler_zyx
    from ._ffi import as_voidptr, call_objvel, call_passive, load_i64

    euler_zyx = numba.njit(cache=True)(_euler_zyx)

    @numba.njit(cache=True)
    def read_state(cfg, vel, rn, out):
        """The common read-outs of ``plant.FishState.read``, in NED, into out (READ_SIZE,).

        out: position of the centre of buoyancy (3, m), body-to-earth rotation (9, row-major),
        euler roll, pitch, yaw (3, rad), body velocity [u, v, w, p, q, r] (6, m/s, rad/s), chain
        joint angles (4, rad), ballast displacements (2, m). NED = F (MuJoCo) with F = diag(1, -1, -1);
        R_ned = F R F (docs/model.md, "Frames and states").

        Args:
            cfg: [mjModel address, mjData address, mj_objectVelocity's address, mjData byte offsets of
                the site_xpos, xmat and qpos pointers, cb site, head body, chain qpos (4), ballast qpos (2),
                mjOBJ_SITE] (:class:`StateReader`).
            vel (6,), rn (3, 3): scratch.
        """
        m, d = cfg[0], cfg[1]
        site_xpos = numba.carray(as_voidptr(load_i64(d + cfg[3]) + 24 * cfg[6]), (3,), np.float64)
        xm = numba.carray(as_voidptr(load_i64(d + cfg[4]) + 72 * cfg[7]), (3, 3), np.float64)
        qpos = numba.carray(as_voidptr(load_i64(d + cfg[5])), (1 << 20,), np.float64)
        f = (1.0, -1.0, -1.0)
        for i in range(3):
            out[i] = site_xpos[i] * f[i]
            for j in range(3):
                rn[i, j] = xm[i, j] * (f[i] * f[j])
                out[3 + 3 * i + j] = rn[i, j]
        out[12], out[13], out[14] = euler_zyx(rn)
        call_objvel(cfg[2], m, d, cfg[14], cfg[6], vel.ctypes.data, 1)  # [angular; linear], site frame
        out[15], out[16], out[17] = vel[3], -vel[4], -vel[5]
        out[18], out[19], out[20] = vel[0], -vel[1], -vel[2]
        for i in range(4):
            out[21 + i] = qpos[cfg[8 + i]]
        for i in range(2):
            out[25 + i] = qpos[cfg[12 + i]]

    @numba.njit(cache=True, nogil=True)
    def step_rows(cfg, rows, split, max_qvel, out, warnings):
        """For each row k: d->ctrl[acts] = rows[k], then one physics step; then the state's quick check.

        Args:
            cfg: [mjModel address, mjData address, mj_step, mj_step1, mj_step2 addresses, mjData byte
                offsets of time, the ctrl, qpos and qvel pointers and warning[0].number, mjNWARNING, nq,
                nv, nact, the nact actuator ids] (:class:`BlockStepper`).
            rows: (n, nact) controls.
            split: 1 for dm_control's legacy_step order (``mj_step1`` of the present state has run:
                each step is ``mj_step2`` then ``mj_step1``), 0 for ``mj_step``.
            max_qvel: the largest |qvel| the quick check accepts (m/s, rad/s).
            out: (2,) written: d->time before the last step taken (s); 1.0 if the state passed the
                quick check (no new MuJoCo warning, qpos finite, every |qvel| <= max_qvel: a NaN fails), else 0.0.
            warnings: (mjNWARNING,) int32, written: the warning counts before the first step.

        Returns:
            n when every step advanced the time; -(k + 1) when MuJoCo reset the state in step k
            (the steps after it are not taken).
        """
        m, d = cfg[0], cfg[1]
        time = numba.carray(as_voidptr(d + cfg[5]), (1,), np.float64)
        ctrl = numba.carray(as_voidptr(load_i64(d + cfg[6])), (1 << 20,), np.float64)
        nwarn, nq, nv, nact = cfg[10], cfg[11], cfg[12], cfg[13]
        # mjWarningStat is {int lastinfo; int number}: from warning[0].number, every other int32
        warn = numba.carray(as_voidptr(d + cfg[9]), (2 * nwarn - 1,), np.int32)
        for i in range(nwarn):
            warnings[i] = warn[2 * i]
        taken = rows.shape[0]
        for k in range(rows.shape[0]):
            for j in range(nact):
                ctrl[cfg[14 + j]] = rows[k, j]
            t = time[0]
            out[0] = t
            if split:
                call_passive(cfg[4], m, d)  # mj_step2(m, d): the same void(m, d) signature
                call_passive(cfg[3], m, d)  # mj_step1
            else:
                call_passive(cfg[2], m, d)  # mj_step
            if time[0] <= t:
                taken = -(k + 1)
                break
        ok = 1.0
        for i in range(nwarn):
            if warn[2 * i] != warnings[i]:
                ok = 0.0
        qpos = numba.carray(as_voidptr(load_i64(d + cfg[7])), (nq,), np.float64)
        qvel = numba.carray(as_voidptr(load_i64(d + cfg[8])), (nv,), np.float64)
        total = 0.0
        for i in range(nq):
            total += qpos[i]
        if not np.isfinite(total):
            ok = 0.0
        for i in range(nv):
            if not abs(qvel[i]) <= max_qvel:
                ok = 0.0
        out[1] = ok
        return taken

    @numba.njit(cache=True, nogil=True)
    def step_read(cfg, rows, out, warnings, vel, rn, flat):
        """:func:`step_rows`, then :func:`read_state` into flat (READ_SIZE,) where every step advanced
        the time and the state passed the quick check (``out[3] == 1.0``; else flat is not written): a
        control step's physics and its read-outs in one call.

        cfg: :func:`step_rows`'s cfg, then :func:`read_state`'s (:meth:`BlockStepper.step_read`); out (4,):
        [split (1.0: legacy_step order), max_qvel] read, then [d.time before the last step taken,
        quick check passed] written (:func:`step_rows`'s out); vel (6,), rn (3, 3): read_state's scratch.
        Returns as :func:`step_rows`.
        """
        n_step_cfg = 14 + cfg[13]
        taken = step_rows(cfg[:n_step_cfg], rows, 1 if out[0] == 1.0 else 0, out[1], out[2:], warnings)
        if taken > 0 and out[3] == 1.0:
            read_state(cfg[n_step_cfg:], vel, rn, flat)
        return taken

    _here = Path(__file__).resolve().parent
    _ffi.drop_stale_cache("robofish_native_block.stamp", [_here / "block.py", _here / "_ffi.py", _here.parent / "model.py"],
                          [step_rows, read_state, step_read, euler_zyx])


def functions() -> np.ndarray:
    """[mj_step, mj_step1, mj_step2] addresses (int64), as :func:`step_rows` takes them."""
    lib = mujoco_library()
    return np.array([ctypes.cast(getattr(lib, name), ctypes.c_void_p).value
                     for name in ("mj_step", "mj_step1", "mj_step2")], dtype=np.int64)


_CALLBACKS_SEEN: list = [None]  # the (mjcb_control, mjcb_passive) addresses last found native


def arena_headroom(data) -> bool:
    """True while MuJoCo's arena has been at most half used (``maxuse_arena``): the condition for
    stepping ``data`` outside the bindings, where an arena overflow (``mju_error``) ends the process."""
    return data.maxuse_arena <= data.narena // 2


def _callback_words():
    """ctypes views of libmujoco's mjcb_control and mjcb_passive (the installed callbacks' addresses)."""
    lib = mujoco_library()
    return ctypes.c_void_p.in_dll(lib, "mjcb_control"), ctypes.c_void_p.in_dll(lib, "mjcb_passive")


class BlockStepper:
    """:func:`step_rows` bound to one (model, data) pair and its actuators.

    Args:
        model, data: the MjModel and MjData to step.
        actuators: the actuator ids each row's columns hold, (nact,).
        reader: the :class:`StateReader` of the same data whose read-outs :meth:`step_read` takes
            (None: :meth:`step` only).
    """

    _words = None  # (mjcb_control, mjcb_passive) ctypes views, shared

    def __init__(self, model, data, actuators, reader: "StateReader | None" = None):
        from ..plant import MAX_QVEL

        _ffi.require()
        self.model, self.data = model, data
        self.opt = model.opt  # the model's options (a view: later edits show)
        acts = np.ascontiguousarray(actuators, dtype=np.int64)
        offs = data_field_offsets(model)
        self.cfg = np.concatenate([
            [model._address, data._address], functions(),
            [offs["time"], offs["ctrl"], offs["qpos"], offs["qvel"], offs["warning_number"]],
            [len(data.warning.number), model.nq, model.nv, acts.size], acts]).astype(np.int64)
        self.nact = acts.size
        self.warnings = np.zeros(len(data.warning.number), dtype=np.int32)  # warning counts before the last call
        self._io = np.array([0.0, MAX_QVEL, 0.0, 0.0])  # step_read's out: [split, max_qvel], then out
        self.out = self._io[2:]  # [d.time before the last step taken (s), 1.0 if the quick check passed]
        if reader is not None and reader.cfg[1] != data._address:
            raise ValueError("reader must read the data this stepper steps (a StateReader of the same MjData)")
        self._read_cfg = None if reader is None else np.concatenate([self.cfg, reader.cfg])  # step_read's cfg
        self._reader = reader  # its read_state scratch serves step_read too
        if BlockStepper._words is None:
            BlockStepper._words = _callback_words()

    def usable(self) -> bool:
        """True where :meth:`step` may run: no control or passive callback installed through the
        bindings' Python trampoline (it needs their error handling) and MuJoCo's arena at most half used
        so far (:func:`arena_headroom`). The callbacks are checked in full when their
        addresses change."""
        if not arena_headroom(self.data):
            return False
        control, passive = self._words
        key = (control.value, passive.value)
        if key == _CALLBACKS_SEEN[0]:
            return True
        for cb in (mujoco.get_mjcb_control(), mujoco.get_mjcb_passive()):
            if cb is not None and not isinstance(cb, ctypes._CFuncPtr):
                return False
        _CALLBACKS_SEEN[0] = key
        return True

    def _check_rows(self, rows: np.ndarray) -> None:
        if rows.ndim != 2 or rows.shape[1] != self.nact:
            raise ValueError(f"rows must have shape (n, {self.nact}), got {rows.shape}")

    def step(self, rows: np.ndarray, *, split: bool) -> int:
        """Step len(rows) physics steps, ctrl[actuators] = rows[k] before step k (see :func:`step_rows`);
        rows: a float64 ndarray (n, nact).

        Returns len(rows), or -(k + 1) when MuJoCo reset the state in step k. Afterwards ``out[0]`` is
        d.time at the start of the last step taken (s), ``out[1]`` 1.0 if the state passed the quick
        check (no new warning, finite qpos, |qvel| <= ``plant.MAX_QVEL``), and ``warnings`` holds the
        warning counts from before the call.
        """
        self._check_rows(rows)
        return step_rows(self.cfg, rows, 1 if split else 0, self._io[1], self.out, self.warnings)

    def step_read(self, rows: np.ndarray, *, split: bool) -> tuple[int, np.ndarray | None]:
        """:meth:`step`, and the read-outs of the state it leaves (the ``reader``'s) in the same native
        call (:func:`step_read`): (as :meth:`step`, a fresh (READ_SIZE,) array, or None where a step was
        reset or the quick check failed). ``out`` and ``warnings`` as after :meth:`step`."""
        self._check_rows(rows)
        if self._read_cfg is None:
            raise ValueError("step_read needs the stepper built with a reader (BlockStepper(..., reader=...))")
        io = self._io
        io[0] = 1.0 if split else 0.0
        flat = np.empty(READ_SIZE)
        reader = self._reader
        k = step_read(self._read_cfg, rows, io, self.warnings, reader._vel, reader._rn, flat)
        return k, (flat if k > 0 and io[3] == 1.0 else None)


class StateReader:
    """:func:`read_state` bound to one (model, data) pair of a robofish model.

    Args:
        model, data: the MjModel and MjData; ids: ``robofish_mj.model.ids(model)``.
    """

    def __init__(self, model, data, ids):
        _ffi.require()
        offs = data_field_offsets(model)
        objvel = ctypes.cast(mujoco_library().mj_objectVelocity, ctypes.c_void_p).value
        self.cfg = np.array([model._address, data._address, objvel, offs["site_xpos"], offs["xmat"], offs["qpos"],
                             ids.cb_site, ids.head, *ids.chain_qpos, *ids.ballast_qpos, int(mujoco.mjtObj.mjOBJ_SITE)],
                            dtype=np.int64)
        self._vel, self._rn = np.zeros(6), np.zeros((3, 3))

    def read(self) -> np.ndarray:
        """A fresh (READ_SIZE,) array of the present state's read-outs (:func:`read_state`'s layout)."""
        out = np.empty(READ_SIZE)
        read_state(self.cfg, self._vel, self._rn, out)
        return out
