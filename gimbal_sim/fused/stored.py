"""Kernel states stored once in numba's native layout, for compiled calls that take an
address.

Calling a compiled function with a NamedTuple of arrays makes numba unbox every array
at every call: about 0.15 µs an array, 15 µs for the ~100 arrays of the shipped loop's
tick (its sensors, Kalman filter, PI controller and buffers), several times the tick's
arithmetic and the physics step itself. A :class:`StoredState` unboxes them once: it
writes the tuple's native value (each array's data pointer, shape, strides and its
reference to the NumPy array) into a buffer of its own. A compiled function then takes
the buffer's address and the tuple's type (:attr:`StoredState.witness`, a numba
``TypeRef``, which costs nothing to pass) and reads the value back with :func:`load`;
:func:`entry_point` gives the compiled function's entry for that type, which skips
numba's dispatch (the type's hash alone costs tens of µs a call).

The stored value holds the arrays themselves, not copies: what a compiled function
writes through it lands in the stages' live arrays, and what they write is seen. It
goes stale where an owner replaces an array or changes a scalar field of its state;
the owner of a :class:`StoredState` stores a new one then
(:class:`~gimbal_sim.fused.tick.FusedTick` does at every reset, on a sensor buffer's
refill and when the Kalman gain table grows).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

from gimbal_sim.kernels import kernel


def _pointer(context, builder, value_type, address):
    """``address`` (int64) as a pointer to ``value_type``'s native value."""
    return builder.inttoptr(address, context.get_value_type(value_type).as_pointer())


@intrinsic
def _native_size(typingctx, value):
    """Bytes of ``value``'s native (LLVM ABI) representation."""

    def codegen(context, builder, signature, args):
        size = context.get_abi_sizeof(context.get_value_type(signature.args[0]))
        return context.get_constant(types.int64, size)

    return types.int64(value), codegen


@intrinsic
def _store(typingctx, value, address):
    """Write ``value`` at ``address``, holding one reference to each of its arrays."""

    def codegen(context, builder, signature, args):
        value_type = signature.args[0]
        context.nrt.incref(builder, value_type, args[0])
        builder.store(args[0], _pointer(context, builder, value_type, args[1]))
        return context.get_dummy_value()

    return types.void(value, types.int64), codegen


@intrinsic
def load(typingctx, address, witness):
    """The value of type ``witness.instance_type`` stored at ``address``: a new reference,
    which numba drops where the caller's scope ends, or, in a kernel compiled without
    reference counting (``@kernel(allocates=False)``), the stored one, borrowed (the
    :class:`StoredState` holds it while it is open)."""
    value_type = witness.instance_type

    def codegen(context, builder, signature, args):
        value = builder.load(_pointer(context, builder, value_type, args[0]))
        if context.enable_nrt:
            context.nrt.incref(builder, value_type, value)
        return value

    return value_type(types.int64, witness), codegen


@intrinsic
def _drop(typingctx, address, witness):
    """Release the references the value at ``address`` holds (the inverse of _store)."""
    value_type = witness.instance_type

    def codegen(context, builder, signature, args):
        value = builder.load(_pointer(context, builder, value_type, args[0]))
        context.nrt.decref(builder, value_type, value)
        return context.get_dummy_value()

    return types.void(types.int64, witness), codegen


@kernel
def _size_of(value):
    return _native_size(value)


@kernel
def _write(value, address):
    _store(value, address)


@kernel
def _release(address, witness):
    _drop(address, witness)


class StoredState:
    """A tuple of kernel states stored once (module docstring).

    Parameters
    ----------
    value : tuple
        NamedTuples (and tuples) of arrays and numbers, as kernels take them.

    Attributes
    ----------
    value : tuple
        What was stored (its arrays are the stored value's).
    witness : numba TypeRef
        The stored value's type, the second argument of :func:`load` and of the entry
        points of :func:`entry_point`.
    address : int
        Where the value is (valid until :meth:`close`).
    """

    def __init__(self, value: tuple) -> None:
        self.value = value
        value_type = numba.typeof(value)
        self.witness = types.TypeRef(value_type)
        self._buffer = np.zeros(int(_size_of(value)), dtype=np.uint8)
        self.address = int(self._buffer.ctypes.data)
        # compiled now: a release at garbage collection must not compile
        self._release = entry_point(_release, self)
        _write(value, self.address)
        self._open = True

    def close(self) -> None:
        """Release the stored references (once; the arrays live on with their owners)."""
        if self._open:
            self._open = False
            self._release(self.address, self.witness)

    def __del__(self) -> None:
        # at interpreter exit numba may be gone; the process's memory goes with it
        if getattr(self, "_open", False) and not sys.is_finalizing():
            self.close()


def entry_point(function: Any, *arguments: Any) -> Callable[..., Any]:
    """The compiled entry of ``function`` for the types of ``arguments``, examples of what
    it will be given, a :class:`StoredState` standing for two: its address and its
    witness (``function(address, witness, ...)``).

    The entry runs the machine code without numba's dispatch: call it with each
    argument of its example's type (a stored state's ``address, witness``), or it
    reads memory wrongly.
    """
    signature = []
    for argument in arguments:
        if isinstance(argument, StoredState):
            signature += [types.int64, argument.witness]
        else:
            signature.append(numba.typeof(argument))
    return function.compile(tuple(signature))


__all__ = ["StoredState", "entry_point", "load"]
