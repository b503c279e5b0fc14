"""What a study returns: its comparisons with the paper, figures, parameters and data."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gimbal_sim.reproduce.paper import BY_ID

DPI = 90
"""Resolution of every figure (modest, so the PNGs stay small)."""


@dataclass(frozen=True)
class Comparison:
    """One of the paper's numbers beside ours.

    Attributes
    ----------
    id : str
        A :data:`~gimbal_sim.reproduce.paper.PAPER_NUMBERS` id, or ``beyond.*``
        for a result the paper does not have.
    ours : float or str or None
        Our value in the paper's unit (or a word).
    claim : str
        The paper's qualitative claim this number supports ("Kalman < FLP < raw").
    agrees : bool or None
        Whether our result holds the claim in direction; None for an input or
        where there is no direction to hold.
    note : str
        Why ours differs, or how it was measured.
    """

    id: str
    ours: float | str | None
    claim: str
    agrees: bool | None
    note: str = ""

    def row(self) -> dict[str, Any]:
        """The JSON entry: the paper's number (if any) and ours."""
        paper = BY_ID.get(self.id)
        out = asdict(self)
        if paper is not None:
            out.update(
                section=paper.section,
                quantity=paper.quantity,
                paper=paper.value,
                unit=paper.unit,
                kind=paper.kind,
            )
        return out


@dataclass
class StudyResult:
    """A study's output.

    Attributes
    ----------
    name : str
    comparisons : list of Comparison
    figures : list of str
        PNG files written into the output folder.
    parameters : dict
        Every parameter the study ran with (chosen values included).
    chosen : dict
        Values the paper lost, with the sentence saying what we chose and why.
    data : dict
        The numbers behind the figures and comparisons (JSON-ready).
    """

    name: str
    comparisons: list[Comparison] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    parameters: dict[str, Any] = field(default_factory=dict)
    chosen: dict[str, str] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)

    def add(self, *comparisons: Comparison) -> None:
        self.comparisons.extend(comparisons)

    def save(self, fig: Any, out: Path, name: str) -> None:
        """Write a matplotlib Figure as ``out/name`` and list it."""
        fig.savefig(out / name, dpi=DPI)
        self.figures.append(name)


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as Python numbers and lists, NaN as None."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def figure(rows: int = 1, cols: int = 1, size: tuple[float, float] = (8.0, 4.5)) -> tuple:
    """A pyplot-free Figure with its axes (no display or backend needed)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    return fig, fig.subplots(rows, cols, squeeze=False)
