"""A datasheet-style Allan deviation plot."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from gimbal_sim import units
from gimbal_sim.allan.fit import AllanAnalysis
from gimbal_sim.allan.model import SENSORS, term_shapes
from gimbal_sim.sensors.datasheet import DATASHEET_OUTPUT_KEYS, datasheet_values, key_unit
from gimbal_sim.sensors.spec import ALLAN_TERMS, AccelerometerSpec, GyroSpec
from gimbal_sim.validation import require_choice

PLOT_UNITS = {GyroSpec: "deg_per_h", AccelerometerSpec: "mg"}
"""Unit (a name of :data:`gimbal_sim.units.UNITS`) of the plotted deviation of each sensor kind."""

UNIT_LABELS = {
    key: units.label(key_unit(key)) for keys in DATASHEET_OUTPUT_KEYS.values() for key in keys
}
"""The printed unit of each datasheet output key."""


def plot_allan(
    analyses: Mapping[str, AllanAnalysis],
    *,
    sensor: str = "gyro",
    title: str = "",
    path: str | Path | None = None,
):
    """A datasheet-style Allan deviation plot; returns the matplotlib Figure.

    Each channel (legend name → analysis) is drawn with its ±1σ band and its
    fitted curve (over the fitted τ range); the asymptote of each fitted term
    (mean over channels) is drawn dotted and labelled in datasheet units. Written to
    ``path`` when given. The figure is built without pyplot, so no display and
    no backend is needed, and a notebook's backend is left as it is.
    """
    # imported here: the analysis needs no matplotlib, and pyplot is never used, so
    # no backend is chosen for (or taken from) a notebook
    from matplotlib.figure import Figure

    require_choice("sensor", sensor, SENSORS)
    cls = SENSORS[sensor]
    unit, size = units.label(PLOT_UNITS[cls]), units.factor(PLOT_UNITS[cls])
    fig = Figure(figsize=(7.5, 5.5), dpi=120)
    ax = fig.subplots()
    first = next(iter(analyses.values()))
    taus = np.geomspace(first.taus[0], first.taus[-1], 200)
    for index, (name, a) in enumerate(analyses.items()):
        color = f"C{index}"
        ax.fill_between(a.taus, a.low / size, a.high / size, color=color, alpha=0.2, lw=0)
        ax.loglog(a.taus, a.adev / size, "o-", color=color, ms=3, lw=1.2, label=f"{name} measured")
        fitted = taus[(taus >= a.tau_range[0]) & (taus <= a.tau_range[1])]
        ax.loglog(fitted, a.fit.adev(fitted) / size, "--", color=color, lw=1, label=f"{name} fit")
    mean = np.mean([a.fit.as_tuple() for a in analyses.values()], axis=0)
    values = datasheet_values(cls, mean)
    shapes = np.sqrt(term_shapes(taus)) * mean
    top = max(float(np.max(a.high)) for a in analyses.values()) / size
    bottom = min(float(np.min(a.low)) for a in analyses.values()) / size
    for j, (symbol, key) in enumerate(zip(ALLAN_TERMS, DATASHEET_OUTPUT_KEYS[cls], strict=True)):
        if mean[j] <= 0:
            continue
        ax.loglog(taus, shapes[:, j] / size, ":", color="0.35", lw=1)
        text = f"{symbol} = {values[key]:.3g} {UNIT_LABELS[key]}"
        if symbol == "B":
            text = f"0.664·B, {text}"
        visible = np.flatnonzero((shapes[:, j] / size >= bottom) & (shapes[:, j] / size <= top))
        if visible.size:
            at = visible[visible.size // 2]
            point = (taus[at], shapes[at, j] / size)
            ax.annotate(
                text, point, fontsize=8, color="0.2", xytext=(4, 4), textcoords="offset points"
            )
    ax.set_ylim(bottom / 2, top * 2)
    ax.set_xlabel("averaging time τ (s)")
    ax.set_ylabel(f"Allan deviation ({unit})")
    ax.set_title(title or f"{sensor} Allan deviation")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig


def plot_calibration(calibration, *, title: str = "", path: str | Path | None = None):
    """The measured deviation with its ±1σ band, both fits and each selected term's curve.

    ``calibration`` is a :class:`~gimbal_sim.allan.calibration.Calibration`;
    the selected model's total is solid, the plain five-term fit dashed and
    every term of the selected model dotted, labelled (GM terms with their T,
    sinusoids with their f₀). Returns the Figure; written to ``path`` if given.
    """
    from matplotlib.figure import Figure  # as in plot_allan: no pyplot, no backend

    a = calibration.analysis
    cls = SENSORS[calibration.sensor]
    unit, size = units.label(PLOT_UNITS[cls]), units.factor(PLOT_UNITS[cls])
    fig = Figure(figsize=(7.5, 5.5), dpi=120)
    ax = fig.subplots()
    taus = np.geomspace(a.taus[0], a.taus[-1], 300)
    ax.fill_between(a.taus, a.low / size, a.high / size, color="C0", alpha=0.2, lw=0)
    ax.loglog(a.taus, a.adev / size, "o", color="C0", ms=3, label="measured (±1σ band)")
    ax.loglog(taus, a.fit.adev(taus) / size, "--", color="C1", lw=1, label="five-term fit")
    if calibration.selected is not None:
        model = calibration.selected.model
        ax.loglog(taus, model.adev(taus) / size, "-", color="C2", lw=1.5, label="selected fit")
        parts = np.sqrt(model.term_variances(taus)) / size
        names = model.term_names()
        details = [""] * 5 + [f", T = {t:.3g} s" for _, t in model.gauss_markov]
        details += [f", f₀ = {f:.3g} Hz" for _, f in model.sinusoids]
        floor = float(np.min(a.low)) / size / 3
        for j, (name, detail) in enumerate(zip(names, details, strict=True)):
            if np.max(parts[:, j]) <= floor:
                continue
            ax.loglog(taus, parts[:, j], ":", color=f"C{3 + j % 7}", lw=1, label=name + detail)
    ax.set_ylim(float(np.min(a.low)) / size / 2, float(np.max(a.high)) / size * 2)
    ax.set_xlabel("averaging time τ (s)")
    ax.set_ylabel(f"Allan deviation ({unit})")
    ax.set_title(title or f"{calibration.sensor} Allan deviation")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig
