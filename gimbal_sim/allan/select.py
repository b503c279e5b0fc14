"""Model selection: how many Gauss–Markov terms and sinusoids a record supports, and whether
the part's low-pass shows.

Forward selection by a likelihood-ratio test on the fit residual. Start from
the five terms (:func:`gimbal_sim.allan.nonlinear.fit_model` started at the
NNLS fit); at each step try every candidate, one more Gauss–Markov term (its
correlation time started at several values over the τ range), the next
spectral peak as a sinusoid (:func:`tone_seeds`), the bandwidth, and keep
the one whose χ² drop Δχ² is least likely under "the term is absent"
(smallest p-value of χ² with its added parameters: 2 for a GM term or a
sinusoid, 1 for the bandwidth), if that p-value is below ``significance``.
Under the Allan-point covariance χ² is the −2 log likelihood of the Gaussian
approximation of the points, so a term the record cannot distinguish from
the rest (Δχ² within its own noise) is never added. Within a step the null
and every candidate are measured under one Σ, the null fit's (full,
correlated, with the model-error floor): Δχ² of nested models under one
covariance is a likelihood ratio, while each fit's own reweighted Σ would
favour models that overshoot and moved Δχ² on the shared records by up to 4
(ADIS gyro x, GM term: 2.3 instead of 6.4; negative at a lower floor). A
kept candidate is then refitted with its own weights.
The 10 % floor (:data:`~gimbal_sim.allan.nonlinear.MODEL_ERROR`) leaves χ²
below its degrees of freedom on every shared record's axis (0.7–9.1 on 9–11):
it is conservative; at the floor where χ² equals them (its moment estimate,
1–8 %) no refused term reached p < 0.01 (the smallest, 0.02–0.03: a GM term
on ADIS gyro x, gyro y and accel x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.signal import find_peaks, welch
from scipy.stats import chi2

from gimbal_sim.allan.nonlinear import ModelFit, fit_model, point_covariance
from gimbal_sim.allan.terms import AllanModel

SIGNIFICANCE = 0.01
"""Level of the likelihood-ratio test that admits a term."""

MOST_GAUSS_MARKOV = 3
MOST_SINUSOIDS = 3

TONE_PROMINENCE = 5.0
"""A spectral peak is a tone seed when it stands this many times above the local median PSD."""

WELCH_SEGMENT = 4096

GM_SEEDS = 5
"""Correlation times tried for a new Gauss–Markov term, spread in log over the τ range."""


def tone_seeds(samples: np.ndarray, fs: float, most: int = MOST_SINUSOIDS) -> list[float]:
    """Frequencies (Hz) of the strongest narrow peaks of the record's Welch spectrum.

    A peak counts when its PSD is at least :data:`TONE_PROMINENCE` times the
    running median over ±1/8 of a decade around it (the broadband noise there);
    the strongest ``most`` are returned, strongest first. Peaks below 10
    frequency bins are skipped: there the Welch estimate is too coarse.
    """
    y = np.asarray(samples, dtype=float)
    segment = min(WELCH_SEGMENT, y.size)
    freqs, psd = welch(y - y.mean(), fs=fs, nperseg=segment)
    background = np.empty_like(psd)
    for i, f in enumerate(freqs):
        near = (freqs >= f * 10 ** (-1 / 8)) & (freqs <= f * 10 ** (1 / 8))
        background[i] = np.median(psd[near]) if f > 0 else psd[i]
    ratio = psd / np.maximum(background, 1e-300)
    peaks, _ = find_peaks(ratio, height=TONE_PROMINENCE, distance=5)
    peaks = peaks[peaks >= 10]
    strongest = peaks[np.argsort(ratio[peaks])[::-1]][:most]
    return [float(freqs[i]) for i in strongest]


@dataclass(frozen=True)
class SelectionStep:
    """One step of the forward selection: the candidate kept (or none) and the test."""

    term: str
    delta_chi2: float
    threshold: float
    kept: bool

    def as_dict(self) -> dict:
        return {
            "term": self.term,
            "delta_chi2": self.delta_chi2,
            "threshold": self.threshold,
            "kept": self.kept,
        }


def _candidates(fit: ModelFit, bandwidth: bool, tones: list[float], taus: np.ndarray, fs: float):
    """(name, start model, fit the bandwidth?, added parameters) of each one-term extension."""
    model = fit.model
    out = []
    if len(model.gauss_markov) < MOST_GAUSS_MARKOV:
        times = np.geomspace(2.0 / fs, taus[-1] / 4, GM_SEEDS)
        size = math.sqrt(float(model.avar(taus).max())) * 0.3
        for time in times:
            extra = (*model.gauss_markov, (size, float(time)))
            out.append((f"GM{len(extra)}", replace(model, gauss_markov=extra), bandwidth, 2))
    used = len(model.sinusoids)
    if used < len(tones):
        tone = tones[used]
        size = math.sqrt(float(model.avar(np.array([0.37 / tone])).max()))
        extra = (*model.sinusoids, (size, tone))
        out.append((f"S{len(extra)}", replace(model, sinusoids=extra), bandwidth, 2))
    if not bandwidth:
        out.append(("bandwidth", model, True, 1))
    return out


def select_model(
    taus: np.ndarray,
    adev: np.ndarray,
    *,
    fs: float,
    n_samples: int,
    start: AllanModel,
    tones: list[float],
    significance: float = SIGNIFICANCE,
) -> tuple[ModelFit, list[SelectionStep]]:
    """Forward selection (module docstring) from the five-term ``start``.

    Returns the selected fit and the steps taken: one per term kept and a last
    one naming the best candidate refused (or none when nothing is left to try).
    """
    fit = fit_model(taus, adev, fs=fs, n_samples=n_samples, start=start)
    bandwidth = False
    steps: list[SelectionStep] = []
    while True:
        # the null and every candidate are measured under one Σ, the null's: each fit's own
        # reweighted Σ would favour a model that overshoots (its points weigh less), and Δχ²
        # between distances under two covariances is no likelihood ratio
        covariance = point_covariance(taus, fs, n_samples, fit.model.five, fit.model.avar(taus))
        whitened = np.linalg.solve(np.linalg.cholesky(covariance), adev**2 - fit.model.avar(taus))
        null = float(whitened @ whitened)
        best = None
        for name, model, with_band, added in _candidates(fit, bandwidth, tones, taus, fs):
            seeds = [f for _, f in model.sinusoids]
            trial = fit_model(
                taus,
                adev,
                fs=fs,
                n_samples=n_samples,
                start=model,
                bandwidth=with_band,
                frequency_seeds=seeds,
                covariance=covariance,
            )
            gain = null - trial.chi2
            p_value = float(chi2.sf(gain, added))
            if best is None or p_value < best[0]:
                best = (p_value, name, gain, trial, with_band, added)
        if best is None:
            return fit, steps
        _, name, gain, trial, with_band, added = best
        threshold = float(chi2.ppf(1.0 - significance, added))
        kept = gain > threshold
        steps.append(SelectionStep(name, float(gain), threshold, kept))
        if not kept:
            return fit, steps
        seeds = [f for _, f in trial.model.sinusoids]
        fit = fit_model(
            taus,
            adev,
            fs=fs,
            n_samples=n_samples,
            start=trial.model,
            bandwidth=with_band,
            frequency_seeds=seeds,
        )
        bandwidth = with_band
