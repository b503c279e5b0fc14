"""The wheel holds every package of the source tree (the list in pyproject.toml is explicit,
because models/ and envs/ are mapped in from the repository root)."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_of_the_source_tree_is_in_the_wheel():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    found = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for init in (ROOT / "gimbal_sim").rglob("__init__.py")
    }
    assert found <= listed, f"add to [tool.setuptools] packages: {sorted(found - listed)}"
    assert {"gimbal_sim.models", "gimbal_sim.envs"} <= listed


def test_the_benchmark_harness_stays_out_of_the_wheel():
    """benchmarks/ is a top-level folder of the repository (``python -m benchmarks``), not
    a package of the wheel: nothing in the setuptools configuration names or maps it, and
    it is not under gimbal_sim/, whose packages are the wheel's (the wheel itself is
    checked in .ci/run)."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert (ROOT / "benchmarks" / "__init__.py").is_file()
    named = [*config["packages"], *config["package-dir"], *config.get("package-data", {})]
    mapped = list(config["package-dir"].values())
    assert not [n for n in named if n.split(".")[0] == "benchmarks"], named
    assert not [d for d in mapped if Path(d).parts[0] == "benchmarks"], mapped
    assert not (ROOT / "gimbal_sim" / "benchmarks").exists()
