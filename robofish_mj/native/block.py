"""Per-step controls inside one MuJoCo call: ``mj_step(m, d, nstep)`` with a row of ctrl per step.

The dm-control tasks act every 10 physics steps, but the tail's servo references change
every step (the beat). Written from Python every step they cost more than the physics. The
task plans the rows of a whole control step at once (``robofish_mj.taildrive``), and a numba
``cfunc`` installed as ``mjcb_control`` copies row k into ``d.ctrl`` during step k of
``mj_step(m, d, nstep=n)``: the env stepped at 0.55x its physics with it, 0.41x without
(``benchmarks/env_steps.py``, before the hull's fluid forces moved into the callback and halved the
physics' cost). Results equal the per-step loop to the bit
(``tests/test_tasks.py`` checks it).

The callback acts only on the (model, data) pairs armed through :class:`BlockControl`
and otherwise calls the control callback installed before it (a native one) or nothing.
"""

from __future__ import annotations

import ctypes
import threading
from pathlib import Path

import numpy as np

from . import _ffi
from ._ffi import available, data_field_offsets

__all__ = ["BlockControl", "available"]

CAPACITY = 64
# rows: [m_ptr, d_ptr, buffer address, nrow, actuator-id address, nact, times address ([t0, dt])]
_TABLE = np.zeros((CAPACITY, 7), dtype=np.int64)
# header: [count, fallback control callback address, time offset, ctrl offset]
_HEAD = np.zeros(4, dtype=np.int64)
_LOCK = threading.RLock()
_STATE: dict = {"cfunc": None, "previous": None, "users": 0}


if _ffi.numba is not None:
    import numba
    from numba import types as nbt

    from ._ffi import as_voidptr, call_passive, load_i64, ptr_as_int, publish, symbol_address

    @numba.njit(cache=True)
    def control_dispatch(m, d, table_addr, head_addr):
        """Write the armed block's row for this step into d->ctrl, or call the fallback."""
        head = numba.carray(as_voidptr(head_addr), (4,), np.int64)
        table = numba.carray(as_voidptr(table_addr), (CAPACITY, 7), np.int64)
        for i in range(head[0]):
            if table[i, 0] == m and table[i, 1] == d:
                time = numba.carray(as_voidptr(d + head[2]), (1,), np.float64)[0]
                times = numba.carray(as_voidptr(table[i, 6]), (2,), np.float64)
                nrow, nact = table[i, 3], table[i, 5]
                k = int(round((time - times[0]) / times[1]))
                if 0 <= k < nrow:
                    ctrl = numba.carray(as_voidptr(load_i64(d + head[3])), (1 << 20,), np.float64)
                    acts = numba.carray(as_voidptr(table[i, 4]), (nact,), np.int64)
                    buf = numba.carray(as_voidptr(table[i, 2]), (nrow, nact), np.float64)
                    for j in range(nact):
                        ctrl[acts[j]] = buf[k, j]
                return
        if head[1] != 0:
            call_passive(head[1], m, d)  # same void(m, d) signature


if _ffi.numba is not None:
    publish("robofish_control_table", _TABLE)
    publish("robofish_control_head", _HEAD)
    _table_address = symbol_address("robofish_control_table")
    _head_address = symbol_address("robofish_control_head")


def _control(m_ptr, d_ptr):
    """The control callback (compiled as a cached cfunc by _build: the tables are process symbols)."""
    control_dispatch(ptr_as_int(m_ptr), ptr_as_int(d_ptr), _table_address(), _head_address())


if _ffi.numba is not None:
    _here = Path(__file__).resolve().parent
    _ffi.drop_stale_cache("robofish_native_control.stamp", [_here / "block.py", _here / "_ffi.py"],
                            [control_dispatch, _control])


def _build():
    if _STATE["cfunc"] is None:
        _ffi.require()
        _STATE["cfunc"] = numba.cfunc(nbt.void(nbt.voidptr, nbt.voidptr), cache=True)(_control)
    return _STATE["cfunc"]


class BlockControl:
    """Arm per-step controls for one (model, data) pair; use as a context manager.

    Args:
        model, data: the MjModel and MjData to drive.
        actuators: actuator ids whose controls the rows hold, (nact,).
        max_rows: the longest block (steps).

    ``arm(t0, rows)``: during the step that starts at d.time = t0 + k dt, the
    callback writes ``rows[k]`` into ``d.ctrl[actuators]``; outside the block it
    leaves ``d.ctrl`` alone.
    """

    def __init__(self, model, data, actuators, *, max_rows: int = 64):
        import mujoco

        self.model, self.data = model, data
        self.acts = np.ascontiguousarray(actuators, dtype=np.int64)
        self.buf = np.zeros((int(max_rows), self.acts.size))
        self.times = np.array([0.0, float(model.opt.timestep)])
        offs = data_field_offsets(model)
        self._offsets = (offs["time"], offs["ctrl"])
        self._row = None
        self._mujoco = mujoco

    def __enter__(self) -> "BlockControl":
        mujoco = self._mujoco
        with _LOCK:
            cf = _build()
            if _STATE["users"] == 0:
                prev = mujoco.get_mjcb_control()
                if prev is not None and not isinstance(prev, ctypes._CFuncPtr):
                    raise RuntimeError("a Python control callback is installed; native block control can chain only "
                                       "native ones. Remove it with mujoco.set_mjcb_control(None).")
                _STATE["previous"] = prev
                _HEAD[1] = ctypes.cast(prev, ctypes.c_void_p).value or 0 if prev is not None else 0
                _HEAD[2], _HEAD[3] = self._offsets
                mujoco.set_mjcb_control(cf.ctypes)
            n = int(_HEAD[0])
            if n >= CAPACITY:
                raise RuntimeError(f"more than {CAPACITY} block controls at once")
            self._row = (self.model._address, self.data._address, self.buf.ctypes.data, 0,
                         self.acts.ctypes.data, self.acts.size, self.times.ctypes.data)
            _TABLE[n] = self._row
            _HEAD[0] = n + 1
            _STATE["users"] += 1
        return self

    def arm(self, t0: float, rows: np.ndarray) -> None:
        """Rows (n, nact) for the n steps starting at simulated time t0 (s)."""
        n = rows.shape[0]
        if n > self.buf.shape[0]:
            raise ValueError(f"block of {n} steps exceeds max_rows={self.buf.shape[0]}")
        self.buf[:n] = rows
        self.times[0] = t0
        with _LOCK:
            for i in range(int(_HEAD[0])):
                if _TABLE[i, 1] == self.data._address and _TABLE[i, 0] == self.model._address:
                    _TABLE[i, 3] = n

    def __exit__(self, *exc) -> None:
        with _LOCK:
            n = int(_HEAD[0])
            for i in range(n):
                if _TABLE[i, 1] == self.data._address and _TABLE[i, 0] == self.model._address:
                    _TABLE[i] = _TABLE[n - 1]
                    _TABLE[n - 1] = 0
                    _HEAD[0] = n - 1
                    break
            _STATE["users"] -= 1
            if _STATE["users"] == 0:
                self._mujoco.set_mjcb_control(_STATE["previous"])
                _STATE["previous"] = None
                _HEAD[1] = 0
