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
from numba.core.registry import cpu_target
from numba.extending import intrinsic

from gimbal_sim.kernels import kernel


def _pointer(context, builder, value_type, address):
    """``address`` (int64) as a pointer to ``value_type``'s native value."""
    return builder.inttoptr(address, context.get_value_type(value_type).as_pointer())


@intrinsic
def _keep(typingctx, value, address, store):
    """With ``store`` true, write ``value`` at ``address`` holding one reference to each
    of its arrays; else release the references the value at ``address`` holds."""

    def codegen(context, builder, signature, args):
        value_type = signature.args[0]
        pointer = _pointer(context, builder, value_type, args[1])
        with builder.if_else(args[2]) as (then, otherwise):
            with then:
                context.nrt.incref(builder, value_type, args[0])
                builder.store(args[0], pointer)
            with otherwise:
                context.nrt.decref(builder, value_type, builder.load(pointer))
        return context.get_dummy_value()

    return types.void(value, types.int64, types.boolean), codegen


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


@kernel
def _exchange(value, address, store):
    _keep(value, address, store)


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
        context = cpu_target.target_context
        size = context.get_abi_sizeof(context.get_value_type(value_type))
        self._buffer = np.zeros(size, dtype=np.uint8)
        self.address = int(self._buffer.ctypes.data)
        # one compiled function stores and, at close (perhaps at garbage collection,
        # where nothing may compile), releases
        self._exchange = entry_point(_exchange, value, self.address, True)
        self._exchange(value, self.address, True)
        self._open = True

    def close(self) -> None:
        """Release the stored references (once; the arrays live on with their owners)."""
        if self._open:
            self._open = False
            self._exchange(self.value, self.address, False)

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
