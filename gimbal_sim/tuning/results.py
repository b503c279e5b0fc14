"""A tuning run's result files: ``best.json``, ``tuned.toml`` and ``convergence.png``.

Each is written to a temporary name and renamed into place, so a file is
there complete or not at all (``history.jsonl`` beside them is appended live).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from gimbal_sim.toml_writer import dumps


def write_atomic(path: Path, write: Callable[[Path], None]) -> None:
    """Run ``write(temporary)`` and rename the temporary file onto ``path``."""
    partial = path.with_name(f".{path.name}.partial{path.suffix}")
    try:
        write(partial)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)


def write_results(
    folder: Path,
    best: Mapping[str, Any],
    scenario_mapping: Mapping[str, Any],
    entries: Sequence[Mapping[str, Any]],
    title: str,
    header: str = "",
) -> None:
    """``best.json``, ``tuned.toml`` (``header``, comment lines, first) and
    ``convergence.png`` into ``folder``."""
    text = json.dumps(best, indent=2) + "\n"
    write_atomic(folder / "best.json", lambda p: p.write_text(text, encoding="utf-8"))
    toml = header + dumps(scenario_mapping)
    write_atomic(folder / "tuned.toml", lambda p: p.write_text(toml, encoding="utf-8"))
    write_atomic(folder / "convergence.png", lambda p: plot_convergence(entries, p, title))


def plot_convergence(entries: Sequence[Mapping[str, Any]], path: Path, title: str) -> None:
    """Every candidate's cost and the best so far, against evaluations (log cost axis)."""
    search = [e for e in entries if e["role"] == "search"]
    initial = [e["cost"] for e in entries if e["role"] == "initial"]
    costs = np.array([e["cost"] for e in search])
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    n = np.arange(1, len(costs) + 1)
    ax.plot(n, costs, ".", color="0.6", ms=4, label="candidate")
    if len(costs):
        ax.plot(n, np.minimum.accumulate(costs), color="C0", lw=2, label="best so far")
    if initial:
        ax.axhline(initial[0], color="C3", ls="--", lw=1, label="before tuning")
    if len(costs) and (costs > 0).all():
        ax.set_yscale("log")
    ax.set_xlabel("candidate evaluations")
    ax.set_ylabel("cost (− mean episode return)")
    ax.set_title(title, fontsize=10)
    ax.legend()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
