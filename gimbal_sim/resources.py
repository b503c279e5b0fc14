"""Files shipped inside the package: MJCF models, scenarios and sensor presets.

They are looked up through the import system, so they are found the same way
from a wheel, an editable install or a source checkout, whatever the working
directory.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from gimbal_sim.validation import SpecError

DEFAULT_MODEL = "gimbal.xml"


def _shipped(package: str, name: str, kind: str, suffix: str) -> Path:
    root = resources.files(package)
    path = root / name
    if not path.is_file() or not name.endswith(suffix):
        # only files of the kind asked for: a model list must not offer README.md
        available = sorted(
            p.name for p in root.iterdir() if p.is_file() and p.name.endswith(suffix)
        )
        raise SpecError(
            f"{kind} {name!r} is not shipped; available {kind}s: {', '.join(available)}"
        )
    return Path(str(path))


def model_path(name: str = DEFAULT_MODEL) -> Path:
    """Path of a shipped MJCF model (``*.xml``), ``gimbal.xml`` by default."""
    return _shipped("gimbal_sim.models", name, "model", ".xml")


def shipped_file(package: str, name: str, kind: str) -> Path:
    """Path of ``name`` in the shipped data package ``package``; ``kind`` names it in errors.

    Only files with ``name``'s suffix (``.toml``, ...) are offered in the error.
    """
    return _shipped(package, name, kind, Path(name).suffix)
