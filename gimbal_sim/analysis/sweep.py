"""Sweeps: a grid or a random sample over scenario parameters, with metrics per point.

A point sets dotted keys of the scenario's TOML mapping
(``carrier.0.frequency_hz``, ``carrier.0.amplitude_deg``,
``plant.parameters.friction``, ``sensors``, ``filter``, ``controller``, ...)
and an environment ``seed``. Each point is one gimbal of a native vector env
run with the zero action (the scenario's own filter and controller); its
metrics are :func:`~gimbal_sim.analysis.metrics.loop_metrics` of its own record (after
``settle`` s) and its episode return.

Batching rule: points whose scenario mapping is the same (they differ only
in ``seed``) share one model and run as one batch. Any other key changes a
stage built once per loop (the carrier profile, the plant, the filter), so
it makes a batch of its own. Batches run in-process, or as Ray tasks with
``ray``; the results do not depend on which.
"""

from __future__ import annotations

import csv
import itertools
import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from tqdm.auto import tqdm

from gimbal_sim.analysis.linear import AxisModel
from gimbal_sim.analysis.metrics import loop_metrics
from gimbal_sim.control import RateControllerSpec
from gimbal_sim.distributed import connect, ray_map
from gimbal_sim.env.episodes import resolve_scenario, run_episodes
from gimbal_sim.env.vector_env import GimbalVectorEnv
from gimbal_sim.limits import MAX_POINTS, MAX_SEED, MAX_STEPS
from gimbal_sim.loop import Record
from gimbal_sim.outputs import atomic_output_dir, check_output_dir
from gimbal_sim.scenario.edit import set_dotted, source_mapping
from gimbal_sim.scenario.loader import Scenario, scenario_from_mapping
from gimbal_sim.signals import AXES
from gimbal_sim.validation import SpecError, require_int

SEED = "seed"
METRICS = (
    "los_rate_rms_deg_per_s",
    "angle_error_variance_deg2",
    "isolation_db",
    "los_error_rms_urad",
    "jitter_rms_urad",
)
"""The per-axis metrics of :func:`~gimbal_sim.analysis.metrics.loop_metrics` a sweep tabulates."""

LinearCurve = Callable[[np.ndarray], dict[str, np.ndarray]]
"""Frequencies (Hz) → the linear model's isolation (dB) per axis at them."""

CURVE_POINTS = 200
"""Frequencies of the linear model's curve on the isolation plot (log-spaced)."""


@dataclass(frozen=True)
class Sweep:
    """The points of a sweep and the rows it measured.

    Attributes
    ----------
    keys : list of str
        The swept keys (``seed`` among them).
    rows : list of dict
        One per point: each key's value, then ``return``, ``<metric>.<axis>``
        and, for a point with a ``*frequency_hz`` key and a PI/PID controller,
        ``linear_isolation_db.<axis>`` (:mod:`gimbal_sim.analysis.linear`).
    """

    keys: list[str]
    rows: list[dict[str, Any]]


def sweep_points(
    grid: Mapping[str, Sequence[Any]] | None = None,
    random: Mapping[str, tuple[float, float]] | None = None,
    samples: int = 0,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Every combination of the ``grid`` values, each with ``samples`` random draws of the
    ``random`` keys (uniform in [low, high], from a Generator seeded ``seed``)."""
    grid = dict(grid or {})
    random = dict(random or {})
    for key, values in grid.items():
        if isinstance(values, str) or not isinstance(values, Sequence) or not values:
            raise SpecError(
                f"sweep grid {key} = {values!r}; a non-empty list of values is required"
            )
    for key, bounds in random.items():
        low, high = (float(b) for b in bounds)
        if not (np.isfinite([low, high]).all() and low < high):
            raise SpecError(f"sweep random {key} = {bounds!r}; allowed: (low, high), low < high")
    if random:
        samples = require_int("samples", samples, 1, MAX_POINTS)
    both = sorted(set(grid) & set(random))
    if both:
        raise SpecError(f"{', '.join(both)} given both as grid and random keys")
    combos = [dict(zip(grid, c, strict=True)) for c in itertools.product(*grid.values())]
    if not random:
        points = combos
    else:
        rng = np.random.default_rng(seed)
        draws = [
            {k: float(rng.uniform(*map(float, b))) for k, b in random.items()}
            for _ in range(samples)
        ]
        points = [{**c, **d} for c in combos for d in draws]
    if len(points) > MAX_POINTS:
        raise SpecError(f"the sweep has {len(points)} points; at most {MAX_POINTS}")
    return [{SEED: 0, **p} for p in points]


def run_sweep(
    target: str | os.PathLike[str] | Scenario,
    points: Sequence[Mapping[str, Any]],
    max_episode_steps: int | None = None,
    settle: float = 0.5,
    out: str | os.PathLike[str] | None = None,
    ray: str | None = None,
    progress: bool = True,
) -> Sweep:
    """Run the points (see the module docstring); with ``out``, write the table and plots.

    Parameters
    ----------
    target : str, path or Scenario
        The base scenario: an environment id, a scenario name or a TOML path.
    points : sequence of mapping
        Dotted key → value, and ``seed`` (from :func:`sweep_points`).
    max_episode_steps : int, optional
        Run length in steps (the scenario's duration by default).
    settle : float
        Seconds left out of the metrics.
    out : path, optional
        A new or empty folder: ``results.csv`` (and ``results.parquet`` where
        pyarrow is installed), ``isolation.png`` (when a ``*frequency_hz``
        key is swept) and ``sweep.json``.
    ray : str, optional
        Run each batch as a Ray task (``"auto"`` or an address).
    """
    base = resolve_scenario(target)
    data = source_mapping(base)
    if out is not None:
        check_output_dir(out)
    if ray is not None:
        connect(ray)
    keys = list(dict.fromkeys(k for p in points for k in p))
    groups, mappings = _group_points(base, data, points, max_episode_steps, settle)
    seeds = [require_int(SEED, p.get(SEED, 0), 0, MAX_SEED) for p in points]
    calls = [
        (
            mappings[text],
            base.name,
            base.source,
            [seeds[i] for i in rows],
            max_episode_steps,
            settle,
        )
        for text, rows in groups.items()
    ]
    if ray is not None:
        measured = ray_map(ray, measure_batch, calls)
    else:
        measured = [
            measure_batch(*c)
            for c in tqdm(calls, desc="sweep", unit="batch", disable=None if progress else True)
        ]
    frequency = _frequency_key(keys)
    rows, curves = _rows(base, points, groups, mappings, measured, frequency)
    result = Sweep(keys, rows)
    if out is not None:
        with atomic_output_dir(out) as work:
            write_table(result, work / "results.csv")
            if frequency is not None:
                plot_isolation(
                    result, frequency, work / "isolation.png", base.name, curves, settle
                )
            settings = {
                "scenario": str(target),
                "points": len(points),
                "batches": len(calls),
                "max_episode_steps": max_episode_steps,
                "settle_s": settle,
            }
            (work / "sweep.json").write_text(json.dumps(settings, indent=2, default=str) + "\n")
    return result


def _group_points(
    base: Scenario,
    data: dict[str, Any],
    points: Sequence[Mapping[str, Any]],
    max_episode_steps: int | None,
    settle: float,
) -> tuple[dict[str, list[int]], dict[str, dict[str, Any]]]:
    """The points grouped by the scenario they make (its mapping as canonical JSON → the
    point indices; the seed aside), and each group's scenario mapping; every scenario is
    built and ``settle`` checked against its run length before any runs."""
    groups: dict[str, list[int]] = {}
    mappings: dict[str, dict[str, Any]] = {}
    for i, point in enumerate(points):
        mapping = data
        for key, value in point.items():
            if key != SEED:
                mapping = set_dotted(mapping, key, value)
        text = json.dumps(mapping, sort_keys=True, default=str)
        if text not in mappings:
            scenario = scenario_from_mapping(mapping, base.name, base.source)
            steps = _steps(scenario, max_episode_steps)
            if not 0.0 <= settle < steps / scenario.control_rate:
                raise SpecError(
                    f"settle = {settle!r} s; allowed: [0, {steps / scenario.control_rate}) s, "
                    "shorter than the run"
                )
            mappings[text] = mapping
        groups.setdefault(text, []).append(i)
    return groups, mappings


def _rows(
    base: Scenario,
    points: Sequence[Mapping[str, Any]],
    groups: dict[str, list[int]],
    mappings: dict[str, dict[str, Any]],
    measured: list[list[dict[str, Any]]],
    frequency: str | None,
) -> tuple[list[dict[str, Any]], list[LinearCurve | None]]:
    """One row per point (its settings and metrics, in the points' order) and its group's
    linear isolation curve; with a swept ``frequency`` key, each row also gets the curve's
    value at its frequency (``linear_isolation_db.<axis>``)."""
    rows: list[dict[str, Any]] = [{} for _ in points]
    curves: list[LinearCurve | None] = [None for _ in points]
    for (text, members), results in zip(groups.items(), measured, strict=True):
        curve = None
        if frequency is not None:
            curve = linear_curve(scenario_from_mapping(mappings[text], base.name, base.source))
        for i, result in zip(members, results, strict=True):
            rows[i] = {**points[i], **result}
            curves[i] = curve
            if curve is not None:
                at = curve(np.array([float(points[i][frequency])]))
                rows[i].update({f"linear_isolation_db.{a}": float(at[a][0]) for a in AXES})
    return rows, curves


def _steps(scenario: Scenario, max_episode_steps: int | None) -> int:
    if max_episode_steps is None:
        return round(scenario.duration * scenario.control_rate)
    return require_int("max_episode_steps", max_episode_steps, 2, MAX_STEPS)


def measure_batch(
    mapping: Mapping[str, Any],
    name: str,
    source: Path | None,
    seeds: list[int],
    max_episode_steps: int | None,
    settle: float,
) -> list[dict[str, Any]]:
    """One batch: the scenario ``mapping`` on each seed (one gimbal each), measured.

    A module-level function of plain arguments, so that it runs as a Ray task.
    """
    scenario = scenario_from_mapping(mapping, name, source)
    env = GimbalVectorEnv(
        num_envs=len(seeds),
        max_episode_steps=_steps(scenario, max_episode_steps),
        scenario=scenario,
    )
    batch = run_episodes(env, seeds, record=True)
    out = []
    for i in range(len(seeds)):
        one = Record(batch.record.ticks)
        one.arrays = {k: v[i : i + 1] for k, v in batch.record.arrays.items()}
        metrics = loop_metrics(one, settle=settle)
        row: dict[str, Any] = {"return": float(batch.returns[i])}
        for metric in METRICS:
            for axis in AXES:
                row[f"{metric}.{axis}"] = metrics[metric][axis]
        out.append(row)
    return out


def _frequency_key(keys: Sequence[str]) -> str | None:
    return next((k for k in keys if k.endswith("frequency_hz")), None)


def linear_curve(scenario: Scenario) -> LinearCurve | None:
    """The linear single-axis model's isolation of ``scenario``, per axis, as a function of
    frequency; None unless its controller is a PI/PID (:class:`RateControllerSpec`).

    Per axis, :meth:`gimbal_sim.analysis.linear.AxisModel.isolation_db` with the
    plant's constants and the controller's gains: |ω/ω_c| =
    |(J_r s² + b s + k)/(J s² + (b + kp) s + k + ki)| at s = j2πf, i.e. rotor
    inertia, viscous damping and stiffness only (no Coulomb friction, no
    sensor noise).
    """
    controller = scenario.active_controller
    if not isinstance(controller, RateControllerSpec):
        return None
    plant = scenario.build_plant()
    models = [AxisModel.of_plant(plant, axis) for axis in AXES]

    def curve(frequency_hz: np.ndarray) -> dict[str, np.ndarray]:
        return {
            axis: model.isolation_db(controller.kp[i], controller.ki[i], frequency_hz)
            for i, (axis, model) in enumerate(zip(AXES, models, strict=True))
        }

    return curve


def write_table(result: Sweep, path: Path) -> None:
    """The rows as CSV at ``path``, and as Parquet beside it where pyarrow is installed."""
    columns = list(dict.fromkeys(k for row in result.rows for k in row))
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, columns)
        writer.writeheader()
        for row in result.rows:
            writer.writerow({k: _cell(row.get(k)) for k in columns})
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return
    table = {k: [_cell(row.get(k)) for row in result.rows] for k in columns}
    pq.write_table(pa.table(table), path.with_suffix(".parquet"))


def _cell(value: Any) -> Any:
    """A table cell: lists (a friction pair) as JSON text, None as empty."""
    if isinstance(value, list | tuple | dict):
        return json.dumps(value)
    return value


def plot_isolation(
    result: Sweep,
    frequency: str,
    path: Path,
    title: str,
    curves: Sequence[LinearCurve | None] | None = None,
    settle: float = 0.5,
) -> None:
    """Write :func:`isolation_figure` to ``path`` (PNG)."""
    fig = isolation_figure(result, frequency, title, curves, settle)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def isolation_figure(
    result: Sweep,
    frequency: str,
    title: str,
    curves: Sequence[LinearCurve | None] | None = None,
    settle: float = 0.5,
) -> plt.Figure:
    """Isolation (dB) against frequency per axis the carrier turns, one series per combination
    of the other keys (controller, filter, ...): the simulated RMS ratio (the seeds' mean) as
    points, the linear model (``curves``, one per row, from :func:`linear_curve`) as a line.

    An axis without any simulated isolation (the carrier does not turn about
    it, :func:`~gimbal_sim.analysis.metrics.loop_metrics`) gets no panel. A caption says
    what each line measures and what the linear model leaves out.
    """
    others = [k for k in result.keys if k not in (frequency, SEED)]
    series: dict[str, list[int]] = {}
    for i, row in enumerate(result.rows):
        label = ", ".join(f"{k}={_cell(row[k])}" for k in others)
        series.setdefault(label, []).append(i)
    shown = [
        axis
        for axis in AXES
        if any(row[f"isolation_db.{axis}"] is not None for row in result.rows)
    ]
    freqs = [f for f in (float(row[frequency]) for row in result.rows) if f > 0]
    dense = (
        np.geomspace(min(freqs) / 1.5, max(freqs) * 1.5, CURVE_POINTS) if freqs else np.zeros(0)
    )
    fig, axes = plt.subplots(
        1, max(1, len(shown)), figsize=(max(8, 6 * len(shown)), 5), squeeze=False
    )
    for ax, axis in zip(axes[0], shown, strict=False):
        _isolation_panel(ax, axis, result, frequency, series, curves, dense)
    if not shown:
        axes[0, 0].set_axis_off()
        axes[0, 0].text(
            0.5,
            0.5,
            "the carrier turns no gimbal axis: no isolation to show",
            ha="center",
            va="center",
        )
    caption = _isolation_caption(settle, [axis for axis in AXES if axis not in shown])
    fig.suptitle(f"{title}: base-motion isolation")
    fig.text(0.01, 0.01, caption, fontsize=7, ha="left", va="bottom", wrap=True)
    fig.tight_layout(rect=(0, 0.04 + 0.035 * caption.count("\n"), 1, 1))
    return fig


def _isolation_panel(
    ax: plt.Axes,
    axis: str,
    result: Sweep,
    frequency: str,
    series: dict[str, list[int]],
    curves: Sequence[LinearCurve | None] | None,
    dense: np.ndarray,
) -> None:
    """The panel of ``axis``: per series (its row indices) the seeds' mean simulated
    isolation at each frequency as points, and its linear curve over ``dense``."""
    key = f"isolation_db.{axis}"
    for color, (label, members) in enumerate(series.items()):
        rows = [result.rows[i] for i in members]
        f = np.array(sorted({float(r[frequency]) for r in rows}))
        mean = [_mean(r[key] for r in rows if float(r[frequency]) == x) for x in f]
        prefix = f"{label}: " if label else ""
        ax.semilogx(f, mean, "o", color=f"C{color}", label=f"{prefix}simulated (RMS ratio)")
        curve = curves[members[0]] if curves is not None else None
        if curve is not None:
            ax.semilogx(
                dense,
                curve(dense)[axis],
                "-",
                color=f"C{color}",
                lw=1,
                label=f"{prefix}linear model |ω/ω_c|",
            )
    ax.set_xlabel(f"{frequency} (Hz)")
    ax.set_ylabel("isolation (dB)")
    ax.set_title(axis)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)


def _isolation_caption(settle: float, missing: list[str]) -> str:
    """What each line of the isolation figure measures, and why an axis has no panel."""
    caption = (
        f"simulated: 20·log10(RMS line-of-sight rate / RMS carrier rate about the axis) over "
        f"the run after {settle:g} s, with everything the run has: bearing (Coulomb) "
        "friction, sensor noise, the loop delay and any other carrier motion.\n"
        "linear model: 20·log10|ω/ω_c| of the single-axis PI loop, "
        "(J_r s² + b s + k)/(J s² + (b + kp) s + k + ki): no Coulomb friction and no sensor "
        "noise, which set the simulated level where they dominate."
    )
    if missing:
        caption += (
            f"\nNo panel for {', '.join(missing)}: the carrier hardly turns about "
            f"{'it' if len(missing) == 1 else 'them'} (isolation undefined)."
        )
    return caption


def _mean(values: Any) -> float:
    """Mean of the numbers among ``values``; NaN if none (an axis without isolation)."""
    numbers = [v for v in values if v is not None]
    return float(np.mean(numbers)) if numbers else float("nan")
