"""``summary.json`` and ``summary.md``: the paper's numbers beside ours, and the configuration."""

from __future__ import annotations

import json
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

from gimbal_sim.reproduce.paper import PAPER_NUMBERS
from gimbal_sim.reproduce.results import Comparison, StudyResult, jsonable

PACKAGES = ("gimbal-sim", "numpy", "scipy", "mujoco", "matplotlib", "filterpy", "gymnasium")


def versions() -> dict[str, str]:
    """Python and the versions of the packages the results depend on."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _fmt(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def write_summary(
    out: Path, results: list[StudyResult], configuration: dict[str, Any]
) -> dict[str, Any]:
    """Write both summaries into ``out``; return the JSON document.

    ``paper`` maps every id of :data:`~gimbal_sim.reproduce.paper.PAPER_NUMBERS`
    to its comparison (a number no study ran is listed with ``ours`` null),
    ``beyond`` holds the results the paper does not have.
    """
    found: dict[str, Comparison] = {}
    for r in results:
        for c in r.comparisons:
            found[c.id] = c
    paper = {}
    for number in PAPER_NUMBERS:
        c = found.get(number.id, Comparison(number.id, None, "", None, "study not run"))
        paper[number.id] = c.row()
    beyond = {k: c.row() for k, c in found.items() if k.startswith("beyond.")}
    document = {
        "configuration": configuration,
        "paper": paper,
        "beyond": beyond,
        "studies": {
            r.name: {
                "figures": r.figures,
                "parameters": r.parameters,
                "chosen": r.chosen,
                "data": r.data,
            }
            for r in results
        },
    }
    document = jsonable(document)
    (out / "summary.json").write_text(json.dumps(document, indent=2, allow_nan=False) + "\n")
    (out / "summary.md").write_text(_markdown(document))
    return document


def _markdown(doc: dict[str, Any]) -> str:
    cfg = doc["configuration"]
    lines = [
        "# Guo & Hong (Sensors 2019) reproduced by gimbal_sim",
        "",
        f"Seed {cfg['seed']}, {'quick' if cfg['quick'] else 'full'} run, "
        f"{cfg['elapsed_s']:.0f} s; studies: {', '.join(cfg['studies'])}. "
        "Agrees: our result holds the paper's claim in direction "
        "(— for an input of the paper's tests).",
        "",
        "| id | section | quantity | paper | ours | unit | claim | agrees | note |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for rows in (doc["paper"], doc["beyond"]):
        for key, row in rows.items():
            agrees = {True: "yes", False: "**no**", None: "—"}[row["agrees"]]
            note = row["note"].replace("|", "/")
            lines.append(
                f"| {key} | {row.get('section', 'beyond')} | {row.get('quantity', '')} | "
                f"{_fmt(row.get('paper'))} | {_fmt(row['ours'])} | {row.get('unit', '')} | "
                f"{row['claim']} | {agrees} | {note} |"
            )
    lines += ["", "## Values the paper lost, as chosen here", ""]
    for name, study in doc["studies"].items():
        for key, text in study["chosen"].items():
            lines.append(f"- {name}, {key}: {text}")
    lines += ["", "## Figures", ""]
    for name, study in doc["studies"].items():
        lines += [f"- {name}: " + ", ".join(f"`{f}`" for f in study["figures"])]
    return "\n".join(lines) + "\n"
