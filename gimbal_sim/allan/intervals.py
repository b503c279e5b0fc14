"""Confidence intervals of the fitted Allan coefficients.

Each fitted coefficient gets a confidence interval (:func:`coefficient_intervals`)
from the fit's own uncertainty: the exact covariance of the Allan variance
points under the fitted model (:mod:`gimbal_sim.allan.covariance`; neighbouring
overlapping points are strongly correlated) carried through the fit.

Method. The fit's estimate of the squared coefficients c is, to first
order at the optimum, linear in the Allan variance points: ĉ = H σ̂², H the
weighted least-squares solution with the fit's final weights on the terms
it left positive (the weights' own dependence on the data drops out at
first order). Its variance is vⱼ = hⱼ Σ hⱼᵀ with Σ the full covariance of
the points (:func:`~gimbal_sim.allan.allan_covariance`), so the strong correlation of
neighbouring overlapping points is carried exactly, neither ignored nor
bounded. Σ is quadratic in c, so vⱼ(θ), the variance with term j at θ and
the others at their fitted values, is a 5 × 5 quadratic form. Then, for
each term j:

* if the fit left it positive and it is significant, ĉⱼ > z·√vⱼ(0) with z
  the two-sided normal quantile of the confidence level (θ = 0 is rejected),
  its estimate is mostly a positive sum of its own χ²-distributed points:
  ĉⱼ ≈ θ·χ²(ν)/ν with ν(θ) = 2θ²/vⱼ(θ) (Satterthwaite). The interval is every
  θ the estimate does not reject: ν(θ)ĉⱼ/θ inside the central
  confidence level of χ²(ν(θ)) (test inversion). Taking ν at θ rather than at
  ĉⱼ matters where the term is weak: an overestimated rate random walk
  would otherwise claim the degrees of freedom it would have were it that
  large, and its interval would exclude the truth too often.
* otherwise (held at 0 by the non-negativity, or not significant: the
  estimate is then mostly a difference of other terms' points, nearly
  normal and of either sign) a one-sided upper limit: the θ at which
  P(ĉⱼ ≤ max(ĉⱼ_obs, 0) | θ) = 1 − level, the estimate modelled as
  its own noise θ·χ²(νₒ)/νₒ (νₒ = 2θ²/its share of vⱼ) plus a normal rest
  of the remaining variance. For a clamped term ĉⱼ_obs is its estimate
  with the term set free (negative, as a rule); clipping at 0 only widens
  the interval. Without own noise (the ramp) this is the normal limit
  θ − z₁·√vⱼ(θ) = ĉⱼ, z₁ = Φ⁻¹(level).

The intervals on c map to the coefficients by the square root. On 420
simulated records of a preset in which each term dominates somewhere
(4.6 h at 10 Hz) they covered the injected coefficients in 62–69 % of the
records at the 68.3 % level and in 93–95 % at 95 %; with the points taken
as independent (Σ diagonal) the rate-ramp intervals covered 38 % and 75 %.

Assumptions: Gaussian noise that follows the fitted five-term model over
the fitted τ range (ideal flicker, a deterministic ramp); the other terms
known at their fitted values (a plug-in, no profiling); first-order
linearization of the fit; the Satterthwaite χ² shape (or the normal one for
an upper limit). The intervals hold only the statistical error: where the
record departs from the model (a flicker floor that bends inside the
fitted range, a low-pass at the short end) the fit has a bias the
intervals do not contain. With more than :data:`INTERVAL_POINTS` fitted
points (a dense τ grid) H and Σ use a subset spread evenly in log τ,
whose neighbours are so correlated that the rest add little.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq
from scipy.stats import chi2, norm

from gimbal_sim.allan.covariance import covariance_components
from gimbal_sim.allan.deviation import mixed_dof
from gimbal_sim.allan.model import AllanCoefficients, tau_range_mask, term_mask, term_shapes
from gimbal_sim.validation import SpecError, require_positive

COEFFICIENT_CONFIDENCE = 0.95
"""Default confidence level of the coefficient intervals."""


INTERVAL_POINTS = 64
"""Most Allan points carried into :func:`coefficient_intervals` (denser grids are thinned)."""


TWO_SIDED, UPPER_LIMIT, NOT_FITTED = INTERVAL_KINDS = ("two-sided", "upper limit", "not fitted")
"""The kinds of coefficient interval (see :class:`AllanIntervals`)."""


@dataclass(frozen=True)
class AllanIntervals:
    """Confidence intervals of the five coefficients (SI), from :func:`coefficient_intervals`.

    Attributes
    ----------
    confidence : float
        Confidence level of every interval (one-sided for an upper limit).
    low, high : AllanCoefficients
        Interval ends; ``high`` is inf where the record sets no upper limit.
    kinds : tuple of str
        Per term: "two-sided", "upper limit" (low = 0) or "not fitted" (held
        at 0: low = high = 0).
    dof : tuple of float
        Per term, the equivalent degrees of freedom of the squared
        coefficient's estimate (two-sided terms; NaN otherwise).
    """

    confidence: float
    low: AllanCoefficients
    high: AllanCoefficients
    kinds: tuple[str, str, str, str, str]
    dof: tuple[float, float, float, float, float]

    def contains(self, coefficients) -> tuple[bool, bool, bool, bool, bool]:
        """Whether each of (Q, N, B, K, R) (SI, tuple or AllanCoefficients) is inside."""
        values = (
            coefficients.as_tuple()
            if isinstance(coefficients, AllanCoefficients)
            else tuple(coefficients)
        )
        ends = zip(self.low.as_tuple(), values, self.high.as_tuple(), strict=True)
        return tuple(bool(low <= v <= high) for low, v, high in ends)


def require_confidence(confidence: float) -> None:
    """Raise a :class:`~gimbal_sim.validation.SpecError` unless 0 < ``confidence`` < 1.

    NaN is refused too (it fails both comparisons).
    """
    if not 0.0 < confidence < 1.0:
        raise SpecError(f"confidence = {confidence!r} is outside the allowed range (0, 1)")


def _thinned(taus: np.ndarray) -> np.ndarray:
    """Indices of at most :data:`INTERVAL_POINTS` points spread evenly in log τ."""
    if taus.size <= INTERVAL_POINTS:
        return np.arange(taus.size)
    wanted = np.geomspace(taus[0], taus[-1], INTERVAL_POINTS)
    return np.unique(np.searchsorted(taus, wanted).clip(0, taus.size - 1))


def _estimator_row(shapes: np.ndarray, sigma: np.ndarray, column: int) -> np.ndarray:
    """h with ĉ_column = h·σ̂²: the weighted least-squares solution on ``shapes``' columns."""
    design = shapes / sigma[:, None]
    scale = np.linalg.norm(design, axis=0)
    return np.linalg.pinv(design / scale)[column] / scale[column] / sigma


def _two_sided(estimate: float, variance, confidence: float) -> tuple[float, float]:
    """The θ for which ν(θ)·ĉ/θ lies in the central ``confidence`` of χ²(ν(θ)), ν = 2θ²/v(θ)."""
    tail = (1.0 - confidence) / 2.0

    def excess(log_value: float, target: float) -> float:
        value = math.exp(log_value)
        spread = variance(value)
        if spread <= 0:  # no noise left at this value: the estimate would be exact
            return float(estimate >= value) - target
        dof = 2.0 * value**2 / spread
        return float(chi2.cdf(dof * estimate / value, dof)) - target

    centre = math.log(estimate)
    span = (centre - 30.0, centre + 30.0)
    ends = []
    for target, beyond in ((1.0 - tail, 0.0), (tail, math.inf)):
        if excess(span[0], target) * excess(span[1], target) > 0:
            ends.append(beyond)
        else:
            ends.append(math.exp(brentq(excess, *span, args=(target,), xtol=1e-10)))
    return ends[0], ends[1]


_HERMITE_NODES, _HERMITE_WEIGHTS = np.polynomial.hermite_e.hermegauss(48)
_HERMITE_WEIGHTS = _HERMITE_WEIGHTS / math.sqrt(2 * math.pi)
"""Gauss–Hermite rule for the mean over a standard normal variable."""


def _upper_limit(estimate: float, variance, own: float, confidence: float) -> float:
    """The θ at which P(ĉ ≤ max(ĉ_obs, 0) | θ) = 1 − ``confidence``.

    The estimate under θ is modelled as θ·χ²(ν)/ν + Z: the term's own noise,
    relative variance ``own`` = 2/ν (Satterthwaite), plus the rest, normal of
    variance v(θ) − own·θ². Without own noise (the ramp) this is the normal
    limit θ − z·√v(θ) = ĉ; with it the limit stays finite where the own noise
    alone would make a normal one unbounded.
    """
    floor = max(estimate, 0.0)
    target = 1.0 - confidence

    def excess(value: float) -> float:
        rest = math.sqrt(max(variance(value) - own * value**2, 0.0))
        if own <= 0 or value <= 0:
            below = (
                float(norm.cdf(floor - value, scale=rest)) if rest > 0 else float(floor >= value)
            )
        else:
            dof = 2.0 / own
            spread = np.maximum(floor - rest * _HERMITE_NODES, 0.0)
            below = float(_HERMITE_WEIGHTS @ chi2.cdf(dof * spread / value, dof))
        return below - target

    if excess(0.0) <= 0:  # a level below 50 %: even θ = 0 is rejected
        return 0.0
    top = max(floor + math.sqrt(max(variance(floor), 0.0)), math.ulp(1.0) * floor, 1e-300)
    for _ in range(200):
        if excess(top) <= 0:
            return brentq(excess, 0.0, top, xtol=1e-300, rtol=1e-12)
        top *= 2.0
    return math.inf


def coefficient_intervals(
    taus: np.ndarray,
    adev: np.ndarray,
    fit: AllanCoefficients,
    *,
    fs: float,
    n_samples: int,
    terms: str = "QNBKR",
    tau_range: tuple[float, float] | None = None,
    confidence: float = COEFFICIENT_CONFIDENCE,
) -> AllanIntervals:
    """Confidence intervals of the coefficients fitted by :func:`fit_allan`.

    The fit's estimate of the squared coefficients, linear in the Allan variance
    points to first order, carries their exact covariance; a significant fitted
    term gets a two-sided χ² interval (test inversion), any other fitted term a
    one-sided upper limit, a term not fitted 0. The method, its coverage on
    simulated records and its assumptions are in :mod:`gimbal_sim.allan.intervals`.

    Parameters
    ----------
    taus, adev : ndarray, shape (k,)
        The Allan deviation that was fitted (one channel): τ in s, the rate's SI unit.
    fit : AllanCoefficients
        :func:`fit_allan`'s result on it, with the same ``terms`` and ``tau_range``.
    fs, n_samples : float and int
        Sample rate (Hz) and record length.
    terms, tau_range
        As given to :func:`fit_allan`.
    confidence : float
        Level of the intervals, 0 < confidence < 1.

    Returns
    -------
    AllanIntervals
    """
    require_confidence(confidence)
    require_positive("fs", fs)
    taus = np.asarray(taus, dtype=float)
    adev = np.asarray(adev, dtype=float)
    if taus.ndim != 1 or adev.shape != taus.shape:
        raise SpecError(f"taus {taus.shape} and adev {adev.shape} must be 1-D of equal length")
    mask = term_mask(terms)
    use = tau_range_mask(taus, tau_range)
    keep = _thinned(taus[use])
    t, measured = taus[use][keep], adev[use][keep] ** 2
    low, high, kinds, dof = _term_intervals(t, measured, fit, mask, fs, n_samples, confidence)
    return AllanIntervals(
        float(confidence),
        AllanCoefficients(*np.sqrt(low)),
        AllanCoefficients(*np.sqrt(high)),
        tuple(kinds),
        tuple(float(d) for d in dof),
    )


def _term_intervals(
    t: np.ndarray,
    measured: np.ndarray,
    fit: AllanCoefficients,
    mask: np.ndarray,
    fs: float,
    n_samples: int,
    confidence: float,
) -> tuple[np.ndarray, np.ndarray, list[str], np.ndarray]:
    """Each term's interval on its squared coefficient (module docstring).

    ``t`` (s) and ``measured`` (Allan variances) are the fitted points, thinned;
    ``mask`` the fitted terms. Returns the low and high ends (squared, SI), the
    kinds and the two-sided terms' degrees of freedom (NaN for the others).
    """
    squares = np.square(fit.as_tuple())
    low, high = np.zeros(5), np.zeros(5)
    kinds = [UPPER_LIMIT if on else NOT_FITTED for on in mask]
    dof = np.full(5, math.nan)
    if not np.any(squares > 0):
        return low, high, kinds, dof
    shapes = term_shapes(t)
    sigma = (shapes @ squares) * np.sqrt(2.0 / mixed_dof(t, fs, n_samples, fit))
    m = np.round(t * fs).astype(np.int64)
    components = covariance_components(m, n_samples, fs, fit.B > 0)
    free = mask & (squares > 0)
    z = float(norm.ppf(1.0 - (1.0 - confidence) / 2.0))
    for j in np.flatnonzero(mask):
        columns = free.copy()
        columns[j] = True
        h = _estimator_row(shapes[:, columns], sigma, int(np.sum(columns[:j])))
        spread = np.einsum("i,tuij,j->tu", h, components, h)

        def variance(value: float, j: int = j, spread: np.ndarray = spread) -> float:
            c = squares.copy()
            c[j] = value
            return float(c @ spread @ c)

        estimate = squares[j] if free[j] else float(h @ measured)
        if free[j] and estimate > z * math.sqrt(variance(0.0)):
            kinds[j] = TWO_SIDED
            dof[j] = 2.0 * estimate**2 / variance(estimate)
            low[j], high[j] = _two_sided(estimate, variance, confidence)
        else:
            high[j] = _upper_limit(estimate, variance, spread[j, j], confidence)
    return low, high, kinds, dof
