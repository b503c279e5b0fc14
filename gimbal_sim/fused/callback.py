"""A compiled control tick inside MuJoCo's step: ``mjcb_control`` as the fast path.

MuJoCo calls its control callback inside ``mj_forward``, after the position and
velocity stages (and their sensors) and before actuation and the acceleration
stage; ``mj_step`` calls ``mj_forward`` once per step (the Euler and implicit
integrators). Installed here, the callback is one process-global numba ``cfunc``
(the *dispatcher*) that finds the ``mjData`` it is handed in a table of
registered datas and calls that gimbal's compiled *program* with the gimbal's
own state block; for any other ``mjData`` (another model in the user's process,
Gymnasium's own environments) it calls the callback that was installed before
it, or nothing. No Python runs per physics step, so ``mj_step(m, d, nstep=k)``
runs sensors → filter → controller at C speed with the GIL released, and several
threads may step different datas at once (each program touches only its own
block).

**Timing** (that of :mod:`gimbal_sim.loop`, reproduced exactly). Let step j
start from state s_j at time t_j = j·h. The general path reads ``sensordata``
after ``mj_step`` j: sample j, whose position and velocity sensors are those of
s_j and whose acceleration sensors were computed at the end of step j's
``mj_forward`` (under the control step j applied). Inside step j + 1's callback
the position/velocity columns already hold s_{j+1}'s values, while the
acceleration columns still hold step j's. So the callback of a new step

1. completes the *pending* sample j: the position/velocity columns it saved at
   step j's callback, the acceleration columns as they are now;
2. runs the per-gimbal kernel on sample j (every physics step: the sensor
   models), with ``tick_end`` when j is the last physics step of a control tick,
   (j + 1) mod n = 0, n physics steps a tick: the filter and controller then
   give the torque τ_k of tick k = (j + 1)/n − 1;
3. saves the ``sensordata`` of s_{j+1} (its position/velocity columns are what
   the next callback needs) and marks it pending;
4. writes the motors' ``ctrl`` for step j + 1 = (k + 1)·n + i: τ_{k−1} for
   i < n − 1 and τ_k at i = n − 1, the torque switching in at the tick's last
   physics step and held for T = n·h (one control period from sample to
   actuation). Right after a reset both are zero.

The last sample of a batch of steps is still pending when ``mj_step`` returns;
:meth:`ControlCallback.complete` finishes it (all of ``sensordata`` is fresh
then), so that the tick's outputs are ready to read; the next callback then has
nothing pending. The callback also runs inside a plain ``mj_forward``; it tells
a new step by ``d.time`` (which only ``mj_step`` advances): called again at the
same time it only refreshes its saved columns and rewrites the same ``ctrl``,
so ``mj_forward`` (rendering, inspection) before or between steps changes
nothing. A data whose clock went back without :meth:`ControlCallback.reset`
(``mj_resetData`` behind the registry's back, or MuJoCo's own reset of an
unstable simulation) is flagged (:attr:`Registration.desynchronized`).

**The kernel** is an ``njit`` function of one gimbal,
``kernel(sample, time, tick_end, state, torque)``: ``sample`` the gimbal's
``sensordata`` row of sample j (float64, ``model.nsensordata``), ``time`` t_j
(s), ``state`` its float64 state vector (read and written in place), ``torque``
where it writes the motor torques (N·m, one per motor column) when
``tick_end``. :class:`GimbalProgram` compiles it into a program; numba's cache
checks only the file a function is defined in, so the program's source is
generated into a cache folder under a name keyed by a hash of the sources it
depends on (this module, the kernel's module and any listed
dependency), and numba caches it there: an edit anywhere in them gives a new
name and a fresh compile, never stale machine code.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import inspect
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType

import llvmlite.binding as llvm
import mujoco
import numba
import numpy as np
from llvmlite import ir
from numba import cfunc, njit, types
from numba.extending import intrinsic

from gimbal_sim.validation import SpecError

# -- intrinsics: raw addresses as typed arrays, calls through function pointers, and one
# process-global word that compiled code finds. They stay in this module, beside the
# cached functions that use them: numba's cache checks only a function's own file.
# The global word is an external LLVM symbol (ROOT_SYMBOL) bound to a NumPy array's
# address with llvmlite.binding.add_symbol at import, before anything that uses it is
# compiled or loaded from the cache: machine code refers to it by name, not by a number
# frozen in at compile time, so it stays cacheable across processes.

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


# -- the mechanism

# the per-gimbal block header (int64): addresses and sizes set at registration, then the
# timing state the program keeps
(
    _PROGRAM,
    _MODEL,
    _DATA,
    _SENSORDATA,
    _NSENSORDATA,
    _CTRL,
    _NCTRL,
    _TIME,
    _ACC_COLUMNS,
    _NACC,
    _MOTOR_COLUMNS,
    _NMOTOR,
    _SAVED,
    _SAMPLE,
    _FLOATS,
    _STATE,
    _NSTATE,
    _SUBSTEPS,
    _STEP,
    _PENDING,
    _DESYNCHRONIZED,
    _TICKS,
    _HEADER_SIZE,
) = range(23)
# the float64 block: the time of the step whose callback ran last (NaN after a reset),
# then the torques τ_k (current), τ_{k−1} (previous) and the kernel's output
_LAST_TIME = 0

CALLBACK, COMPLETE = 0, 1
"""Program modes: called by MuJoCo inside ``mj_forward``, or after ``mj_step`` returned."""

_PROGRAM_SIGNATURE = types.void(types.int64, types.int64)
_CALLBACK_TYPE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


@njit(inline="always")
def _process(header, floats, sample, kernel):
    """Run the kernel on the pending sample; at a tick's end shift τ_{k−1} ← τ_k ← output."""
    step, substeps, nmotor = header[_STEP], header[_SUBSTEPS], header[_NMOTOR]
    state = float64_array(header[_STATE], header[_NSTATE])
    output = floats[1 + 2 * nmotor : 1 + 3 * nmotor]
    tick_end = (step + 1) % substeps == 0
    kernel(sample, floats[_LAST_TIME], tick_end, state, output)
    if tick_end:
        for c in range(nmotor):
            floats[1 + nmotor + c] = floats[1 + c]
            floats[1 + c] = output[c]
        header[_TICKS] += 1
    header[_PENDING] = 0


@njit
def no_drive(time, state, ctrl):
    """The default drive: every other ``ctrl`` column is left as the caller set it."""


@njit(inline="always")
def gimbal_step(block, mode, kernel, drive):
    """One gimbal's part of a callback (``mode`` :data:`CALLBACK`) or the completion of its
    pending sample after a step (:data:`COMPLETE`); the timing of the module docstring."""
    header = int64_array(block, _HEADER_SIZE)
    nsensor, nmotor = header[_NSENSORDATA], header[_NMOTOR]
    sensordata = float64_array(header[_SENSORDATA], nsensor)
    saved = float64_array(header[_SAVED], nsensor)
    sample = float64_array(header[_SAMPLE], nsensor)
    floats = float64_array(header[_FLOATS], 1 + 3 * nmotor)
    if mode == COMPLETE:
        if header[_PENDING]:
            for i in range(nsensor):
                sample[i] = sensordata[i]
            _process(header, floats, sample, kernel)
        return
    time = float64_array(header[_TIME], 1)[0]
    if time != floats[_LAST_TIME]:  # a new step (always so after a reset: NaN)
        if time < floats[_LAST_TIME]:
            header[_DESYNCHRONIZED] = 1
        if header[_PENDING]:
            acc = int64_array(header[_ACC_COLUMNS], header[_NACC])
            for i in range(nsensor):
                sample[i] = saved[i]
            for i in acc:
                sample[i] = sensordata[i]
            _process(header, floats, sample, kernel)
        floats[_LAST_TIME] = time
        header[_STEP] += 1
        header[_PENDING] = 1
    for i in range(nsensor):
        saved[i] = sensordata[i]
    ctrl = float64_array(header[_CTRL], header[_NCTRL])
    motors = int64_array(header[_MOTOR_COLUMNS], nmotor)
    # the tick's last physics step takes the newest torque, the others the one before
    offset = 1 if (header[_STEP] + 1) % header[_SUBSTEPS] == 0 else 1 + nmotor
    for c in range(nmotor):
        ctrl[motors[c]] = floats[offset + c]
    drive(time, float64_array(header[_STATE], header[_NSTATE]), ctrl)


@njit(inline="always")
def _slot(key, mask):
    """Fibonacci hash of an address (its low 4 bits are alignment, always zero)."""
    return np.int64((np.uint64(key >> 4) * np.uint64(0x9E3779B97F4A7C15)) >> np.uint64(40)) & mask


@cfunc(types.void(types.voidptr, types.voidptr), cache=True)
def _dispatch(model, data):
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
    slot = _slot(key, mask)
    while slots[2 * slot] != 0:
        if slots[2 * slot] == key:
            block = slots[2 * slot + 1]
            call_program(int64_array(block, 1)[0], block, CALLBACK)
            return
        slot = (slot + 1) & mask
    if head[1] != 0:
        call_callback(head[1], model, data)


@njit(cache=True, nogil=True)
def _complete(blocks):
    """Complete the pending sample of every block (addresses), in order."""
    for block in blocks:
        call_program(int64_array(block, 1)[0], block, COMPLETE)


@njit(cache=True, nogil=True)
def _step(mj_step, blocks, nstep):
    """``nstep`` calls of ``mj_step`` (its C address) on each block's data, then the
    completion of its pending sample: a batch's tick in one compiled call."""
    for block in blocks:
        header = int64_array(block, _HEADER_SIZE)
        for _ in range(nstep):
            call_step(mj_step, header[_MODEL], header[_DATA])
        call_program(header[_PROGRAM], block, COMPLETE)


def _mj_step_address() -> int:
    """The C entry point of ``mj_step`` in the library the bindings load."""
    folder = Path(mujoco.__file__).parent
    names = [p for p in folder.iterdir() if p.name.startswith(("libmujoco.", "mujoco.dll"))]
    if not names:
        raise RuntimeError(f"no MuJoCo shared library found in {folder}")
    library = ctypes.CDLL(str(sorted(names)[0]))
    return ctypes.cast(library.mj_step, ctypes.c_void_p).value


def _slot_of(key: int, mask: int) -> int:
    """:func:`_slot` in Python, for building the table."""
    return (((key >> 4) * 0x9E3779B97F4A7C15) % 2**64 >> 40) & mask


def default_cache_dir() -> Path:
    """Where generated programs and numba's cache of them go: ``$GIMBAL_SIM_CACHE_DIR``,
    else ``$XDG_CACHE_HOME/gimbal_sim/callback`` (``~/.cache`` by default)."""
    explicit = os.environ.get("GIMBAL_SIM_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "gimbal_sim" / "callback"


_PROGRAM_SOURCE = '''"""Generated by gimbal_sim.fused.callback (key {key}); do not edit."""
from numba import cfunc, types

from gimbal_sim.fused.callback import gimbal_step
from {module} import {name} as kernel
from {drive_module} import {drive_name} as drive


@cfunc(types.void(types.int64, types.int64), cache=True)
def program(block, mode):
    gimbal_step(block, mode, kernel, drive)
'''


def _importable(key: str, function: Callable) -> tuple[ModuleType, str]:
    """The module and name that import ``function``, or a refusal naming it."""
    module = sys.modules.get(getattr(function, "__module__", None) or "")
    name = getattr(function, "__name__", "")
    if module is None or getattr(module, name, None) is not function:
        raise SpecError(
            f"{key} = {function!r} is not a top-level function of an imported module; "
            "a GimbalProgram's functions must be importable by their module and name"
        )
    return module, name


def program_key(
    kernel: Callable, drive: Callable = no_drive, depends: Sequence[ModuleType] = ()
) -> str:
    """The hash of everything a program's machine code depends on: numba's version, this
    module's source, the kernel's and the drive's names and modules' source, and each of
    ``depends``' source."""
    module, name = _importable("kernel", kernel)
    drive_module, drive_name = _importable("drive", drive)
    modules = (sys.modules[__name__], module, drive_module, *depends)
    names = [module.__name__, name, drive_module.__name__, drive_name]
    text = "\0".join([numba.__version__, *names, *(inspect.getsource(m) for m in modules)])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class GimbalProgram:
    """A per-gimbal kernel compiled into the program the dispatcher calls.

    Parameters
    ----------
    kernel : numba njit function
        ``kernel(sample, time, tick_end, state, torque)`` (module docstring), defined at
        the top level of an importable module.
    drive : numba njit function, optional
        ``drive(time, state, ctrl)``, run at every callback after the motors' columns are
        written: it writes the data's other ``ctrl`` columns for the step starting at
        ``time`` (s), e.g. the carrier servos from their profile. It must depend on its
        arguments only and leave ``state`` alone (the callback runs again at the same time
        inside a plain ``mj_forward``). :func:`no_drive` by default.
    depends : sequence of modules, optional
        Further modules whose source the kernel's machine code depends on (the modules of
        the kernels it calls); their source enters the cache key.
    cache_dir : path-like, optional
        Where the generated source and numba's cache go (:func:`default_cache_dir`).
    """

    def __init__(
        self,
        kernel: Callable,
        drive: Callable = no_drive,
        depends: Sequence[ModuleType] = (),
        cache_dir: str | os.PathLike[str] | None = None,
    ) -> None:
        digest = program_key(kernel, drive, depends)
        self.key = digest
        """The hash naming the generated source (:func:`program_key`)."""
        folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"program_{digest}.py"
        if not path.exists():
            text = _PROGRAM_SOURCE.format(
                key=digest,
                module=kernel.__module__,
                name=kernel.__name__,
                drive_module=drive.__module__,
                drive_name=drive.__name__,
            )
            # written whole under a temporary name, then renamed: a concurrent process
            # never imports half a file
            temporary = path.with_suffix(f".{os.getpid()}.tmp")
            temporary.write_text(text)
            temporary.replace(path)
        self._module = _import_file(f"gimbal_sim_program_{digest}", path)
        self.address: int = self._module.program.address
        """The program's C entry point ``void(int64 block, int64 mode)``."""


def _import_file(name: str, path: Path) -> ModuleType:
    """Import (once per process) the module in ``path`` under ``name``."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _acc_columns(model: mujoco.MjModel) -> np.ndarray:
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


def _time_address(data: mujoco.MjData) -> int:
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


class Registration:
    """One registered gimbal: its data, its state block and the arrays the program reads.

    Made by :meth:`ControlCallback.register`; it keeps everything the block's addresses
    point into alive.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        program: GimbalProgram,
        state: np.ndarray,
        substeps: int,
        motor_columns: np.ndarray,
    ) -> None:
        self.data, self.program, self.state = data, program, state
        nmotor = motor_columns.size
        self._acc = _acc_columns(model)
        self._motors = motor_columns
        self._saved = np.zeros(model.nsensordata)
        self._sample = np.zeros(model.nsensordata)
        self._floats = np.zeros(1 + 3 * nmotor)
        self.header = np.zeros(_HEADER_SIZE, dtype=np.int64)
        h = self.header
        h[_PROGRAM] = program.address
        h[_MODEL], h[_DATA] = model._address, data._address
        h[_SENSORDATA], h[_NSENSORDATA] = data.sensordata.ctypes.data, model.nsensordata
        h[_CTRL], h[_NCTRL] = data.ctrl.ctypes.data, model.nu
        h[_TIME] = _time_address(data)
        h[_ACC_COLUMNS], h[_NACC] = self._acc.ctypes.data, self._acc.size
        h[_MOTOR_COLUMNS], h[_NMOTOR] = self._motors.ctypes.data, nmotor
        h[_SAVED], h[_SAMPLE] = self._saved.ctypes.data, self._sample.ctypes.data
        h[_FLOATS] = self._floats.ctypes.data
        h[_STATE], h[_NSTATE] = state.ctypes.data, state.size
        h[_SUBSTEPS] = substeps
        self.reset()

    @property
    def address(self) -> int:
        """The block's address (what the program is handed)."""
        return int(self.header.ctypes.data)

    def reset(self) -> None:
        """Restart the timing as after ``mj_resetData``: no pending sample, zero torques,
        the first step next (the caller resets its kernel state and the data)."""
        self.header[_STEP] = -1
        self.header[_PENDING] = 0
        self.header[_DESYNCHRONIZED] = 0
        self.header[_TICKS] = 0
        self._floats[:] = 0.0
        self._floats[_LAST_TIME] = np.nan

    @property
    def ticks(self) -> int:
        """Control ticks completed since the reset."""
        return int(self.header[_TICKS])

    @property
    def torque(self) -> np.ndarray:
        """The newest torque τ_k (N·m per motor column), a copy."""
        nmotor = self._motors.size
        return self._floats[1 : 1 + nmotor].copy()

    @property
    def desynchronized(self) -> bool:
        """The data's clock went back without a :meth:`reset` (see the module docstring)."""
        return bool(self.header[_DESYNCHRONIZED])


class ControlCallback:
    """The process's compiled ``mjcb_control``: the dispatcher and its table of gimbals.

    Use the module's :data:`CONTROL_CALLBACK`: MuJoCo has one control callback per
    process. :meth:`install` it, :meth:`register` each gimbal's data, step with
    ``mujoco.mj_step`` (any ``nstep``, any thread), :meth:`complete` the batch after a
    step when its outputs are to be read, :meth:`uninstall` to restore what was there.
    Registering and unregistering build a new table and swap it in with one atomic
    store, so threads inside ``mj_step`` never see a half-built one; the retired tables
    are kept until :meth:`uninstall`, since such a thread may still be reading one.
    """

    def __init__(self) -> None:
        self._entries: dict[int, Registration] = {}
        self._tables: list[np.ndarray] = []
        self._previous: object = None
        self._pointer = _CALLBACK_TYPE(_dispatch.address)
        self._installed = False

    @property
    def installed(self) -> bool:
        return self._installed

    def install(self) -> None:
        """Make the dispatcher MuJoCo's control callback. A compiled (ctypes) callback
        already there is called for every data not registered; a Python one cannot be
        called from compiled code, so it is refused."""
        if self._installed:
            return
        previous = mujoco.get_mjcb_control()
        if previous is not None and not isinstance(previous, ctypes._CFuncPtr):
            raise SpecError(
                f"mujoco's control callback is the Python function {previous!r}; "
                "gimbal_sim's compiled callback can only chain to a compiled (ctypes) one: "
                "remove it (mujoco.set_mjcb_control(None)) first"
            )
        self._previous = previous
        self._installed = True
        self._publish()
        mujoco.set_mjcb_control(self._pointer)

    def uninstall(self) -> None:
        """Restore the callback found by :meth:`install` (no step may be running)."""
        if not self._installed:
            return
        mujoco.set_mjcb_control(self._previous)
        set_root(0)
        self._installed = False
        self._previous = None
        self._tables.clear()

    def register(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        program: GimbalProgram,
        state: np.ndarray,
        substeps: int,
        motor_columns: Sequence[int],
    ) -> Registration:
        """Let the callback run ``program`` for ``data`` (of ``model``), its state the
        float64 vector ``state`` (kept and modified in place), ``substeps`` physics steps a
        control tick, the kernel's torques written to ``ctrl[motor_columns]``."""
        if not isinstance(data, mujoco.MjData) or not isinstance(model, mujoco.MjModel):
            raise SpecError(
                f"model, data = {model!r}, {data!r}; a mujoco.MjModel and a mujoco.MjData "
                "are required"
            )
        if data.sensordata.size != model.nsensordata or data.ctrl.size != model.nu:
            raise SpecError("data was not made for model (its sensordata or ctrl size differ)")
        if data._address in self._entries:
            raise SpecError(f"data {data._address:#x} is registered already; unregister it")
        if not isinstance(program, GimbalProgram):
            raise SpecError(f"program = {program!r}; a GimbalProgram is required")
        if (
            not isinstance(state, np.ndarray)
            or state.dtype != np.float64
            or state.ndim != 1
            or not state.flags.c_contiguous
        ):
            raise SpecError(
                f"state = {state!r}; a contiguous one-dimensional float64 array is required"
            )
        if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer):
            raise SpecError(f"substeps = {substeps!r}; a whole number ≥ 1 is required")
        if substeps < 1:
            raise SpecError(f"substeps = {substeps!r}; a whole number ≥ 1 is required")
        motors = np.asarray(motor_columns)
        if (
            motors.ndim != 1
            or motors.size == 0
            or not np.issubdtype(motors.dtype, np.integer)
            or motors.min() < 0
            or motors.max() >= model.nu
            or np.unique(motors).size != motors.size
        ):
            raise SpecError(
                f"motor_columns = {motor_columns!r}; distinct ctrl indices in [0, {model.nu}) "
                "are required"
            )
        entry = Registration(
            model, data, program, state, int(substeps), motors.astype(np.int64, copy=True)
        )
        self._entries[data._address] = entry
        self._publish()
        return entry

    def unregister(self, data: mujoco.MjData) -> None:
        """Stop running a program for ``data``; its steps then go to the previous callback."""
        if self._entries.pop(getattr(data, "_address", None), None) is None:
            raise SpecError(f"data = {data!r} is not registered")
        self._publish()

    def complete(self, entries: Sequence[Registration]) -> None:
        """Finish the pending sample of each entry after ``mj_step`` returned (module
        docstring); :meth:`Batch.complete` does it without building the list each time."""
        Batch(entries).complete()

    def _publish(self) -> None:
        """Build the table of the registered datas and swap it in (if installed)."""
        if not self._installed:
            return
        capacity = 4
        while capacity < 2 * (len(self._entries) + 1):
            capacity *= 2
        mask = capacity - 1
        table = np.zeros(2 + 2 * capacity, dtype=np.int64)
        table[0] = mask
        if self._previous is not None:
            table[1] = ctypes.cast(self._previous, ctypes.c_void_p).value
        slots = table[2:]
        for key, entry in self._entries.items():
            slot = _slot_of(key, mask)
            while slots[2 * slot] != 0:
                slot = (slot + 1) & mask
            slots[2 * slot], slots[2 * slot + 1] = key, entry.address
        self._tables.append(table)
        set_root(int(table.ctypes.data))


class Batch:
    """Registered gimbals stepped and completed together, in one compiled call each.

    Both calls release the GIL: threads may each run a :class:`Batch` of their own part.
    """

    _mj_step = 0

    def __init__(self, entries: Sequence[Registration]) -> None:
        self.entries = tuple(entries)
        self._blocks = np.array([e.address for e in self.entries], dtype=np.int64)

    def complete(self) -> None:
        """Finish each gimbal's pending sample after ``mj_step`` returned."""
        _complete(self._blocks)

    def step(self, nstep: int = 1) -> None:
        """``mj_step(model, data, nstep)`` of every gimbal, then :meth:`complete`, without
        returning to Python between gimbals. MuJoCo is called from compiled code here: an
        error MuJoCo raises inside (``mju_error``) cannot reach Python through it and
        ends the process, where the bindings' ``mj_step`` would raise."""
        if isinstance(nstep, bool) or not isinstance(nstep, int | np.integer) or nstep < 1:
            raise SpecError(f"nstep = {nstep!r}; a whole number ≥ 1 is required")
        if not Batch._mj_step:
            Batch._mj_step = _mj_step_address()
        _step(Batch._mj_step, self._blocks, int(nstep))


CONTROL_CALLBACK = ControlCallback()
"""The process's one :class:`ControlCallback`."""
