"""The kernels' cache: one folder per version of every kernel module's source."""

from __future__ import annotations

from pathlib import Path

from gimbal_sim.kernels import source_stamp

KERNEL_A = "from gimbal_sim.kernels import kernel\n\n@kernel\ndef a(x):\n    return x + 1.0\n"
KERNEL_B = "from gimbal_sim.kernels import kernel\n\n@kernel\ndef b(x):\n    return 2.0 * x\n"


def test_stamp_follows_every_module_source(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "a.py").write_text(KERNEL_A)
    (tmp_path / "sub" / "b.py").write_text(KERNEL_B)
    (tmp_path / "plain.py").write_text("X = 1\n")
    (tmp_path / "notes.txt").write_text("not a module")
    stamps = {source_stamp(tmp_path)}
    (tmp_path / "notes.txt").write_text("still not a module")
    assert source_stamp(tmp_path) in stamps
    # a callee's edit changes the stamp of every kernel, its callers' included
    (tmp_path / "sub" / "b.py").write_text(KERNEL_B.replace("2.0", "3.0"))
    stamps.add(source_stamp(tmp_path))
    # a module without kernels may define the types a cached kernel's arguments have
    (tmp_path / "plain.py").write_text("X = 2\n")
    stamps.add(source_stamp(tmp_path))
    assert len(stamps) == 3


_STORE = """
import sys
import numpy as np
from gimbal_sim.fused.stored import StoredState
if sys.argv[1] == "own":
    from own_state import Own  # a module only this process imports
    value = (Own(np.arange(3.0)),)
else:
    value = (np.arange(3.0),)
StoredState(value).close()
print("stored")
"""


def test_a_kernel_compiled_for_a_users_own_type_does_not_stop_another_process(tmp_path):
    """One process compiles a package kernel for a NamedTuple of a module of its own, and
    the kernel's cache index then names that type; a process that cannot import it reads
    the index as empty (a cache miss), where numba would raise ModuleNotFoundError."""
    import os
    import subprocess
    import sys

    (tmp_path / "own_state.py").write_text(
        "from typing import NamedTuple\nimport numpy as np\n\n"
        "class Own(NamedTuple):\n    values: np.ndarray\n"
    )
    env = {**os.environ, "GIMBAL_SIM_KERNEL_CACHE": str(tmp_path / "cache")}

    def run(which: str, path: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-c", _STORE, which],
            env={**env, "PYTHONPATH": path},
            capture_output=True,
            text=True,
            timeout=600,
        )

    first = run("own", str(tmp_path))
    assert first.returncode == 0, first.stderr
    other = run("plain", "")
    assert other.returncode == 0 and "stored" in other.stdout, other.stderr
