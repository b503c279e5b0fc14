"""Reports of an Allan analysis: the allan.json content and the printed tables.

:func:`allan_report` describes the five-term analyses of one or more channels
(:func:`gimbal_sim.allan.analyse`), with the injected coefficients of a
simulated preset beside them when given; :func:`calibration_report` extends it
for a log's :class:`~gimbal_sim.allan.calibration.Calibration`. Their keys:

=============================  =====================================================
``sensor``, ``source``         the sensor kind and where the record came from
                               (:meth:`~gimbal_sim.allan.io.RateLog.source`,
                               :attr:`~gimbal_sim.allan.io.PresetRecord.source`)
``fit_tau_range_s``            the τ range fitted, s
``injected``                   the preset's coefficients (null for a log)
``recovered``                  per channel, the fitted coefficients
``slope_readings``             per channel, the classic readings off the curve
``recovered_over_injected``    per channel, recovered / injected (null where 0)
``confidence_level``           level of the coefficient intervals
``recovered_low``,             per channel, the interval ends (high null = no
``recovered_high``             upper limit)
``interval_kind``              "two-sided", "upper limit" (low = 0) or "not fitted"
``interval_dof``               equivalent degrees of freedom of a two-sided term
``injected_inside``            per channel, whether each injected value is inside
``curve``                      τ (s) and per channel adev, low, high (±1σ), edf
=============================  =====================================================

Coefficients are in datasheet units (:meth:`AllanCoefficients.datasheet
<gimbal_sim.allan.AllanCoefficients.datasheet>`), the curve in SI units.
:func:`report_json` writes a report as strict JSON (NaN and ±inf as null).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping

from gimbal_sim.allan.calibration import Calibration
from gimbal_sim.allan.fit import AllanAnalysis
from gimbal_sim.allan.intervals import NOT_FITTED, UPPER_LIMIT, AllanIntervals
from gimbal_sim.allan.model import SENSORS
from gimbal_sim.sensors.datasheet import DATASHEET_OUTPUT_KEYS, datasheet_values
from gimbal_sim.sensors.spec import ALLAN_TERMS

RECORD_BAND_LEVEL = 0.95
"""Level of the record's own band that :func:`calibration_report` lists."""


def allan_report(
    sensor: str,
    source: dict,
    analyses: Mapping[str, AllanAnalysis],
    injected: dict[str, float] | None = None,
) -> dict:
    """The allan.json content of ``analyses`` (channel name → analysis); keys in the module
    docstring. ``injected`` holds a simulated preset's datasheet coefficients."""
    first = next(iter(analyses.values()))
    recovered = {name: a.fit.datasheet(sensor) for name, a in analyses.items()}
    report = {
        "sensor": sensor,
        "source": source,
        "fit_tau_range_s": list(first.tau_range),
        "injected": injected,
        "recovered": recovered,
        "slope_readings": {name: a.readings.datasheet(sensor) for name, a in analyses.items()},
    }
    if injected is not None:
        report["recovered_over_injected"] = {
            name: {key: _ratio(values[key], value) for key, value in injected.items()}
            for name, values in recovered.items()
        }
    keys = DATASHEET_OUTPUT_KEYS[SENSORS[sensor]]
    report["confidence_level"] = first.intervals.confidence
    report["recovered_low"] = {n: a.intervals.low.datasheet(sensor) for n, a in analyses.items()}
    report["recovered_high"] = {n: a.intervals.high.datasheet(sensor) for n, a in analyses.items()}
    report["interval_kind"] = {
        name: dict(zip(keys, a.intervals.kinds, strict=True)) for name, a in analyses.items()
    }
    report["interval_dof"] = {
        name: dict(zip(keys, a.intervals.dof, strict=True)) for name, a in analyses.items()
    }
    if injected is not None:
        report["injected_inside"] = {
            name: injected_inside(a.intervals, sensor, injected) for name, a in analyses.items()
        }
    curve = {"taus_s": first.taus.tolist()}
    for name, a in analyses.items():
        curve[name] = {key: getattr(a, key).tolist() for key in ("adev", "low", "high", "edf")}
    report["curve"] = curve
    report["curve_units"] = "SI (rad/s for a gyro, m/s^2 for an accelerometer)"
    return report


def calibration_report(calibration: Calibration, source: dict) -> dict:
    """:func:`allan_report` of a log's calibration, plus what the calibration found.

    Added keys: ``outliers`` (the action and what was found), ``preset_terms``
    (what sensor.toml holds), ``checked_tau_max_s`` (s, the longest τ a preset
    must reproduce), ``model_over_measured`` (the worst model/measured ratios
    of the five-term fit and of the selected one) and, with a selected model,
    ``selected`` (its terms, χ², selection steps, reproduction and datasheet
    values with intervals) and ``record_band_95`` (the record's own band at
    each checked τ, as factors of its value). The channel is named by
    ``source["column"]``.
    """
    a = calibration.analysis
    report = allan_report(calibration.sensor, source, {source["column"]: a})
    report["outliers"] = {
        "action": calibration.outlier_action,
        **calibration.outliers.report(a.fs),
    }
    report["preset_terms"] = calibration.preset_terms()  # what sensor.toml holds
    report["checked_tau_max_s"] = float(a.taus[calibration.checked][-1])
    report["model_over_measured"] = {"five": calibration.worst("five")}
    if calibration.selected is not None:
        fit = calibration.selected
        report["model_over_measured"]["selected"] = calibration.worst("selected")
        report["selected"] = {
            "terms": fit.model.term_names(),
            "bandwidth_fitted": fit.model.bandwidth > 0,
            "chi2": fit.chi2,
            "points": fit.points,
            "parameters": fit.parameters,
            "selection": [step.as_dict() for step in fit.selection],
            "reproduction": calibration.reproduction.as_dict(),
            **calibration.model_datasheet(),
        }
        low, high = calibration.band(RECORD_BAND_LEVEL)
        report["record_band_95"] = {
            "tau_s": a.taus[calibration.checked].tolist(),
            "low": low.tolist(),
            "high": high.tolist(),
        }
    return report


def report_json(report: dict) -> str:
    """``report`` as indented strict JSON (NaN and ±inf as null), ending in a newline."""
    return json.dumps(json_safe(report), indent=2, allow_nan=False) + "\n"


def injected_inside(
    intervals: AllanIntervals, sensor: str, injected: Mapping[str, float]
) -> dict[str, bool]:
    """For each injected datasheet value, whether the interval (datasheet units) holds it."""
    low, high = intervals.low.datasheet(sensor), intervals.high.datasheet(sensor)
    return {key: bool(low[key] <= value <= high[key]) for key, value in injected.items()}


def interval_text(kind: str, low: float, high: float) -> str:
    """A coefficient interval as printed: ``[low, high]``, ``≤ high`` or why there is none."""
    if kind == NOT_FITTED:
        return "not fitted (held at 0)"
    if kind == UPPER_LIMIT:
        return f"≤ {high:.4g}" if math.isfinite(high) else "no upper limit"
    return f"[{low:.4g}, {high:.4g}]"


def coefficient_table(
    sensor: str,
    source: dict,
    analyses: Mapping[str, AllanAnalysis],
    injected: Mapping[str, float] | None = None,
) -> str:
    """The recovered coefficients and their intervals (and the injected ones), one row each.

    Datasheet units; with ``injected``, a last column says whether the interval holds it.
    """
    first = next(iter(analyses.values()))
    level = f"{100 * first.intervals.confidence:.4g} %"
    what = source.get("preset") or source["input"]
    lines = [
        f"{sensor} Allan coefficients (five-term fit) of {what}, {level} confidence intervals:"
    ]
    columns = ["axis", "coefficient", *(["injected"] if injected else []), "recovered"]
    columns += ["interval", *(["inside"] if injected else [])]
    rows = []
    keys = DATASHEET_OUTPUT_KEYS[SENSORS[sensor]]
    for name, a in analyses.items():
        value = a.fit.datasheet(sensor)
        low, high = a.intervals.low.datasheet(sensor), a.intervals.high.datasheet(sensor)
        inside = injected_inside(a.intervals, sensor, injected) if injected else {}
        for key, kind in zip(keys, a.intervals.kinds, strict=True):
            row = [name, key, *([f"{injected[key]:.4g}"] if injected else [])]
            row += [f"{value[key]:.4g}", interval_text(kind, low[key], high[key])]
            rows.append(row + (["yes" if inside[key] else "NO"] if injected else []))
    return _aligned(lines, columns, rows)


def preset_table(calibration: Calibration, source: dict) -> str:
    """What sensor.toml holds, one row per value in datasheet units, with its interval.

    The intervals are the selected fit's (or the five-term fit's, without one); a
    coefficient written as 0 says why (not in the model, or negligible: below
    :data:`~gimbal_sim.allan.calibration.NEGLIGIBLE` of the Allan variance at every τ).
    """
    sensor, a, fit = calibration.sensor, calibration.analysis, calibration.selected
    written = datasheet_values(SENSORS[sensor], calibration.preset_five().as_tuple())
    level = f"{100 * a.intervals.confidence:.4g} %"
    what = "selected fit" if fit is not None else "five-term fit"
    terms = ", ".join(calibration.preset_terms()) or "none"
    lines = [
        f"{sensor} preset written to sensor.toml from {source['input']} [{source['column']}] "
        f"({what}; terms {terms}), {level} confidence intervals:"
    ]
    rows = []
    if fit is None:
        low, high = a.intervals.low.datasheet(sensor), a.intervals.high.datasheet(sensor)
        kinds = dict(zip(written, a.intervals.kinds, strict=True))
        fitted = a.fit.datasheet(sensor)
        intervals = {k: interval_text(kinds[k], low[k], high[k]) for k in written}
    else:
        table = calibration.model_datasheet()
        fitted = {k: v["value"] for k, v in table["five"].items()}
        intervals = {k: f"[{v['low']:.4g}, {v['high']:.4g}]" for k, v in table["five"].items()}
    for (key, value), letter in zip(written.items(), ALLAN_TERMS, strict=True):
        if value:
            rows.append([letter, key, f"{value:.4g}", intervals[key]])
        else:
            why = "negligible, written as 0" if fitted[key] else "not in the model"
            rows.append([letter, key, "0", why])
    if fit is not None:
        for i, term in enumerate(table["gauss_markov"]):
            rows += _extra_rows(f"GM{i + 1}", term)
        for j, term in enumerate(table["sinusoids"]):
            rows += _extra_rows(f"S{j + 1}", term)
        if table["bandwidth_hz"]:
            low, high = table["bandwidth_hz_interval"]
            rows.append(
                ["", "bandwidth_hz", f"{table['bandwidth_hz']:.4g}", f"[{low:.4g}, {high:.4g}]"]
            )
    return _aligned(lines, ["term", "key", "value", "interval"], rows)


def calibration_summary(calibration: Calibration) -> str:
    """The lines printed under :func:`preset_table`: each fit's model/measured range over
    the checked τ, the reproduction bound kept, and the outliers found."""
    a = calibration.analysis
    longest = float(a.taus[calibration.checked][-1])
    which = ["five", *(["selected"] if calibration.selected is not None else [])]
    lines = []
    for name in which:
        worst = calibration.worst(name)
        lines.append(
            f"{name} fit: model/measured {worst['lowest']:.3f} to {worst['highest']:.3f} "
            f"at octave τ ≤ {longest:.4g} s"
        )
    if calibration.selected is not None and calibration.reproduction.bound is not None:
        reproduction = calibration.reproduction
        lines.append(
            f"selected fit held within ×{reproduction.bound:g} of the record "
            f"(Δχ² {reproduction.delta_chi2:.2f} ≤ {reproduction.threshold:.2f})"
        )
    lines.append(f"outliers: {calibration.outliers.indices.size} ({calibration.outlier_action})")
    return "\n".join(lines)


def plot_title(sensor: str, source: dict) -> str:
    """allan.png's title: the sensor kind and the preset, or the log and its column."""
    what = source.get("preset") or f"{source['input']} [{source['column']}]"
    return f"{sensor} Allan deviation: {what}"


def _aligned(lines: list[str], columns: list[str], rows: list[list[str]]) -> str:
    """``lines``, then ``columns`` and ``rows`` as left-aligned columns (trailing spaces cut)."""
    widths = [max(len(r[i]) for r in [columns, *rows]) for i in range(len(columns))]
    for row in [columns, *rows]:
        lines.append("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)))
    return "\n".join(line.rstrip() for line in lines)


def _extra_rows(name: str, term: dict) -> list[list[str]]:
    """Rows of a Gauss–Markov or sinusoid term: each value beside its ``*_interval``."""
    rows = []
    for key, value in term.items():
        if not key.endswith("_interval"):
            low, high = term[f"{key}_interval"]
            rows.append([name, key, f"{value:.4g}", f"[{low:.4g}, {high:.4g}]"])
    return rows


def json_safe(value):
    """``value`` with NaN and ±inf (not JSON) replaced by None, through dicts, lists, tuples."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _ratio(recovered: float, injected: float) -> float | None:
    """recovered/injected, or None where nothing was injected."""
    return recovered / injected if injected else None
