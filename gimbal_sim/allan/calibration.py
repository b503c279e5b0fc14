"""Calibration of a sensor preset from a static log: outliers, the fits, the preset.

:func:`calibrate` runs the whole chain on one channel: find (and optionally
replace) outliers, the Allan deviation, the plain five-term analysis
(:func:`gimbal_sim.allan.analyse`, with its coefficient intervals), the
extended fit with the terms selected (``terms="auto"``) and each fit's worst
model/measured ratio over the τ that a preset must reproduce (octaves up to a
tenth of the record). :meth:`Calibration.preset_toml` writes the selected
model as a sensor preset in datasheet units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from gimbal_sim import units
from gimbal_sim.allan.deviation import confidence_interval
from gimbal_sim.allan.fit import AllanAnalysis, analyse, fit_allan, flicker_band
from gimbal_sim.allan.model import SENSORS, AllanCoefficients
from gimbal_sim.allan.nonlinear import ModelFit, fit_model
from gimbal_sim.allan.outliers import OUTLIER_THRESHOLD, Outliers, find_outliers, replace_outliers
from gimbal_sim.allan.select import tone_seeds
from gimbal_sim.sensors.datasheet import (
    DATASHEET_KEYS,
    DATASHEET_OUTPUT_KEYS,
    TERM_SIZE_UNITS,
    datasheet_values,
)
from gimbal_sim.sensors.spec import ALLAN_TERMS
from gimbal_sim.validation import require_choice

OUTLIER_ACTIONS = ("keep", "remove")

NEGLIGIBLE = 1e-4
"""A five-term coefficient whose variance stays below this share of the model's everywhere
is written as 0 (its process would cost simulation time and change nothing)."""

CHECKED_FRACTION = 10
"""A preset must reproduce the record at octave τ up to record length / this."""

REPRODUCTION_BOUNDS = (1.15, 1.10, 1.05)
"""Factors tried, tightest last, as the most the selected model may differ from the record at
a checked τ (see :func:`calibrate`): below 1.15 they leave room for a simulation's own
scatter (6–12 % at τ = record/10 for the mean of six simulated records)."""

REPRODUCTION_LEVEL = 0.95
"""A bounded refit is kept when the record does not reject it at this level against the
unbounded one: Δχ² ≤ χ²₁ quantile (3.84)."""


@dataclass(frozen=True)
class Reproduction:
    """The bounded refit of the selected model (see :func:`calibrate`).

    Attributes
    ----------
    bound : float or None
        The factor kept (None: none was needed or none was admissible).
    delta_chi2 : float
        χ² of the kept (or last tried) bounded fit minus that of the unbounded one.
    threshold : float
        The largest Δχ² admitted.
    tried : tuple of (float, float)
        (bound, Δχ²) of each refit tried.
    """

    bound: float | None
    delta_chi2: float
    threshold: float
    tried: tuple[tuple[float, float], ...] = ()

    def as_dict(self) -> dict:
        return {
            "bound": self.bound,
            "delta_chi2": self.delta_chi2,
            "threshold": self.threshold,
            "tried": [{"bound": b, "delta_chi2": d} for b, d in self.tried],
        }


@dataclass(frozen=True)
class Calibration:
    """One channel's calibration (see :func:`calibrate`).

    Attributes
    ----------
    sensor : str
    analysis : AllanAnalysis
        The plain five-term analysis (curve, band, fit, intervals).
    selected : ModelFit or None
        The extended fit (None with five terms only).
    outliers : Outliers
    outlier_action : str
    checked : ndarray of bool
        The Allan points a preset must reproduce (τ ≤ record/10).
    reproduction : Reproduction or None
        The bounded refit of the selected model (None with five terms only).
    """

    sensor: str
    analysis: AllanAnalysis
    selected: ModelFit | None
    outliers: Outliers
    outlier_action: str
    checked: np.ndarray
    reproduction: Reproduction | None = None

    def band(self, confidence: float = REPRODUCTION_LEVEL) -> tuple[np.ndarray, np.ndarray]:
        """The record's own interval at each checked τ, as factors (low, high) of its value.

        The chi-squared interval of each Allan point at level ``confidence``
        with the equivalent degrees of freedom of the five-term fit
        (:func:`gimbal_sim.allan.confidence_interval`): where a correct model
        of the sensor lies if the record is one realization of it.
        """
        a = self.analysis
        low, high = confidence_interval(a.adev, a.edf, confidence)
        return low[self.checked] / a.adev[self.checked], high[self.checked] / a.adev[self.checked]

    def ratios(self, which: str) -> np.ndarray:
        """Model/measured Allan deviation at the checked points, ``"five"`` or ``"selected"``."""
        a = self.analysis
        taus = a.taus[self.checked]
        model = a.fit if which == "five" else self.selected.model
        return model.adev(taus) / a.adev[self.checked]

    def worst(self, which: str) -> dict[str, float]:
        """The lowest and highest ratio and the worst factor max(r, 1/r) with its τ."""
        r = self.ratios(which)
        at = int(np.argmax(np.maximum(r, 1 / r)))
        return {
            "lowest": float(r.min()),
            "highest": float(r.max()),
            "worst_factor": float(max(r[at], 1 / r[at])),
            "worst_tau_s": float(self.analysis.taus[self.checked][at]),
        }

    def model_datasheet(self) -> dict:
        """The selected model's terms in datasheet units, with their intervals."""
        fit = self.selected
        cls = SENSORS[self.sensor]
        level = self.analysis.intervals.confidence
        bounds = fit.intervals(level)
        size_unit = TERM_SIZE_UNITS[cls][0]
        size = units.factor(size_unit)
        five = datasheet_values(cls, fit.model.five.as_tuple())
        out: dict = {"confidence_level": level, "five": {}}
        for key, symbol in zip(DATASHEET_OUTPUT_KEYS[cls], ALLAN_TERMS, strict=True):
            low, high = bounds[f"{symbol}2"]
            per_si = DATASHEET_KEYS[cls][key][1]
            out["five"][key] = {
                "value": five[key],
                "low": math.sqrt(low) / per_si,
                "high": math.sqrt(high) / per_si,
            }
        out["gauss_markov"] = [
            {
                f"sigma_{size_unit}": sigma / size,
                "correlation_time_s": time,
                f"sigma_{size_unit}_interval": [
                    math.sqrt(v) / size for v in bounds[f"GM{i + 1}_sigma2"]
                ],
                "correlation_time_s_interval": list(bounds[f"GM{i + 1}_T"]),
            }
            for i, (sigma, time) in enumerate(fit.model.gauss_markov)
        ]
        out["sinusoids"] = [
            {
                f"amplitude_{size_unit}": amplitude / size,
                "frequency_hz": frequency,
                f"amplitude_{size_unit}_interval": [
                    math.sqrt(v) / size for v in bounds[f"S{j + 1}_amplitude2"]
                ],
                "frequency_hz_interval": list(bounds[f"S{j + 1}_f"]),
            }
            for j, (amplitude, frequency) in enumerate(fit.model.sinusoids)
        ]
        out["bandwidth_hz"] = fit.model.bandwidth or None
        if fit.model.bandwidth:
            out["bandwidth_hz_interval"] = list(bounds["bandwidth"])
        return out

    def preset_five(self) -> AllanCoefficients:
        """The five coefficients the preset holds (SI): the selected model's (or the
        five-term fit's), each one 0 whose Allan variance stays below :data:`NEGLIGIBLE`
        of the model's at every τ of the analysis."""
        a = self.analysis
        model = self.selected.model if self.selected is not None else None
        five = model.five if model is not None else a.fit
        parts = five.term_variances(a.taus)
        total = model.avar(a.taus) if model is not None else parts.sum(axis=1)
        share = parts / total[:, None]
        return AllanCoefficients(
            *(c if share[:, j].max() >= NEGLIGIBLE else 0.0 for j, c in enumerate(five.as_tuple()))
        )

    def preset_terms(self) -> list[str]:
        """The terms the preset holds, as :meth:`preset_toml` writes them: the five-term
        letters with a nonzero value, then GM1, ..., S1, ... of the selected model."""
        kept = [n for n, c in zip(ALLAN_TERMS, self.preset_five().as_tuple(), strict=True) if c]
        if self.selected is None:
            return kept
        return [*kept, *self.selected.model.term_names()[len(ALLAN_TERMS) :]]

    def preset_toml(self, source: dict) -> str:
        """The selected model (or the five-term fit) as a sensor preset, datasheet units."""
        a = self.analysis
        cls = SENSORS[self.sensor]
        model = self.selected.model if self.selected is not None else None
        five = self.preset_five()
        what = "selected terms" if model is not None else "five-term fit"
        lines = [
            f"# Sensor preset calibrated by gimbal-sim allan from {source['input']}",
            f"# (column {source['column']!r}, {source['units']}, {source['sample_rate_hz']} Hz, "
            f"{a.n_samples} samples, {what}; outliers: {self.outliers.indices.size}, "
            f"{self.outlier_action}). Simulate it at {a.fs:g} Hz.",
            f'description = "calibrated from {Path(source["input"]).name}, '
            f'column {source["column"]}"',
            "",
            f"[{self.sensor}]",
        ]
        values = datasheet_values(cls, five.as_tuple())
        for key in DATASHEET_OUTPUT_KEYS[cls]:
            lines.append(f"{key} = {values[key]:.6g}")
        if five.B > 0:
            low, high = flicker_band(five, (2.0 / a.fs, float(a.taus[-1])))
            lines.append(f"bias_instability_band_s = [{low:.6g}, {high:.6g}]")
        if model is not None and model.bandwidth > 0:
            lines.append(f"bandwidth_hz = {model.bandwidth:.6g}")
        lines.append(f"output_rate_hz = {source['sample_rate_hz']:.6g}")
        if model is not None:
            unit = TERM_SIZE_UNITS[cls][0]
            size = units.factor(unit)
            for sigma, time in model.gauss_markov:
                lines += ["", f"[[{self.sensor}.gauss_markov]]"]
                lines += [f"sigma_{unit} = {sigma / size:.6g}", f"correlation_time_s = {time:.6g}"]
            for amplitude, frequency in model.sinusoids:
                lines += ["", f"[[{self.sensor}.sinusoids]]"]
                lines += [f"amplitude_{unit} = {amplitude / size:.6g}"]
                lines += [f"frequency_hz = {frequency:.6g}"]
        return "\n".join(lines) + "\n"


def calibrate(
    samples: np.ndarray,
    fs: float,
    *,
    sensor: str = "gyro",
    terms: str = "auto",
    taus=None,
    tau_range: tuple[float, float] | None = None,
    confidence: float = 0.95,
    outliers: str = "keep",
    outlier_threshold: float = OUTLIER_THRESHOLD,
) -> Calibration:
    """Calibrate one channel of a static record (SI units) sampled at ``fs`` Hz.

    ``terms`` is ``"auto"`` (select the extra terms), ``"five"`` (the plain
    five-term fit only) or five-term letters (``"NBK"``: only those). The
    extended fit uses the points up to a tenth of the record (within
    ``tau_range``), where a preset must reproduce the record; beyond, the
    few-degree-of-freedom points would steer the slow terms.
    """
    require_choice("sensor", sensor, SENSORS)
    require_choice("outliers", outliers, OUTLIER_ACTIONS)
    y = np.asarray(samples, dtype=float)
    found = find_outliers(y, outlier_threshold)
    if outliers == "remove":
        y = replace_outliers(y, found)
    letters = "QNBKR" if terms in ("auto", "five") else terms
    analysis = analyse(
        y, fs, taus=taus, terms=letters, tau_range=tau_range, confidence=confidence
    )[0]
    longest = y.size / fs / CHECKED_FRACTION
    checked = analysis.taus <= longest * (1 + 1e-9)
    selected = None
    if terms == "auto":
        low, high = analysis.tau_range
        selected = fit_allan(
            analysis.taus,
            analysis.adev,
            fs=fs,
            n_samples=y.size,
            terms="auto",
            tau_range=(low, min(high, longest)),
            sinusoids=tone_seeds(y, fs),
        )
    reproduction = None
    if selected is not None:
        selected, reproduction = _reproduce(selected, analysis, checked)
    return Calibration(sensor, analysis, selected, found, outliers, checked, reproduction)


def _reproduce(
    selected: ModelFit, analysis: AllanAnalysis, checked: np.ndarray
) -> tuple[ModelFit, Reproduction]:
    """Refit the selected model bounded to the record, if the record admits it.

    The generalized least-squares fit weights each point by its statistical
    variance, so at the last octaves (a few degrees of freedom) it may leave
    the model 15–60 % off the record although a model as likely exists that
    is not. For each factor of :data:`REPRODUCTION_BOUNDS` in turn (loosest
    first, each started from the last one kept), the same terms are refitted
    with every checked point held within that factor (a penalty on the log
    ratio beyond it); a refit is admissible when its χ² exceeds the unbounded
    optimum's by at most the χ²₁ quantile at :data:`REPRODUCTION_LEVEL`: the
    record does not tell it from the unbounded fit (a profile-likelihood test
    of the model's value at the bounded τ). The tightest admissible refit is
    kept; no term is added or removed. With none, the unbounded fit stays.
    """
    threshold = float(chi2.ppf(REPRODUCTION_LEVEL, 1))
    taus, adev = analysis.taus[checked], analysis.adev[checked]
    ratio = selected.model.adev(taus) / adev
    if np.max(np.abs(np.log(ratio))) <= math.log(REPRODUCTION_BOUNDS[0]):
        return selected, Reproduction(None, 0.0, threshold)
    tried = []
    best, start, reference = None, selected.model, selected.chi2
    for bound in REPRODUCTION_BOUNDS:
        trial = fit_model(
            taus,
            adev,
            fs=analysis.fs,
            n_samples=analysis.n_samples,
            start=start,
            bandwidth=selected.model.bandwidth > 0,
            frequency_seeds=[f for _, f in selected.model.sinusoids],
            reproduce=bound,
        )
        # a bounded fit below the unbounded one means that one stopped short of its optimum
        reference = min(reference, trial.chi2)
        tried.append((bound, trial))
        within = np.max(np.abs(np.log(trial.model.adev(taus) / adev))) <= math.log(bound) + 1e-3
        if not within or trial.chi2 - reference > threshold:
            break
        best, start = (bound, trial), trial.model
    steps = tuple((bound, float(trial.chi2 - reference)) for bound, trial in tried)
    if best is not None:
        bound, trial = best
        gain = float(trial.chi2 - reference)
        return replace(trial, selection=selected.selection), Reproduction(
            bound, gain, threshold, steps
        )
    return selected, Reproduction(None, steps[-1][1], threshold, steps)
