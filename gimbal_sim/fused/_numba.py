"""Whether numba is there, and the kernel modules, imported on first use only."""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType


def numba_available() -> bool:
    """True if numba can be imported (checked without importing it)."""
    return importlib.util.find_spec("numba") is not None


def kernels(name: str) -> ModuleType:
    """The kernel module ``gimbal_sim.fused.<name>``: imported, and its cached machine code
    loaded, on first use (numba compiles a kernel at its first call)."""
    return importlib.import_module(f"gimbal_sim.fused.{name}")
