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
   actuation). Right after a reset both are zero. A torque given for tick k + 1
   (:meth:`Registration.apply`, torque mode) takes τ_k's place, and is then the
   one held; then the program's *drive* writes the other ``ctrl`` columns for
   the step (the carrier servos, from t_{j+1}).

The last sample of a batch of steps is still pending when ``mj_step`` returns;
:meth:`ControlCallback.complete` finishes it (all of ``sensordata`` is fresh
then), so that the tick's outputs are ready to read; the next callback then has
nothing pending (:class:`Batch` steps and completes a batch in one compiled
call). The callback also runs inside a plain ``mj_forward``; it tells a new step
by ``d.time`` (which only ``mj_step`` advances): called again at the same time it
only refreshes its saved columns and rewrites the same ``ctrl``, so
``mj_forward`` (rendering, inspection) before or between steps changes nothing.
A data whose clock went back without :meth:`Registration.reset`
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
depends on (this module and its compiled half, the kernel's and the drive's
modules and any listed dependency), and numba caches it there: an edit anywhere
in them gives a new name and a fresh compile, never stale machine code.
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

import mujoco
import numba
import numpy as np

from gimbal_sim.fused import _callback_kernels as kernels
from gimbal_sim.validation import SpecError

_CALLBACK_TYPE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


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

from gimbal_sim.fused._callback_kernels import gimbal_step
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
    kernel: Callable, drive: Callable = kernels.no_drive, depends: Sequence[ModuleType] = ()
) -> str:
    """The hash of everything a program's machine code depends on: numba's version, this
    module's and its compiled half's source, the kernel's and the drive's names and
    modules' source, and each of ``depends``' source."""
    module, name = _importable("kernel", kernel)
    drive_module, drive_name = _importable("drive", drive)
    modules = (sys.modules[__name__], kernels, module, drive_module, *depends)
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
        inside a plain ``mj_forward``). nothing by default.
    depends : sequence of modules, optional
        Further modules whose source the kernel's machine code depends on (the modules of
        the kernels it calls); their source enters the cache key.
    cache_dir : path-like, optional
        Where the generated source and numba's cache go (:func:`default_cache_dir`).
    """

    def __init__(
        self,
        kernel: Callable,
        drive: Callable = kernels.no_drive,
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


def _address(function: ctypes._CFuncPtr) -> int:
    """The C address of a ctypes function pointer."""
    return ctypes.cast(function, ctypes.c_void_p).value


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
        self._acc = kernels.acc_columns(model)
        self._motors = motor_columns
        self._saved = np.zeros(model.nsensordata)
        self._sample = np.zeros(model.nsensordata)
        self._floats = np.zeros(1 + 4 * nmotor)
        self._header = np.zeros(kernels.HEADER_SIZE, dtype=np.int64)
        h = self._header
        h[kernels.PROGRAM] = program.address
        h[kernels.MODEL], h[kernels.DATA] = model._address, data._address
        h[kernels.SENSORDATA], h[kernels.NSENSORDATA] = (
            data.sensordata.ctypes.data,
            model.nsensordata,
        )
        h[kernels.CTRL], h[kernels.NCTRL] = data.ctrl.ctypes.data, model.nu
        h[kernels.TIME] = kernels.time_address(data)
        h[kernels.ACC_COLUMNS], h[kernels.NACC] = self._acc.ctypes.data, self._acc.size
        h[kernels.MOTOR_COLUMNS], h[kernels.NMOTOR] = self._motors.ctypes.data, nmotor
        h[kernels.SAVED] = self._saved.ctypes.data
        h[kernels.SAMPLE] = self._sample.ctypes.data
        h[kernels.FLOATS] = self._floats.ctypes.data
        h[kernels.STATE], h[kernels.NSTATE] = state.ctypes.data, state.size
        h[kernels.SUBSTEPS] = substeps
        self.reset()

    @property
    def address(self) -> int:
        """The block's address (what the program is handed)."""
        return int(self._header.ctypes.data)

    def reset(self) -> None:
        """Restart the timing as after ``mj_resetData``: no pending sample, zero torques,
        the first step next (the caller resets its kernel state and the data)."""
        self._header[kernels.STEP] = -1
        self._header[kernels.PENDING] = 0
        self._header[kernels.DESYNCHRONIZED] = 0
        self._header[kernels.TICKS] = 0
        self._header[kernels.OVERRIDE_TICK] = -1
        self._floats[:] = 0.0
        self._floats[kernels.LAST_TIME] = np.nan

    def apply(self, torque: np.ndarray) -> None:
        """Switch ``torque`` (N·m per motor column) in at the last physics step of the next
        tick to be stepped, in place of the controller's τ, and hold it over the first
        steps of the tick after (an agent's action in torque mode: the loop's
        ``step(torque)``). The kernel still runs; its output is :attr:`torque`."""
        nmotor = self._motors.size
        value = np.asarray(torque, dtype=float)
        if value.shape != (nmotor,) or not np.isfinite(value).all():
            raise SpecError(
                f"torque = {torque!r}; {nmotor} finite values (N·m, one per motor column) "
                "are required"
            )
        h, floats = self._header, self._floats
        # the step next integrated: the last one called back, if its mj_step has not run
        # yet (a plain mj_forward called back at the present time), else the one after
        step = h[kernels.STEP] + (self.data.time != floats[kernels.LAST_TIME])
        floats[1 + 3 * nmotor :] = value
        h[kernels.OVERRIDE_TICK] = step // h[kernels.SUBSTEPS]

    @property
    def ticks(self) -> int:
        """Control ticks completed since the reset."""
        return int(self._header[kernels.TICKS])

    @property
    def torque(self) -> np.ndarray:
        """The newest torque τ_k (N·m per motor column), a copy."""
        nmotor = self._motors.size
        return self._floats[1 : 1 + nmotor].copy()

    @property
    def desynchronized(self) -> bool:
        """The data's clock went back without a :meth:`reset` (see the module docstring)."""
        return bool(self._header[kernels.DESYNCHRONIZED])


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
        self._pointer = _CALLBACK_TYPE(kernels.dispatch.address)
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
        if previous is not None and _address(previous) == kernels.dispatch.address:
            # chaining the dispatcher to itself would recurse for every unregistered data
            raise SpecError(
                "gimbal_sim's control callback is installed by another ControlCallback; "
                "use gimbal_sim.fused.callback.CONTROL_CALLBACK, the process's one"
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
        kernels.set_root(0)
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
        if model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
            # RK4 runs mj_forward (so the callback) at each of its stages within a step
            raise SpecError(
                "model.opt.integrator = RK4; the control callback's timing needs one "
                "mj_forward per step: Euler, implicit or implicitfast"
            )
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
            table[1] = _address(self._previous)
        slots = table[2:]
        for key, entry in self._entries.items():
            slot = kernels.slot_of(key, mask)
            while slots[2 * slot] != 0:
                slot = (slot + 1) & mask
            slots[2 * slot], slots[2 * slot + 1] = key, entry.address
        self._tables.append(table)
        kernels.set_root(int(table.ctypes.data))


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
        kernels.complete_blocks(self._blocks)

    def step(self, nstep: int = 1) -> None:
        """``mj_step(model, data, nstep)`` of every gimbal, then :meth:`complete`, without
        returning to Python between gimbals. MuJoCo is called from compiled code here: an
        error MuJoCo raises inside (``mju_error``) cannot reach Python through it and
        ends the process, where the bindings' ``mj_step`` would raise."""
        if isinstance(nstep, bool) or not isinstance(nstep, int | np.integer) or nstep < 1:
            raise SpecError(f"nstep = {nstep!r}; a whole number ≥ 1 is required")
        if not Batch._mj_step:
            Batch._mj_step = kernels.mj_step_address()
        kernels.step_blocks(Batch._mj_step, self._blocks, int(nstep))


CONTROL_CALLBACK = ControlCallback()
"""The process's one :class:`ControlCallback`."""
