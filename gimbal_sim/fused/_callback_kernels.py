"""The compiled half of :mod:`gimbal_sim.fused.callback`: intrinsics, the per-gimbal
block's layout, the timing of a gimbal's part of a callback, the dispatcher.

Everything compiled and cached (``cache=True``) stays in this one module with what it
calls: numba's cache checks only a function's own file, so a helper edited in another
file would leave its callers' machine code stale. The timing is described, with its
math, in :mod:`gimbal_sim.fused.callback`.

Intrinsics turn raw addresses into typed arrays and call through function pointers. The
process-global word that compiled code finds is an external LLVM symbol (:data:`ROOT_SYMBOL`)
bound to a NumPy array's address with ``llvmlite.binding.add_symbol`` at import, before
anything that uses it is compiled or loaded from the cache: machine code refers to it by
name, not by a number frozen in at compile time, so it stays cacheable across processes.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import llvmlite.binding as llvm
import mujoco
import numba
import numpy as np
from llvmlite import ir
from numba import cfunc, njit, types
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


# the per-gimbal block header (int64): addresses and sizes set at registration, then the
# timing state the program keeps
(
    PROGRAM,
    MODEL,
    DATA,
    SENSORDATA,
    NSENSORDATA,
    CTRL,
    NCTRL,
    TIME,
    ACC_COLUMNS,
    NACC,
    MOTOR_COLUMNS,
    NMOTOR,
    SAVED,
    SAMPLE,
    FLOATS,
    STATE,
    NSTATE,
    SUBSTEPS,
    STEP,
    PENDING,
    DESYNCHRONIZED,
    TICKS,
    OVERRIDE_TICK,
    HEADER_SIZE,
) = range(24)
# the float64 block: the time of the step whose callback ran last (NaN after a reset),
# then the torques τ_k (current), the one applied at the last tick's end (previous), the
# kernel's output, and the torque given for tick OVERRIDE_TICK in place of τ_k
LAST_TIME = 0

CALLBACK, COMPLETE = 0, 1
"""Program modes: called by MuJoCo inside ``mj_forward``, or after ``mj_step`` returned."""


@njit(inline="always")
def applied(header, tick):
    """Offset in the float block of the torque tick ``tick`` switches in at its last
    physics step: the given one for OVERRIDE_TICK, else the newest τ."""
    return 1 + 3 * header[NMOTOR] if header[OVERRIDE_TICK] == tick else 1


@njit(inline="always")
def process(header, floats, sample, kernel):
    """Run the kernel on the pending sample; at the end of tick k keep what tick k
    applied as the torque held over tick k + 1's first steps, and the output as τ_k."""
    step, substeps, nmotor = header[STEP], header[SUBSTEPS], header[NMOTOR]
    state = float64_array(header[STATE], header[NSTATE])
    output = floats[1 + 2 * nmotor : 1 + 3 * nmotor]
    tick_end = (step + 1) % substeps == 0
    kernel(sample, floats[LAST_TIME], tick_end, state, output)
    if tick_end:
        source = applied(header, step // substeps)
        for c in range(nmotor):
            floats[1 + nmotor + c] = floats[source + c]
            floats[1 + c] = output[c]
        header[TICKS] += 1
    header[PENDING] = 0


@njit
def no_drive(time, state, ctrl):
    """The default drive: every other ``ctrl`` column is left as the caller set it."""


@njit(inline="always")
def gimbal_step(block, mode, kernel, drive):
    """One gimbal's part of a callback (``mode`` :data:`CALLBACK`) or the completion of its
    pending sample after a step (:data:`COMPLETE`); the timing of the module docstring."""
    header = int64_array(block, HEADER_SIZE)
    nsensor, nmotor = header[NSENSORDATA], header[NMOTOR]
    sensordata = float64_array(header[SENSORDATA], nsensor)
    saved = float64_array(header[SAVED], nsensor)
    sample = float64_array(header[SAMPLE], nsensor)
    floats = float64_array(header[FLOATS], 1 + 4 * nmotor)
    if mode == COMPLETE:
        if header[PENDING]:
            for i in range(nsensor):
                sample[i] = sensordata[i]
            process(header, floats, sample, kernel)
        return
    time = float64_array(header[TIME], 1)[0]
    if time != floats[LAST_TIME]:  # a new step (always so after a reset: NaN)
        if time < floats[LAST_TIME]:
            header[DESYNCHRONIZED] = 1
        if header[PENDING]:
            acc = int64_array(header[ACC_COLUMNS], header[NACC])
            for i in range(nsensor):
                sample[i] = saved[i]
            for i in acc:
                sample[i] = sensordata[i]
            process(header, floats, sample, kernel)
        floats[LAST_TIME] = time
        header[STEP] += 1
        header[PENDING] = 1
    for i in range(nsensor):
        saved[i] = sensordata[i]
    ctrl = float64_array(header[CTRL], header[NCTRL])
    motors = int64_array(header[MOTOR_COLUMNS], nmotor)
    # the tick's last physics step switches the tick's torque in; the others hold the
    # one applied before
    step, substeps = header[STEP], header[SUBSTEPS]
    offset = applied(header, step // substeps) if (step + 1) % substeps == 0 else 1 + nmotor
    for c in range(nmotor):
        ctrl[motors[c]] = floats[offset + c]
    drive(time, float64_array(header[STATE], header[NSTATE]), ctrl)


@njit(inline="always")
def hash_slot(key, mask):
    """Fibonacci hash of an address (its low 4 bits are alignment, always zero)."""
    return np.int64((np.uint64(key >> 4) * np.uint64(0x9E3779B97F4A7C15)) >> np.uint64(40)) & mask


@cfunc(types.void(types.voidptr, types.voidptr), cache=True)
def dispatch(model, data):
    """MuJoCo's control callback: the registered data's program, else the previous
    callback, else nothing. Table: [mask, previous callback, (data, block) × (mask + 1)],
    open addressing with linear probing on a Fibonacci hash of the data's address."""
    table = load_root()
    if table == 0:
        return
    head = int64_array(table, 2)
    mask = head[0]
    slots = int64_array(table + 16, 2 * (mask + 1))
    key = address_of(data)
    slot = hash_slot(key, mask)
    while slots[2 * slot] != 0:
        if slots[2 * slot] == key:
            block = slots[2 * slot + 1]
            call_program(int64_array(block, 1)[0], block, CALLBACK)
            return
        slot = (slot + 1) & mask
    if head[1] != 0:
        call_callback(head[1], model, data)


@njit(cache=True, nogil=True)
def complete_blocks(blocks):
    """Complete the pending sample of every block (addresses), in order."""
    for block in blocks:
        call_program(int64_array(block, 1)[0], block, COMPLETE)


@njit(cache=True, nogil=True)
def step_blocks(mj_step, blocks, nstep):
    """``nstep`` calls of ``mj_step`` (its C address) on each block's data, then the
    completion of its pending sample: a batch's tick in one compiled call."""
    for block in blocks:
        header = int64_array(block, HEADER_SIZE)
        for _ in range(nstep):
            call_step(mj_step, header[MODEL], header[DATA])
        call_program(header[PROGRAM], block, COMPLETE)


def mj_step_address() -> int:
    """The C entry point of ``mj_step`` in the library the bindings load."""
    folder = Path(mujoco.__file__).parent
    names = [p for p in folder.iterdir() if p.name.startswith(("libmujoco.", "mujoco.dll"))]
    if not names:
        raise RuntimeError(f"no MuJoCo shared library found in {folder}")
    library = ctypes.CDLL(str(sorted(names)[0]))
    return ctypes.cast(library.mj_step, ctypes.c_void_p).value


def slot_of(key: int, mask: int) -> int:
    """:func:`hash_slot` in Python, for building the table."""
    return (((key >> 4) * 0x9E3779B97F4A7C15) % 2**64 >> 40) & mask


def acc_columns(model: mujoco.MjModel) -> np.ndarray:
    """The ``sensordata`` columns MuJoCo computes in its acceleration stage (after the
    control callback)."""
    columns = [
        np.arange(adr, adr + dim)
        for adr, dim, stage in zip(
            model.sensor_adr, model.sensor_dim, model.sensor_needstage, strict=True
        )
        if stage == mujoco.mjtStage.mjSTAGE_ACC
    ]
    return np.concatenate(columns).astype(np.int64) if columns else np.zeros(0, np.int64)


def time_address(data: mujoco.MjData) -> int:
    """Address of ``mjData.time``: the double just before ``energy[2]`` (mjdata.h), checked
    against the bindings' own ``data.time``."""
    address = data.energy.ctypes.data - ctypes.sizeof(ctypes.c_double)
    cell = ctypes.c_double.from_address(address)
    kept = data.time
    data.time = 0.5 + kept + 1.0  # a value the cell must take if it is the field
    matches = cell.value == data.time
    data.time = kept
    if not matches:
        raise RuntimeError(
            f"mjData.time is not where mujoco {mujoco.__version__}'s mjdata.h puts it "
            "(before energy); the control callback cannot read the step's time"
        )
    return address
