"""Weighted nonlinear least squares of the extended model on the Allan variance points.

The unknowns are the squared sizes (Q², N², B², K², R², σ²ᵢ, Ω²ⱼ, ≥ 0), the
Gauss–Markov correlation times Tᵢ, the sinusoid frequencies fⱼ and, when
asked, the part's bandwidth. The objective is the generalized least-squares
distance

.. math::

    \\chi^2 = r^T \\Sigma^{-1} r, \\qquad r = \\hat\\sigma^2 - \\sigma^2_\\theta

with Σ the covariance of the Allan variance points. Σ is the exact five-term
covariance (:func:`gimbal_sim.allan.allan_covariance`) of the five-term start
fit, its correlation structure kept and each point's variance rescaled to the
current model, Σᵢⱼ = Σ⁵ᵢⱼ·(σ²_θ,ᵢ/σ²_5,ᵢ)(σ²_θ,ⱼ/σ²_5,ⱼ): the variance of an
Allan point scales with the square of its expected value (σ̂² ≈ σ²χ²_ν/ν),
while the correlation of neighbouring points depends mainly on their τ ratio
and on the noise type, which the five-term fit already describes. Weights are
taken from the model, not the data (data weights favour low points), and
refreshed a few times (iteratively reweighted). A model-error floor
(:data:`MODEL_ERROR`, relative, in variance) is added to every point's
variance: on a real part the model is an idealization, and without the floor
the short-τ points (relative errors of 0.2 % on a 10⁶-sample record) would
let a 1 % shape mismatch there pull the long-τ end by far more than 15 %. Why not GMWM: its wavelet
variance is the Haar (non-overlapping-scale) Allan variance itself, so it
would fit the same moments; this fit reuses the exact Allan-point covariance
the package already has, which GMWM replaces by a bootstrap or asymptotic one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import norm

from gimbal_sim.allan.covariance import allan_covariance
from gimbal_sim.allan.model import AllanCoefficients, term_shapes
from gimbal_sim.allan.terms import AllanModel

MODEL_ERROR = 0.10
"""Relative standard deviation (in variance) of the model error added to every point."""

EVALUATIONS = 60
"""Most Jacobian evaluations per least-squares pass (the objective is flat near its optimum)."""

PENALTY = 1e3
"""Weight of a log-ratio excess over the reproduction bound (see ``reproduce``)."""

REWEIGHTS = 3
"""Passes of (fit, refresh Σ from the fitted model)."""

BANDWIDTH_LIMITS = (0.02, 0.49)
"""Fitted bandwidth range, as fractions of the sample rate."""

FREQUENCY_SPAN = 0.1
"""A sinusoid frequency is fitted within ±this fraction of its spectral seed."""


@dataclass(frozen=True)
class ModelFit:
    """A fit of :class:`AllanModel` to Allan variance points.

    Attributes
    ----------
    model : AllanModel
    chi2 : float
        The generalized least-squares distance at the optimum.
    points : int
        Allan points fitted.
    parameters : int
        Free parameters (5 sizes, 2 per GM term and sinusoid, 1 for a bandwidth).
    names : tuple of str
        Each parameter's name (``"N2"`` = N², ``"GM1_T"``, ``"S1_f"``, ``"bandwidth"``).
    values : ndarray
        Each parameter's value (SI; squared sizes).
    covariance : ndarray
        Their covariance, (JᵀΣ⁻¹J)⁻¹ at the optimum (NaN where not identified).
    selection : tuple
        The :class:`~gimbal_sim.allan.select.SelectionStep` taken (``terms="auto"``).
    """

    model: AllanModel
    chi2: float
    points: int
    parameters: int
    names: tuple[str, ...]
    values: np.ndarray
    covariance: np.ndarray
    selection: tuple = ()

    def intervals(self, confidence: float) -> dict[str, tuple[float, float]]:
        """Wald interval of each parameter (SI) at level ``confidence``.

        Squared sizes: c ± z·√v clipped at 0 (their square roots are reported
        by the caller); correlation times, frequencies and the bandwidth were
        fitted as logarithms (or near-linear), so value·exp(±z·√v/value).
        """
        z = float(norm.ppf(0.5 + confidence / 2.0))
        out = {}
        for name, value, v in zip(self.names, self.values, np.diag(self.covariance), strict=True):
            spread = z * math.sqrt(v) if v >= 0 and math.isfinite(v) else math.inf
            if name.endswith("2"):
                out[name] = (max(value - spread, 0.0), value + spread)
            elif value > 0 and math.isfinite(spread):
                out[name] = (value * math.exp(-spread / value), value * math.exp(spread / value))
            else:
                out[name] = (0.0, math.inf)
        return out


def _unpack(x: np.ndarray, scales: np.ndarray, layout: tuple[int, int, bool], fs: float):
    """Parameter vector → AllanModel (sizes are x·scale; times, frequencies, bandwidth logs)."""
    gm, sines, bandwidth = layout
    values = x * scales
    five = AllanCoefficients(*np.sqrt(np.maximum(values[:5], 0.0)))
    at = 5
    terms = []
    for _ in range(gm):
        terms.append((math.sqrt(max(values[at], 0.0)), math.exp(x[at + 1])))
        at += 2
    tones = []
    for _ in range(sines):
        tones.append((math.sqrt(max(values[at], 0.0)), float(x[at + 1])))
        at += 2
    band = math.exp(x[at]) if bandwidth else 0.0
    return AllanModel(five, tuple(terms), tuple(tones), band, fs)


def _values(x: np.ndarray, scales: np.ndarray, layout: tuple[int, int, bool]) -> np.ndarray:
    """The SI parameter values of ``x`` (squared sizes, T, f, bandwidth)."""
    gm, _, bandwidth = layout
    out = x * scales
    for i in range(gm):
        out[6 + 2 * i] = math.exp(x[6 + 2 * i])
    if bandwidth:
        out[-1] = math.exp(x[-1])
    return out


def point_covariance(
    taus: np.ndarray, fs: float, n_samples: int, five: AllanCoefficients, model: np.ndarray
) -> np.ndarray:
    """Σ of the Allan variance points (module docstring) for the model values ``model``.

    The exact covariance of the five-term model ``five`` (its correlation
    structure), each point's variance rescaled from that model's value to
    ``model``, plus the model-error floor (:data:`MODEL_ERROR`).
    """
    five = five if any(five.as_tuple()) else AllanCoefficients(N=1.0)
    level = model / five.term_variances(taus).sum(axis=1)
    base = allan_covariance(taus, fs, n_samples, five)
    return base * np.outer(level, level) + np.diag((MODEL_ERROR * model) ** 2)


def parameter_names(layout: tuple[int, int, bool]) -> tuple[str, ...]:
    gm, sines, bandwidth = layout
    names = ["Q2", "N2", "B2", "K2", "R2"]
    for i in range(gm):
        names += [f"GM{i + 1}_sigma2", f"GM{i + 1}_T"]
    for j in range(sines):
        names += [f"S{j + 1}_amplitude2", f"S{j + 1}_f"]
    return tuple(names + (["bandwidth"] if bandwidth else []))


def _start_vector(
    taus: np.ndarray,
    measured: np.ndarray,
    fs: float,
    start: AllanModel,
    seeds: list[float],
    bandwidth: bool,
) -> tuple[np.ndarray, np.ndarray, list[float], list[float]]:
    """The start x of :func:`fit_model`, its scales and its bounds (low, high).

    Sizes are x·scale (squared, SI); correlation times and the bandwidth are
    logs (s, Hz); frequencies (Hz) stay within ±:data:`FREQUENCY_SPAN` of their
    ``seeds``. ``measured`` is the Allan variance at ``taus`` (s).
    """
    # each size is scaled by the largest value that keeps its term alone below the curve
    shapes = term_shapes(taus)
    ceiling = float(measured.max())
    x0, scales, low, high = [], [], [], []
    for j in range(5):
        scale = float(np.min(measured / shapes[:, j]))
        scales.append(scale)
        x0.append(start.five.as_tuple()[j] ** 2 / scale)
        low.append(0.0)
        high.append(np.inf)
    longest = float(taus[-1])
    for sigma, time in start.gauss_markov:
        scales += [ceiling, 1.0]
        x0 += [sigma**2 / ceiling, math.log(min(max(time, 2.0 / fs), longest))]
        low += [0.0, math.log(1.0 / fs)]
        high += [np.inf, math.log(longest)]
    for (amplitude, frequency), seed in zip(start.sinusoids, seeds, strict=True):
        scales += [ceiling, 1.0]
        top = min(seed * (1 + FREQUENCY_SPAN), 0.499 * fs)
        x0 += [amplitude**2 / ceiling, min(max(frequency, seed * (1 - FREQUENCY_SPAN)), top)]
        low += [0.0, seed * (1 - FREQUENCY_SPAN)]
        high += [np.inf, top]
    if bandwidth:
        scales.append(1.0)
        bounds = [math.log(fs * f) for f in BANDWIDTH_LIMITS]
        guess = start.bandwidth if start.bandwidth > 0 else 0.3 * fs
        x0.append(min(max(math.log(guess), bounds[0]), bounds[1]))
        low.append(bounds[0])
        high.append(bounds[1])
    return np.clip(np.array(x0, dtype=float), low, high), np.array(scales), low, high


def fit_model(
    taus: np.ndarray,
    adev: np.ndarray,
    *,
    fs: float,
    n_samples: int,
    start: AllanModel,
    bandwidth: bool = False,
    frequency_seeds: Sequence[float] | None = None,
    reproduce: float | None = None,
    covariance: np.ndarray | None = None,
) -> ModelFit:
    """Fit :class:`AllanModel` with ``start``'s terms (and a bandwidth if asked) to the points.

    Parameters
    ----------
    taus, adev : ndarray, shape (k,)
        The Allan deviation to fit (one channel), rate unit.
    fs, n_samples : float and int
        Sample rate (Hz) and record length.
    start : AllanModel
        Starting values; its numbers of GM terms and sinusoids are fitted.
    bandwidth : bool
        Also fit the part's low-pass bandwidth (started at ``start.bandwidth``,
        or 0.3·fs).
    frequency_seeds : sequence of float, optional
        The spectral peak each sinusoid's frequency stays near (default: the
        start's frequencies).
    reproduce : float, optional
        Hold every point within this factor of the measured deviation: a
        penalty (:data:`PENALTY` per unit of log ratio beyond log ``reproduce``)
        is added to the residuals. The returned ``chi2`` and covariance are those
        of the generalized least-squares part alone.
    covariance : ndarray, shape (k, k), optional
        Hold Σ at this matrix (one pass of :data:`REWEIGHTS` × :data:`EVALUATIONS`
        evaluations, no reweighting), so that the χ² of nested models fitted
        with it are distances under one covariance and can be compared.
    """
    taus = np.asarray(taus, dtype=float)
    measured = np.asarray(adev, dtype=float) ** 2
    layout = (len(start.gauss_markov), len(start.sinusoids), bool(bandwidth))
    seeds = list(frequency_seeds or [f for _, f in start.sinusoids])
    x, scales, low, high = _start_vector(taus, measured, fs, start, seeds, bandwidth)
    passes, evaluations = (
        (REWEIGHTS, EVALUATIONS) if covariance is None else (1, REWEIGHTS * EVALUATIONS)
    )
    for _ in range(passes):
        if covariance is None:
            model = _unpack(x, scales, layout, fs).avar(taus)
            factor = np.linalg.cholesky(point_covariance(taus, fs, n_samples, start.five, model))
        else:
            factor = np.linalg.cholesky(covariance)
        args = (taus, measured, factor, scales, layout, fs, reproduce)
        result = least_squares(
            _residuals,
            x,
            args=args,
            bounds=(low, high),
            x_scale="jac",
            method="trf",
            max_nfev=evaluations,
            xtol=1e-6,
            ftol=1e-6,
        )
        x = result.x
    values = _values(x, scales, layout)
    jac = result.jac[: taus.size]
    covariance = _parameter_covariance(jac, x, scales, layout)
    gls = _residuals(x, *args)[: taus.size]
    return ModelFit(
        _unpack(x, scales, layout, fs),
        float(gls @ gls),
        int(taus.size),
        len(x),
        parameter_names(layout),
        values,
        covariance,
    )


def _residuals(
    x: np.ndarray,
    taus: np.ndarray,
    measured: np.ndarray,
    factor: np.ndarray,
    scales: np.ndarray,
    layout: tuple[int, int, bool],
    fs: float,
    reproduce: float | None,
) -> np.ndarray:
    """The whitened residuals L⁻¹(σ̂² − σ²_θ) of :func:`fit_model` (Σ = L Lᵀ, ``factor``).

    With ``reproduce``, :data:`PENALTY` times each point's excess of
    |log(σ_θ/σ̂)| over log ``reproduce`` follows (0 within the bound).
    """
    model = _unpack(x, scales, layout, fs).avar(taus)
    out = np.linalg.solve(factor, measured - model)
    if reproduce is None:
        return out
    excess = np.abs(0.5 * np.log(np.maximum(model, 1e-300) / measured)) - math.log(reproduce)
    return np.r_[out, PENALTY * np.maximum(excess, 0.0)]


def _parameter_covariance(jac, x, scales, layout) -> np.ndarray:
    """(JᵀJ)⁻¹ of the whitened residuals, carried from x to the SI values."""
    # d value / d x: the scale for sizes and frequencies, value itself for log parameters
    values = _values(x, scales, layout)
    gm, _, bandwidth = layout
    chain = scales.copy()
    for i in range(gm):
        chain[6 + 2 * i] = values[6 + 2 * i]
    if bandwidth:
        chain[-1] = values[-1]
    information = jac.T @ jac
    try:
        inverse = np.linalg.pinv(information)
    except np.linalg.LinAlgError:
        return np.full((x.size, x.size), math.nan)
    return inverse * np.outer(chain, chain)
