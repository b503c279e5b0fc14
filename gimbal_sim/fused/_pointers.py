"""numba intrinsics for compiled code that MuJoCo calls: raw addresses as typed arrays,
calls through function pointers, and one process-global word that compiled code finds.

Private to :mod:`gimbal_sim.fused.callback`. The global word is an external LLVM symbol
(:data:`ROOT_SYMBOL`) bound to a NumPy array's address with ``llvmlite.binding.add_symbol``
before anything that uses it is compiled or loaded from numba's cache: machine code refers
to it by name, not by a number frozen in at compile time, so it stays cacheable across
processes.
"""

from __future__ import annotations

import llvmlite.binding as llvm
import numba
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

ROOT_SYMBOL = "gimbal_sim_mjcb_root"
"""Name of the process-global word: the address of the dispatch table, 0 for none."""

_ROOT = np.zeros(1, dtype=np.int64)
# bound once per process, at import, before any compiled user of the symbol is linked
llvm.add_symbol(ROOT_SYMBOL, _ROOT.ctypes.data)

_I64 = ir.IntType(64)


def set_root(address: int) -> None:
    """Point the global word at a dispatch table (0: none). One aligned 8-byte store, which
    x86-64 and AArch64 make atomic: a thread inside ``mj_step`` sees the old table or the
    new one, never a torn address."""
    _ROOT[0] = address


@intrinsic
def load_root(typingctx):
    """The global word, loaded with acquire ordering (it pairs with :func:`set_root`)."""

    def codegen(context, builder, signature, args):
        module = builder.module
        word = module.globals.get(ROOT_SYMBOL)
        if word is None:
            word = ir.GlobalVariable(module, _I64, ROOT_SYMBOL)
            word.linkage = "external"
        return builder.load_atomic(word, "acquire", 8)

    return types.int64(), codegen


@intrinsic
def address_of(typingctx, pointer):
    """A ``void*`` as an integer address."""

    def codegen(context, builder, signature, args):
        return builder.ptrtoint(args[0], _I64)

    return types.int64(types.voidptr), codegen


@intrinsic
def _float64_pointer(typingctx, address):
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], ir.PointerType(ir.DoubleType()))

    return types.CPointer(types.float64)(types.int64), codegen


@intrinsic
def _int64_pointer(typingctx, address):
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], ir.PointerType(_I64))

    return types.CPointer(types.int64)(types.int64), codegen


@njit(inline="always")
def float64_array(address, size):
    """The ``size`` float64 values at ``address`` as a contiguous array (no copy)."""
    return numba.carray(_float64_pointer(address), size)


@njit(inline="always")
def int64_array(address, size):
    """The ``size`` int64 values at ``address`` as a contiguous array (no copy)."""
    return numba.carray(_int64_pointer(address), size)


@intrinsic
def call_program(typingctx, function, block, mode):
    """Call the C function ``void f(int64 block, int64 mode)`` at address ``function``."""

    def codegen(context, builder, signature, args):
        kind = ir.FunctionType(ir.VoidType(), [_I64, _I64])
        builder.call(builder.inttoptr(args[0], kind.as_pointer()), [args[1], args[2]])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64), codegen


@intrinsic
def call_callback(typingctx, function, model, data):
    """Call MuJoCo's callback type ``void f(const mjModel*, mjData*)`` at address
    ``function``."""

    def codegen(context, builder, signature, args):
        pointer = ir.IntType(8).as_pointer()
        kind = ir.FunctionType(ir.VoidType(), [pointer, pointer])
        builder.call(builder.inttoptr(args[0], kind.as_pointer()), [args[1], args[2]])
        return context.get_dummy_value()

    return types.void(types.int64, types.voidptr, types.voidptr), codegen


@intrinsic
def call_step(typingctx, function, model, data):
    """Call ``void f(const mjModel*, mjData*)`` (``mj_step``) at address ``function`` on the
    model and data at integer addresses."""

    def codegen(context, builder, signature, args):
        pointer = ir.IntType(8).as_pointer()
        kind = ir.FunctionType(ir.VoidType(), [pointer, pointer])
        arguments = [builder.inttoptr(a, pointer) for a in args[1:]]
        builder.call(builder.inttoptr(args[0], kind.as_pointer()), arguments)
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64), codegen
