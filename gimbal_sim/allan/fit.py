"""The weighted five-term fit of an Allan deviation, slope readings and a channel's analysis."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import nnls

from gimbal_sim.allan.deviation import allan_deviation, confidence_interval, mixed_dof
from gimbal_sim.allan.intervals import (
    COEFFICIENT_CONFIDENCE,
    AllanIntervals,
    coefficient_intervals,
    require_confidence,
)
from gimbal_sim.allan.model import (
    TERM_SLOPES,
    AllanCoefficients,
    tau_range_mask,
    term_mask,
    term_shapes,
)
from gimbal_sim.allan.nonlinear import ModelFit, fit_model
from gimbal_sim.allan.select import select_model
from gimbal_sim.allan.terms import AllanModel
from gimbal_sim.sensors.noise import FLICKER_FLOOR
from gimbal_sim.validation import SpecError, require_finite_array, require_range


def fit_allan(
    taus: np.ndarray,
    adev: np.ndarray,
    *,
    fs: float | None = None,
    n_samples: int | None = None,
    terms: str = "QNBKR",
    tau_range: tuple[float, float] | None = None,
    iterations: int = 20,
    gauss_markov: int = 0,
    sinusoids: Sequence[float] = (),
    bandwidth: bool = False,
) -> AllanCoefficients | ModelFit:
    """Fit the five-term model, or the extended one, to an Allan deviation.

    Five terms (``terms`` letters, no extension asked): weighted non-negative
    least squares, returning :class:`AllanCoefficients` (below). With
    ``terms="auto"``, or ``gauss_markov`` > 0, ``sinusoids`` or
    ``bandwidth``: the weighted nonlinear fit of :mod:`gimbal_sim.allan.nonlinear`
    started from the five-term fit, all five terms free, returning a
    :class:`~gimbal_sim.allan.nonlinear.ModelFit`. ``"auto"`` selects the
    number of GM terms, sinusoids (from the candidate frequencies
    ``sinusoids``, e.g. :func:`~gimbal_sim.allan.select.tone_seeds`) and
    whether to fit the bandwidth (:func:`~gimbal_sim.allan.select.select_model`);
    otherwise exactly ``gauss_markov`` GM terms (correlation times started
    spread over the τ range) and one sinusoid per frequency in ``sinusoids``
    are fitted. Both need ``fs`` and ``n_samples``.

    The five-term fit:

    The unknowns are the squared coefficients, in which σ²(τ) is linear:
    minimise Σ wᵢ (σ̂ᵢ² − Σⱼ Aᵢⱼ cⱼ)² subject to cⱼ ≥ 0, with Aᵢⱼ the
    term shapes (3/τ², 1/τ, 2 ln 2/π, τ/3, τ²/2) and weights wᵢ = edfᵢ/(2 σ²ᵢ)²,
    the inverse variance of σ̂² for a chi-squared estimate with edfᵢ degrees of
    freedom. σᵢ is the model (not the noisy measurement, which would favour low
    points), so the fit is iterated: the first pass uses σ̂ᵢ and equal edf;
    later ones the previous model and its :func:`mixed_dof`.

    Parameters
    ----------
    taus, adev : ndarray, shape (k,)
        As returned by :func:`allan_deviation` (one channel).
    fs, n_samples : float and int, optional
        Sample rate and record length; without them every point has the same
        edf (a relative least-squares fit).
    terms : str
        The terms to fit, e.g. ``"NBK"``; the others are held at 0.
    tau_range : (float, float), optional
        Only points with tau_min ≤ τ ≤ tau_max are fitted.
    iterations : int
        Maximum reweighting passes (stops earlier once the coefficients settle).
    gauss_markov, sinusoids, bandwidth
        The extension (above).
    """
    taus = np.asarray(taus, dtype=float)
    adev = np.asarray(adev, dtype=float)
    if taus.ndim != 1 or adev.shape != taus.shape:
        raise SpecError(f"taus {taus.shape} and adev {adev.shape} must be 1-D of equal length")
    require_finite_array("adev", adev)
    if terms == "auto" or gauss_markov or len(sinusoids) or bandwidth:
        return _fit_extended(
            taus, adev, fs, n_samples, terms, tau_range, gauss_markov, sinusoids, bandwidth
        )
    mask = term_mask(terms)
    use = tau_range_mask(taus, tau_range)
    if use.sum() < mask.sum():
        raise SpecError(
            f"{int(use.sum())} Allan points in tau_range = {tau_range!r} cannot fit "
            f"{int(mask.sum())} terms ({terms})"
        )
    if (fs is None) != (n_samples is None):
        raise SpecError("give fs and n_samples together (or neither)")
    t, measured = taus[use], adev[use] ** 2
    if np.all(measured == 0):
        return AllanCoefficients()
    return _fit_five(t, measured, mask, fs, n_samples, iterations)


def _fit_five(
    t: np.ndarray,
    measured: np.ndarray,
    mask: np.ndarray,
    fs: float | None,
    n_samples: int | None,
    iterations: int,
) -> AllanCoefficients:
    """The reweighted NNLS five-term fit of :func:`fit_allan` on the points ``t`` (s).

    ``measured`` holds the Allan variances (SI) at ``t``, ``mask`` the fitted
    terms; without ``fs`` every point has the same edf.
    """
    shapes = term_shapes(t)[:, mask]
    scale = np.linalg.norm(shapes, axis=0)
    model = measured
    edf = np.ones(t.size)
    squares = np.zeros(mask.sum())
    for _ in range(iterations):
        sigma = model * np.sqrt(2.0 / edf)
        solution, _ = nnls(shapes / scale / sigma[:, None], measured / sigma)
        new = solution / scale
        settled = np.allclose(new, squares, rtol=1e-9, atol=0)
        squares = new
        full = np.zeros(5)
        full[mask] = squares
        coefficients = AllanCoefficients(*np.sqrt(full))
        model = shapes @ squares
        if settled or not np.all(model > 0):
            break
        if fs is not None:
            edf = mixed_dof(t, fs, n_samples, coefficients)
    return coefficients


def _fit_extended(taus, adev, fs, n_samples, terms, tau_range, gauss_markov, sinusoids, bandwidth):
    """The extended fit of :func:`fit_allan`."""
    if fs is None or n_samples is None:
        raise SpecError(f"terms = {terms!r} with extra terms needs fs and n_samples")
    if terms not in ("auto", "QNBKR"):
        raise SpecError(
            f"terms = {terms!r}: with Gauss–Markov terms, sinusoids or a bandwidth all five "
            "terms are fitted; give terms='QNBKR' or 'auto'"
        )
    if int(gauss_markov) != gauss_markov or gauss_markov < 0:
        raise SpecError(f"gauss_markov = {gauss_markov!r} must be a whole number ≥ 0")
    for f in sinusoids:
        require_range("sinusoid frequency", f, 0.0, 0.5 * fs, low_open=True)
    use = tau_range_mask(taus, tau_range)
    t, a = taus[use], adev[use]
    five = fit_allan(t, a, fs=fs, n_samples=n_samples)
    start = AllanModel(five, fs=fs)
    if terms == "auto":
        fit, steps = select_model(
            t, a, fs=fs, n_samples=n_samples, start=start, tones=list(sinusoids)
        )
        return replace(fit, selection=tuple(steps))
    level = math.sqrt(float(np.max(a**2))) * 0.3
    times = np.geomspace(2.0 / fs, t[-1] / 4, int(gauss_markov) + 2)[1:-1]
    start = replace(
        start,
        gauss_markov=tuple((level, float(time)) for time in times),
        sinusoids=tuple((level, float(f)) for f in sinusoids),
    )
    return fit_model(t, a, fs=fs, n_samples=n_samples, start=start, bandwidth=bandwidth)


def slope_readings(
    taus: np.ndarray, adev: np.ndarray, tolerance: float = 0.15
) -> AllanCoefficients:
    """The classic readings off the curve, for comparison with :func:`fit_allan`.

    At the point whose local log-log slope is nearest each term's slope (when
    within ``tolerance``): Q = σ·τ/√3 (−1), N = σ·√τ (−½ line read at τ = 1 s),
    K = σ·√(3/τ) (+½ line read at τ = 3 s), R = σ·√2/τ (+1); B = min σ / 0.664
    when the minimum is inside the curve. NaN where no such point exists.
    These readings are biased where terms overlap; the fit is not.
    """
    taus = np.asarray(taus, dtype=float)
    adev = np.asarray(adev, dtype=float)
    if taus.size < 3:
        return AllanCoefficients(*([math.nan] * 5))
    slope = np.gradient(np.log(adev), np.log(taus))
    readings = []
    for target, read in zip(
        TERM_SLOPES,
        (
            lambda s, t: s * t / math.sqrt(3),
            lambda s, t: s * math.sqrt(t),
            None,
            lambda s, t: s * math.sqrt(3 / t),
            lambda s, t: s * math.sqrt(2) / t,
        ),
        strict=True,
    ):
        if read is None:
            low = int(np.argmin(adev))
            inside = 0 < low < taus.size - 1
            readings.append(adev[low] / math.sqrt(FLICKER_FLOOR) if inside else math.nan)
            continue
        best = int(np.argmin(np.abs(slope - target)))
        near = abs(slope[best] - target) <= tolerance
        readings.append(read(adev[best], taus[best]) if near else math.nan)
    return AllanCoefficients(*readings)


@dataclass(frozen=True)
class AllanAnalysis:
    """One channel's Allan analysis: the curve, its confidence band and the fit.

    Attributes
    ----------
    fs : float
        Sample rate of the record, Hz.
    n_samples : int
    taus, adev : ndarray
        Allan deviation (SI units of the rate).
    edf, low, high : ndarray
        Equivalent degrees of freedom (from the fitted mix of terms) and the
        ±1σ confidence interval of each point.
    fit : AllanCoefficients
        :func:`fit_allan` result.
    readings : AllanCoefficients
        :func:`slope_readings` result (over the fitted τ range).
    tau_range : (float, float)
        τ range used by the fit.
    intervals : AllanIntervals
        :func:`coefficient_intervals` of the fit.
    """

    fs: float
    n_samples: int
    taus: np.ndarray
    adev: np.ndarray
    edf: np.ndarray
    low: np.ndarray
    high: np.ndarray
    fit: AllanCoefficients
    readings: AllanCoefficients
    tau_range: tuple[float, float]
    intervals: AllanIntervals


def analyse(
    samples: np.ndarray,
    fs: float,
    *,
    taus=None,
    terms: str = "QNBKR",
    tau_range: tuple[float, float] | None = None,
    confidence: float = COEFFICIENT_CONFIDENCE,
) -> list[AllanAnalysis]:
    """Allan deviation, fit, slope readings, confidence band and coefficient intervals.

    One :class:`AllanAnalysis` per channel of ``samples``; the coefficient
    intervals are at level ``confidence`` (the band of the points is ±1σ).
    """
    require_confidence(confidence)
    y = np.asarray(samples, dtype=float)
    taus_used, adev = allan_deviation(y, fs, taus)
    adev = adev.reshape(taus_used.size, -1)
    n = y.shape[0]
    span = (float(taus_used[0]), float(taus_used[-1]))
    if tau_range is not None:
        span = (max(span[0], float(tau_range[0])), min(span[1], float(tau_range[1])))
    out = []
    for column in adev.T:
        fit = fit_allan(taus_used, column, fs=fs, n_samples=n, terms=terms, tau_range=span)
        edf = mixed_dof(taus_used, fs, n, fit)
        low, high = confidence_interval(column, edf)
        inside = (taus_used >= span[0]) & (taus_used <= span[1])
        readings = slope_readings(taus_used[inside], column[inside])
        intervals = coefficient_intervals(
            taus_used,
            column,
            fit,
            fs=fs,
            n_samples=n,
            terms=terms,
            tau_range=span,
            confidence=confidence,
        )
        out.append(
            AllanAnalysis(fs, n, taus_used, column, edf, low, high, fit, readings, span, intervals)
        )
    return out


def flicker_band(
    coefficients: AllanCoefficients, tau_limits: tuple[float, float]
) -> tuple[float, float]:
    """The τ band over which to generate the fitted bias instability again.

    From a decade below the crossing of the B floor with the N (or Q) line to a
    decade above its crossing with the K (or R) line, clipped to ``tau_limits``;
    the whole of ``tau_limits`` where B dominates nowhere.
    """
    q, n, b, k, r = coefficients.as_tuple()
    lo, hi = tau_limits
    if b <= 0:
        return (lo, hi)
    floor = FLICKER_FLOOR * b**2
    crossings_low = [n**2 / floor if n > 0 else 0.0, math.sqrt(3 * q**2 / floor) if q else 0.0]
    crossings_high = [3 * floor / k**2 if k > 0 else math.inf]
    crossings_high.append(math.sqrt(2 * floor) / r if r > 0 else math.inf)
    band = (max(lo, max(crossings_low) / 10), min(hi, min(crossings_high) * 10))
    return band if band[0] < band[1] else (lo, hi)
