"""``summary.json`` and ``summary.md``: the paper's numbers beside ours, and the configuration."""

from __future__ import annotations

import json
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

from gimbal_sim.reproduce.paper import PAPER_NUMBERS
from gimbal_sim.reproduce.results import Comparison, StudyResult, jsonable

README_ROWS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("Q and N dominate the Allan variance (§2.1)", ("allan.dominant_terms",)),
    (
        "static noise variance, Kalman / FLP (§3.3.1, (°/s)², closed loop)",
        ("sim.static.kalman_variance", "sim.static.flp_variance"),
    ),
    (
        "largest PSD reduction, Kalman / FLP (§3.3.1, dB)",
        ("sim.static.kalman_psd_reduction", "sim.static.flp_psd_reduction"),
    ),
    (
        "dynamic noise variance, Kalman / FLP (§3.3.2, closed loop)",
        ("sim.dynamic.kalman_variance", "sim.dynamic.flp_variance"),
    ),
    (
        "Kalman converges faster (§3.3.2, 64-run ensemble)",
        ("sim.dynamic.kalman_converges_faster",),
    ),
    (
        "experiment, static variance Kalman / FLP (§4.1.1, closed loop)",
        ("exp.static.kalman_variance", "exp.static.flp_variance"),
    ),
    ("gyro drift estimate, mean error (§4.1.1, °/s)", ("exp.static.drift_error",)),
    ("Kalman and FLP lead the 20 Hz low-pass (§4.1.2, s)", ("exp.response.lead",)),
    (
        "disturbance angle-error variance, no filter / filter (§4.2, deg², detrended, retuned)",
        ("exp.disturbance.unfiltered_variance", "exp.disturbance.filtered_variance"),
    ),
)
"""The README's excerpt of a full run: a label and the ids of its row (:func:`readme_table`)."""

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


def _fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def readme_table(doc: dict[str, Any]) -> str:
    """The README's table of :data:`README_ROWS` from a ``summary.json`` document."""
    lines = ["| claim (paper section) | paper | ours | agrees |", "|---|---|---|---|"]
    for label, ids in README_ROWS:
        rows = [doc["paper"][i] for i in ids]
        verdicts = [r["agrees"] for r in rows]
        agrees = "**no**" if False in verdicts else "yes" if all(verdicts) else "—"
        paper = " / ".join(_fmt(r["paper"], 3) for r in rows)
        ours = " / ".join(_fmt(r["ours"], 3) for r in rows)
        lines.append(f"| {label} | {paper} | {ours} | {agrees} |")
    return "\n".join(lines) + "\n"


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
