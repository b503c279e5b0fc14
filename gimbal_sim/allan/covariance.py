"""The exact covariance of overlapping Allan variance points under the five-term model."""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
from scipy.special import xlogy

from gimbal_sim.allan.deviation import averaging_factors
from gimbal_sim.allan.model import AllanCoefficients
from gimbal_sim.validation import require_positive

COVARIANCE_BLOCKS = 32
"""Most lag nodes per piece of the covariance sums (relative error below 1e-3)."""

FLICKER_TAIL = 16
"""Flicker correlations are summed this many longer stencils beyond the overlap."""

_STENCIL = np.array([1.0, -2.0, 1.0])
_STENCIL_PAIRS = np.outer(_STENCIL, _STENCIL).ravel()
_CONTINUOUS = [1, 2, 3]
"""Indices of N, B and K: the terms whose phase has a continuous generalized covariance."""


def _generalized_covariance(t: np.ndarray) -> np.ndarray:
    """Generalized covariance of the phase per unit N², B², K² at lags ``t`` (s): (..., 3).

    −|t|/2 (white rate: the phase is a Brownian motion), t² ln|t|/(2π) (flicker
    rate) and |t|³/12 (random-walk rate); each gives its term of σ²(τ).
    """
    a = np.abs(t)
    return np.stack([-0.5 * a, xlogy(t * t, a) / (2 * math.pi), a**3 / 12.0], axis=-1)


def _stencil_covariance(lags: np.ndarray, m1: int, m2: int, period: float) -> np.ndarray:
    """Cov(d⁽ᵐ¹⁾ᵢ, d⁽ᵐ²⁾ᵢ₊ₖ) per unit N², B², K² at lags k (samples), shape (len(lags), 3)."""
    lags = np.asarray(lags, dtype=float)
    offsets = (m2 * np.arange(3)[None, :] - m1 * np.arange(3)[:, None]).ravel()
    t = (lags[:, None] + offsets[None, :]) * period
    out = np.einsum("lpt,p->lt", _generalized_covariance(t), _STENCIL_PAIRS)
    # white and random-walk rate: second differences over disjoint spans are
    # independent; zeroing them there also drops the rounding left by the cancellation
    apart = (lags <= -2 * m2) | (lags >= 2 * m1)
    out[apart, 0] = 0.0
    out[apart, 2] = 0.0
    return out


def _pair_count(lags: np.ndarray, count1: int, count2: int) -> np.ndarray:
    """Number of (i, j) with 0 ≤ i < count1, 0 ≤ j < count2 and j − i = lag."""
    lags = np.asarray(lags, dtype=float)
    return np.maximum(0.0, np.minimum(count1, count2 - lags) - np.maximum(0.0, -lags))


def _lag_nodes(m1: int, m2: int, count1: int, count2: int, flicker: bool):
    """Nodes and weights that sum a smooth function of the lag over every pair of differences.

    The lag axis is cut where the summand has a kink (stencils meeting, the
    pair count bending); a piece of L lags is summed exactly when
    L ≤ :data:`COVARIANCE_BLOCKS`, else in that many blocks of whole lags, each
    by its midpoint value times its length. Returns nodes (lags) and
    weights (block length × pair count).
    """
    first, stop = 1 - 2 * m2, 2 * m1
    cuts = {first, stop, 0, count2 - count1, 1 - count1, count2}
    cuts |= {m1 * p - m2 * q for p in range(3) for q in range(3)}
    if flicker:
        reach = [m2 * 2**e for e in range(int(math.log2(FLICKER_TAIL)) + 1)]
        cuts |= {first - r for r in reach} | {stop + r for r in reach}
        first, stop = first - FLICKER_TAIL * m2, stop + FLICKER_TAIL * m2
    first, stop = max(first, 1 - count1), min(stop, count2)
    edges = np.unique([c for c in cuts if first < c < stop] + [first, stop])
    nodes, weights = [], []
    for start, end in itertools.pairwise(edges):
        blocks = min(int(end - start), COVARIANCE_BLOCKS)
        bounds = np.unique(np.round(np.linspace(start, end, blocks + 1)).astype(np.int64))
        middle = (bounds[:-1] + bounds[1:] - 1) / 2.0
        nodes.append(middle)
        weights.append(np.diff(bounds) * _pair_count(middle, count1, count2))
    return np.concatenate(nodes), np.concatenate(weights)


def covariance_components(m: np.ndarray, n_samples: int, fs: float, flicker: bool) -> np.ndarray:
    """C, shape (5, 5, k, k): Cov(σ̂²ᵢ, σ̂²ⱼ) = Σₜᵤ cₜ cᵤ Cₜᵤᵢⱼ with c = (Q², N², B², K², R²).

    See :func:`allan_covariance` for the model; ``flicker`` False skips the
    flicker tails (B = 0). C depends on the averaging factors and the record
    only, not on the coefficients, so it is kept (read-only) for the next
    call: a calibration asks for it once per fit of the selection and once
    for the intervals, always with the same points.
    """
    key = tuple(int(v) for v in np.asarray(m, dtype=np.int64))
    return _components(key, int(n_samples), float(fs), bool(flicker))


@functools.lru_cache(maxsize=32)
def _components(m: tuple[int, ...], n_samples: int, fs: float, flicker: bool) -> np.ndarray:
    """:func:`covariance_components` for averaging factors given as a tuple (cached)."""
    period = 1.0 / fs
    m = np.asarray(m, dtype=np.int64)
    counts = n_samples + 1 - 2 * m
    out = np.zeros((5, 5, m.size, m.size))
    for i in range(m.size):
        for j in range(i, m.size):
            m1, m2, count1, count2 = int(m[i]), int(m[j]), int(counts[i]), int(counts[j])
            nodes, weights = _lag_nodes(m1, m2, count1, count2, flicker)
            r = _stencil_covariance(nodes, m1, m2, period)
            block = np.zeros((5, 5))
            block[np.ix_(_CONTINUOUS, _CONTINUOUS)] = 2 * np.einsum("l,lt,lu->tu", weights, r, r)
            # the ramp's second differences are the constant R·τ², which adds 4μ₁μ₂·r
            ramp = (m1 * period) ** 2 * (m2 * period) ** 2
            block[_CONTINUOUS, 4] += 2 * ramp * (weights @ r)
            # quantization is white phase: correlated only where two stencil points coincide
            coincide: dict[int, float] = {}
            for p in range(3):
                for q in range(3):
                    lag = m1 * p - m2 * q
                    coincide[lag] = coincide.get(lag, 0.0) + _STENCIL[p] * _STENCIL[q]
            lags = np.array(list(coincide), dtype=float)
            r_q = np.array(list(coincide.values()))
            pairs = _pair_count(lags, count1, count2) * r_q
            block[0, _CONTINUOUS] += 2 * pairs @ _stencil_covariance(lags, m1, m2, period)
            block[0, 0] += 2 * pairs @ r_q
            block[0, 4] += 2 * ramp * pairs.sum()
            # the cross terms were put above the diagonal: mirror them
            block = np.triu(block) + np.triu(block, 1).T
            block /= 4 * (m1 * period) ** 2 * (m2 * period) ** 2 * count1 * count2
            out[:, :, i, j] = out[:, :, j, i] = block
    out.flags.writeable = False
    return out


def allan_covariance(
    taus: np.ndarray, fs: float, n_samples: int, coefficients: AllanCoefficients
) -> np.ndarray:
    """Covariance matrix of the overlapping Allan variance estimates σ̂²(τᵢ), shape (k, k).

    Exact for Gaussian noise that follows the five-term model (an ideal 1/f
    flicker rate, a deterministic ramp). With the second differences
    dᵢ = x_{i+2m} − 2x_{i+m} + x_i of the phase (M = n + 1 − 2m of them) and
    σ̂² = Σ dᵢ²/(2τ²M),

    .. math::

        \\operatorname{Cov}(\\hat\\sigma^2_1, \\hat\\sigma^2_2) =
            \\frac{\\sum_{i,j} 2 r(j - i)^2 + 4\\mu_1\\mu_2\\, r(j - i)}
                 {4\\tau_1^2\\tau_2^2 M_1 M_2},

    r(k) = Cov(d⁽¹⁾ᵢ, d⁽²⁾ᵢ₊ₖ) from the generalized covariance of the phase
    (Q² at zero lag for quantization, −N²|t|/2, B² t² ln|t|/(2π), K²|t|³/12)
    and μ = R·τ² the ramp's mean second difference. Neighbouring octave points
    correlate by about 0.5 (white rate) to 0.9 (random-walk rate). The double
    sum runs over the lag k with the number of pairs at each lag
    (:func:`_lag_nodes`); flicker correlations, which never vanish, are summed
    out to :data:`FLICKER_TAIL` stencils (the rest is below 1e-4).

    Parameters
    ----------
    taus : ndarray, shape (k,)
        Averaging times, s (whole multiples of 1/fs).
    fs : float
        Sample rate, Hz.
    n_samples : int
        Record length (rate samples).
    coefficients : AllanCoefficients
        The noise model (SI).

    Returns
    -------
    ndarray, shape (k, k)
        In (SI rate unit)⁴.
    """
    require_positive("fs", fs)
    m = averaging_factors(n_samples, fs, np.asarray(taus, dtype=float))
    squares = np.square(coefficients.as_tuple())
    components = covariance_components(m, n_samples, fs, coefficients.B > 0)
    return np.einsum("t,u,tuij->ij", squares, squares, components)
