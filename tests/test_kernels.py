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
