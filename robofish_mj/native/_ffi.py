"""What the numba kernels share: intrinsics, process symbols, mjData offsets and cache stamps.

* Intrinsics: ``load_i64`` / ``as_voidptr`` / ``ptr_as_int`` (raw memory and pointers),
  ``atomic_add_f64`` (an add that two threads cannot interleave) and
  ``call_*``, which call a libmujoco function through its address (``mj_objectVelocity``,
  ``mj_solveM``, and any ``void f(m, d)`` such as a callback, ``mj_step`` or
  ``mj_factorM``). The addresses are
  arguments, so the machine code holds no process-specific number and numba can cache it.
* Process symbols: :func:`publish` names a NumPy buffer as a symbol of the process and
  :func:`symbol_address` returns an intrinsic giving its address, again without a constant in
  the cached code.
* mjData offsets: :func:`data_field_offsets` (byte offsets of mjData's fields) and
  :func:`mujoco_library` (the libmujoco the bindings loaded), both from ``robofish_mj.hydro_core``,
  which the Python callback shares.
* :func:`drop_stale_cache`: numba checks only the defining file of a cached function; a stamp of
  all the sources a kernel is compiled from decides when its cache is stale.
* :func:`jit_same_source`: ``numba.njit`` of a Python function's own code with its callees bound
  to compiled ones (one source for the Python reference and the kernel).

numba is optional: without it :data:`numba` is None, :func:`available` is False and only
:func:`require`, :func:`drop_stale_cache`, :func:`data_field_offsets` and :func:`mujoco_library`
are defined.
"""

from __future__ import annotations

import types as pytypes
from pathlib import Path

import numpy as np

from ..hydro_core import data_field_offsets, mujoco_library

__all__ = [
    "numba", "available", "require", "drop_stale_cache", "data_field_offsets", "mujoco_library", "publish",
    "symbol_address", "jit_same_source", "load_i64", "as_voidptr", "ptr_as_int", "atomic_add_f64", "call_objvel",
    "call_solvem", "call_passive",
]

try:  # numba is optional (pip install 'robofish-mj[fast]')
    import numba
    from llvmlite import ir
    from numba import types as nbt
    from numba.core import cgutils
    from numba.extending import intrinsic
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None


def available() -> bool:
    """True if numba can be imported (the native paths are usable)."""
    return numba is not None


def require() -> None:
    """Raise RuntimeError with the install command when numba is missing."""
    if numba is None:
        raise RuntimeError("the native hydrodynamics callback needs numba: pip install 'robofish-mj[fast]' (or numba>=0.60)")


def drop_stale_cache(stamp_name: str, sources, functions) -> None:
    """Forget numba's cached machine code of ``functions`` when one of ``sources`` changed since.

    numba checks only the timestamp of the file that defines a cached function,
    so a kernel would keep running an old version of a core it calls from another
    file (hydro_kernel.apply_kernel calls hydro_core.py's fin_forces_core). A stamp of all
    the sources, kept in numba's own cache folder (in-tree ``__pycache__``, the per-user
    cache or ``NUMBA_CACHE_DIR``, as numba's locator chooses), decides; stale indexes are
    emptied through numba's cache objects, wherever they live. Call it before the
    functions first run.

    Args:
        stamp_name: file name of the stamp.
        sources: the source files (Paths) the kernels are compiled from.
        functions: the cached functions (Python functions, or numba dispatchers: their ``py_func``).
    """
    import hashlib

    from numba.core.caching import FunctionCache

    try:
        caches = [FunctionCache(getattr(f, "py_func", f)) for f in functions]
        digest = hashlib.sha256(b"".join(Path(f).read_bytes() for f in sources)).hexdigest()
        stamp = Path(caches[0].cache_path) / stamp_name
        if stamp.is_file() and stamp.read_text() == digest:
            return
        for c in caches:
            c.flush()
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
    except (OSError, RuntimeError):
        pass  # no writable cache (numba then does not cache either)


if numba is not None:
    # Module-level definitions so that numba's on-disk cache (cache=True) finds them
    # again in the next process: closures would miss it every time.
    _I64 = ir.IntType(64)
    _I32 = ir.IntType(32)
    _VP = cgutils.voidptr_t

    @intrinsic
    def load_i64(typingctx, addr):
        """*(int64 *) addr."""
        sig = nbt.int64(nbt.int64)

        def codegen(context, builder, signature, args):
            return builder.load(builder.inttoptr(args[0], _I64.as_pointer()))

        return sig, codegen

    @intrinsic
    def as_voidptr(typingctx, addr):
        """(void *) addr."""
        sig = nbt.voidptr(nbt.int64)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], _VP)

        return sig, codegen

    @intrinsic
    def ptr_as_int(typingctx, ptr):
        """(int64) ptr."""
        sig = nbt.int64(nbt.voidptr)

        def codegen(context, builder, signature, args):
            return builder.ptrtoint(args[0], _I64)

        return sig, codegen

    @intrinsic
    def atomic_add_f64(typingctx, addr, value):
        """*(double *) addr += value as one atomic read-modify-write (LLVM ``atomicrmw fadd``, monotonic:
        no ordering with other memory, only no lost update when threads add at once)."""
        sig = nbt.void(nbt.int64, nbt.float64)

        def codegen(context, builder, signature, args):
            builder.atomic_rmw("fadd", builder.inttoptr(args[0], ir.DoubleType().as_pointer()), args[1], "monotonic")
            return context.get_dummy_value()

        return sig, codegen

    @intrinsic
    def call_objvel(typingctx, fn, m, d, objtype, objid, res, local):
        """mj_objectVelocity(m, d, objtype, objid, res, flg_local) through its address fn."""
        sig = nbt.void(*([nbt.int64] * 7))

        def codegen(context, builder, signature, args):
            fnty = ir.FunctionType(ir.VoidType(), [_VP, _VP, _I32, _I32, _VP, _I32])
            f = builder.inttoptr(args[0], fnty.as_pointer())
            a = args
            builder.call(f, [builder.inttoptr(a[1], _VP), builder.inttoptr(a[2], _VP), builder.trunc(a[3], _I32),
                             builder.trunc(a[4], _I32), builder.inttoptr(a[5], _VP), builder.trunc(a[6], _I32)])
            return context.get_dummy_value()

        return sig, codegen

    @intrinsic
    def call_solvem(typingctx, fn, a, b, c, e, n):
        """mj_solveM(m, d, x, y, n) through its address fn: void f(void*, void*, void*, void*, int)."""
        sig = nbt.void(*([nbt.int64] * 6))

        def codegen(context, builder, signature, args):
            fnty = ir.FunctionType(ir.VoidType(), [_VP, _VP, _VP, _VP, _I32])
            f = builder.inttoptr(args[0], fnty.as_pointer())
            ptrs = [builder.inttoptr(x, _VP) for x in args[1:5]]
            builder.call(f, ptrs + [builder.trunc(args[5], _I32)])
            return context.get_dummy_value()

        return sig, codegen

    @intrinsic
    def call_passive(typingctx, fn, m, d):
        """A passive callback void(const mjModel *, mjData *) through its address fn."""
        sig = nbt.void(nbt.int64, nbt.int64, nbt.int64)

        def codegen(context, builder, signature, args):
            fnty = ir.FunctionType(ir.VoidType(), [_VP, _VP])
            f = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(f, [builder.inttoptr(args[1], _VP), builder.inttoptr(args[2], _VP)])
            return context.get_dummy_value()

        return sig, codegen

    def symbol_address(name: str):
        """An intrinsic returning the address of the process symbol ``name`` (see :func:`publish`).

        The compiled code refers to the symbol by name (a relocation the loader resolves
        in every process), not to a number: functions using it can be cached on disk.
        """

        @intrinsic
        def address(typingctx):
            sig = nbt.int64()

            def codegen(context, builder, signature, args):
                mod = builder.module
                try:
                    gv = mod.get_global(name)
                except KeyError:
                    gv = ir.GlobalVariable(mod, _I64, name=name)
                    gv.linkage = "external"
                return builder.ptrtoint(gv, _I64)

            return sig, codegen

        return address

    def publish(name: str, array: np.ndarray) -> None:
        """Make ``array``'s buffer the process symbol ``name`` (before any code using it is loaded)."""
        from llvmlite import binding

        binding.add_symbol(name, int(array.ctypes.data))

    def jit_same_source(fn, **callees):
        """numba.njit of ``fn``'s own code, with the global names in ``callees`` bound to
        jitted functions: the Python function (the reference) is left as it is."""
        glb = dict(fn.__globals__)
        glb.update(callees)
        clone = pytypes.FunctionType(fn.__code__, glb, fn.__name__, fn.__defaults__, fn.__closure__)
        clone.__qualname__, clone.__module__, clone.__doc__ = fn.__qualname__, fn.__module__, fn.__doc__
        return numba.njit(cache=True)(clone)
