"""Compiled per-tick kernels: the decorator every stage's kernel is made with, and its cache.

A shipped stage's per-tick math is one function, compiled by numba and
executed by both paths: the stage's own ``step`` (the general path, one
Python call per stage and tick) and the composed tick of the fast path,
which calls the same compiled functions.

The contract between a stage and the fast path:

- ``stage.kernel_state()`` returns a NamedTuple (defined beside the stage)
  of the stage's *live* arrays: the very arrays the stage's own methods
  read and update in place, so a tick on either path leaves the stage as
  the other would. It returns None where this instance's options have no
  kernel; the fast path then refuses the loop, naming the option.
- Those arrays stay the same objects, and the state's numbers the same, from
  a reset to the next, except where the stage says so (a sensor's ``ensure``
  returning True after a refill, the Kalman gain table growing): the fast
  path stores the states once per reset (:mod:`gimbal_sim.fused.stored`) and
  stores them again only then. A stage that rebinds an array or changes a
  number of its state between resets in another way must say so the same way.
- The stage's module, or the ``kernels`` module of its package
  (``plant/kernels.py``, ``sensors/kernels.py``, ``profiles/kernels.py``),
  defines its per-tick math as ``@kernel`` functions of
  one row (one gimbal): ``f(state, row, inputs..., outputs...) -> status``,
  and a ``@kernel`` loop over the rows that the stage's ``step`` calls.
  The fast path imports the row function from that module and calls it
  with ``kernel_state()``; nothing outside the stage's module reads its
  private attributes.
- A kernel raises nothing: it returns :data:`OK` or a status saying where
  the caller must take over, before changing the state concerned.

:func:`kernel` is ``numba.njit``
with a disk cache that knows what numba's own does not: a kernel inlines
the kernels it calls, so its machine code is stale when any of them
changes, not only when its own file does (numba stamps a cache entry with
the source file the function is defined in, and nothing else).

The cache therefore lives in one folder per *version of the kernels*:
``<cache>/<stamp>/<module path>/``, where the stamp hashes the source of
every module of the package and numba's version. Every module, not only
those defining kernels: a cache entry also names the types of its
arguments (a stage's state NamedTuple, defined beside the stage), which
numba unpickles from their modules, and a kernel may read constants from
anywhere. An edit to any module moves every kernel to a fresh folder (a
recompile on the next run, 10–60 s); nothing stale is ever loaded. ``<cache>`` is
``$GIMBAL_SIM_KERNEL_CACHE``, else ``$XDG_CACHE_HOME/gimbal_sim/kernels``,
else ``~/.cache/gimbal_sim/kernels``. Where it cannot be written, the
kernels go to a folder of the process's own, so they compile once per
process and nothing is read from beside the sources.

A new stamp's folder removes those of other stamps unused for a week (a
few MB each); recent ones stay, for other checkouts sharing the cache. A
kernel's index of cached signatures that names a type this process cannot
import (a user's own stage state) reads as empty: the kernel compiles here.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any, TypeVar

import numba
from numba.core.caching import CacheImpl, IndexDataCacheFile, _CacheLocator

F = TypeVar("F", bound=Callable[..., Any])

OK, HAND_OVER, UNSTABLE, NONFINITE_MEASUREMENT, NONFINITE_CONTROLLER_INPUT = range(5)
"""Kernel statuses: done; or the caller takes over the tick (a control beyond MuJoCo's
bound, a diverged gimbal), the plant went unstable, a measurement or a controller
input is not finite."""

_PACKAGE = Path(__file__).resolve().parent


def cache_root() -> Path:
    """The folder that holds the kernels' cache folders (see the module docstring)."""
    given = os.environ.get("GIMBAL_SIM_KERNEL_CACHE")
    if given:
        return Path(given)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "gimbal_sim" / "kernels"


def source_stamp(package: Path) -> str:
    """Hash of the source of every module under ``package``, with its path, and numba's
    version: one value per version of the package's code."""
    digest = hashlib.sha256(numba.__version__.encode())
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@cache
def kernel_stamp() -> str:
    """:func:`source_stamp` of this package, computed once per process."""
    return source_stamp(_PACKAGE)


_UNUSED = 7 * 86400.0
"""Age (s) after which another stamp's folder is removed."""


@cache
def _stamped_folder() -> Path:
    """``<cache root>/<stamp>``, made on first use (module docstring); a process-private
    folder where the root cannot be written."""
    root = cache_root()
    folder = root / kernel_stamp()
    try:
        if not folder.is_dir():
            folder.mkdir(parents=True, exist_ok=True)
            now = time.time()
            for other in root.iterdir():
                if other.is_dir() and other != folder and now - other.stat().st_mtime > _UNUSED:
                    shutil.rmtree(other, ignore_errors=True)
        os.utime(folder)
    except OSError:
        folder = Path(tempfile.mkdtemp(prefix="gimbal_sim-kernels-"))
    return folder


class _KernelCacheLocator(_CacheLocator):
    """numba's cache locator for the package's kernels (module docstring): every kernel of
    one version of the kernel sources in one stamped folder, one subfolder per module."""

    def __init__(self, py_func: Callable[..., Any], py_file: str) -> None:
        self._lineno = py_func.__code__.co_firstlineno
        relative = Path(py_file).resolve().relative_to(_PACKAGE).with_suffix("")
        self._cache_path = str(_stamped_folder().joinpath(*relative.parts))

    def ensure_cache_path(self) -> None:
        os.makedirs(self._cache_path, exist_ok=True)
        # raises OSError where the folder cannot be written (numba then compiles in memory)
        Path(self._cache_path, ".writable").touch()

    def get_cache_path(self) -> str:
        return self._cache_path

    def get_source_stamp(self) -> str:
        return kernel_stamp()

    def get_disambiguator(self) -> str:
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func: Callable[..., Any], py_file: str) -> _CacheLocator | None:
        if not Path(py_file).resolve().is_relative_to(_PACKAGE):
            return None
        locator = cls(py_func, py_file)
        try:
            locator.ensure_cache_path()
        except OSError:
            # never None for a package file: numba would then try the folder beside it
            locator._cache_path = tempfile.mkdtemp(prefix="gimbal_sim-kernels-")
        return locator


if _KernelCacheLocator not in CacheImpl._locator_classes:
    CacheImpl._locator_classes.insert(0, _KernelCacheLocator)


class _TolerantIndex(IndexDataCacheFile):
    """A kernel's cache index that reads as empty where it names a type this process
    cannot import: numba keeps every signature a kernel was compiled for in one index,
    and a signature with a user's own state type (a NamedTuple of a module only that
    user's process imports) would otherwise stop every other process at the kernel's
    first call. The kernel then compiles here, as on a cache miss."""

    def _load_index(self) -> dict:
        try:
            return super()._load_index()
        except (ImportError, AttributeError):
            return {}


def _tolerate_foreign_types(dispatcher: Any) -> None:
    cached = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    if type(cached) is IndexDataCacheFile:
        cached.__class__ = _TolerantIndex


def kernel(
    function: F | None = None,
    *,
    inline: bool = False,
    allocates: bool = True,
    counted: bool = True,
) -> Any:
    """``numba.njit(cache=True)`` with the package's kernel cache (module docstring).

    Kernels take and return numbers, NumPy arrays and tuples (NamedTuples of
    arrays for a stage's state); they raise nothing, returning a status where
    the caller must take over, and are compiled with NumPy's error model
    (x/0 is ±inf or NaN, not a ZeroDivisionError).

    ``@kernel(inline=True)`` makes numba inline the function into every kernel
    that calls it (``inline="always"``): meant for row kernels and their
    helpers. ``@kernel(allocates=False)`` compiles without numba's runtime
    (``_nrt=False``): the kernel, and all it inlines, may make no array, and
    numba then counts no references to the arrays it is handed; meant for the
    loops over rows. Measured on a loop over 256 rows of the low-pass
    filter: 94 ns a row with reference counting, 11 ns without; views made
    per row or local names for a state's arrays cost the same atomic counts,
    so row kernels index the state's and the batch's arrays element by
    element. ``@kernel(counted=False)`` is both: a kernel that allocates no
    array, inlined into its callers (numba updates the count of every array of
    a NamedTuple where a branch reads one of them or where the tuple is passed
    to a call: with a stage state of ~20 arrays ~1 µs per sensor row and tick,
    against ~0.1 µs without). A counted caller that inlines such a kernel counts
    again.
    """

    def make(f: F) -> F:
        options: dict[str, Any] = {"cache": True, "error_model": "numpy"}
        options["inline"] = "always" if inline or not counted else "never"
        if not allocates or not counted:
            options["_nrt"] = False
        dispatcher = numba.njit(**options)(f)
        _tolerate_foreign_types(dispatcher)
        return dispatcher

    return make if function is None else make(function)


__all__ = [
    "HAND_OVER",
    "NONFINITE_CONTROLLER_INPUT",
    "NONFINITE_MEASUREMENT",
    "OK",
    "UNSTABLE",
    "cache_root",
    "kernel",
    "kernel_stamp",
    "source_stamp",
]
