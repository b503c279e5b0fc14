"""Overlapping Allan deviation of rate records, its degrees of freedom and confidence intervals.

The overlapping Allan variance of n rate samples y_k at rate f, at τ = m/f, is
(NIST SP 1065 eq. 11), with the phase x_j = ∑_{k<j} y_k / f (x_0 = 0, N = n + 1
points),

.. math::

    \\sigma^2(\\tau) = \\frac{1}{2\\tau^2 (N - 2m)}
        \\sum_{i=0}^{N-2m-1} (x_{i+2m} - 2x_{i+m} + x_i)^2 .
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import chi2

from gimbal_sim.allan.model import NOISE_ALPHA, AllanCoefficients
from gimbal_sim.validation import SpecError, require_choice, require_finite_array, require_positive

ONE_SIGMA = math.erf(1.0 / math.sqrt(2.0))
"""Confidence level of a ±1σ interval, 0.6827."""


TAU_SPACINGS = ("octave", "decade", "all")

ADEV_CHUNK = 4096
"""Second differences computed per pass of :func:`allan_deviation` (two such buffers fit in
a core's L2 cache; larger, power-of-two-strided windows were measured up to 10× slower)."""


def averaging_factors(n: int, fs: float, taus=None) -> np.ndarray:
    """The averaging factors m (τ = m/f) for a record of ``n`` samples.

    ``taus`` is ``None`` or ``"octave"`` (m = 1, 2, 4, ...), ``"decade"``
    (1, 2, 4, 10, 20, 40, ...), ``"all"`` (every m) or an array of seconds,
    each rounded to the nearest whole m. Valid m leave at least two second
    differences: 1 ≤ m ≤ (n − 1)/2 (as allantools). An explicit τ outside that,
    or two τ rounding to one m, is an error; the keyword spacings stop at the
    largest valid m.
    """
    require_positive("fs", fs)
    largest = (n - 1) // 2
    if largest < 1:
        raise SpecError(f"a record of {n} samples is too short: at least 3 are needed")
    if taus is None or isinstance(taus, str):
        spacing = "octave" if taus is None else taus
        require_choice("taus", spacing, TAU_SPACINGS)
        if spacing == "all":
            return np.arange(1, largest + 1)
        if spacing == "octave":
            return 2 ** np.arange(int(math.log2(largest)) + 1)
        decades = 10 ** np.arange(int(math.log10(largest)) + 1)
        m = (decades[:, None] * np.array([1, 2, 4])).ravel()
        return m[m <= largest]
    wanted = np.atleast_1d(np.asarray(taus, dtype=float))
    require_finite_array("taus", wanted)
    m = np.round(wanted * fs).astype(np.int64)
    bad = (m < 1) | (m > largest)
    if np.any(bad):
        tau = float(wanted[np.argmax(bad)])
        raise SpecError(
            f"tau = {tau!r} s needs {int(np.round(tau * fs))} samples per average; a record of "
            f"{n} samples at {fs!r} Hz allows τ from {1 / fs!r} s to {largest / fs!r} s"
        )
    if np.unique(m).size != m.size or np.any(np.diff(m) < 0):
        raise SpecError(
            f"taus = {wanted.tolist()} must be increasing and distinct after rounding to "
            f"whole samples at {fs!r} Hz (got m = {m.tolist()})"
        )
    return m


def allan_deviation(samples: np.ndarray, fs: float, taus=None) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of rate samples.

    Parameters
    ----------
    samples : array_like, shape (n,) or (n, channels)
        Rate samples (one column per channel), finite.
    fs : float
        Sample rate, Hz.
    taus : None, "octave", "decade", "all" or array_like
        See :func:`averaging_factors`.

    Returns
    -------
    taus : ndarray, shape (k,)
        Averaging times used, s (m/f).
    adev : ndarray, shape (k,) or (k, channels)

    Notes
    -----
    The mean is removed before integrating (as allantools does, for precision);
    each τ costs three subtractions and a dot product over chunks of
    :data:`ADEV_CHUNK` differences (in cache, instead of two record-long
    temporaries: 3–4× faster on a 10⁶-sample record).
    """
    y = np.asarray(samples, dtype=float)
    if y.ndim not in (1, 2):
        raise SpecError(f"samples have shape {y.shape}; expected (n,) or (n, channels)")
    require_finite_array("samples", y)
    n = y.shape[0]
    m = averaging_factors(n, fs, taus)
    columns = y.reshape(n, -1).T
    phase = np.zeros((columns.shape[0], n + 1))
    np.cumsum(columns - columns.mean(axis=1, keepdims=True), axis=1, out=phase[:, 1:])
    phase /= fs
    points = n + 1
    later, earlier = np.empty(ADEV_CHUNK), np.empty(ADEV_CHUNK)
    adev = np.empty((m.size, columns.shape[0]))
    for j, mj in enumerate(m):
        count = points - 2 * mj
        for c, x in enumerate(phase):
            total = 0.0
            # x[i+2m] − 2x[i+m] + x[i] as (x[i+2m] − x[i+m]) − (x[i+m] − x[i]), a chunk at a
            # time: the three windows are streamed once and the differences stay in cache
            for start in range(0, count, ADEV_CHUNK):
                stop = min(start + ADEV_CHUNK, count)
                a, b = later[: stop - start], earlier[: stop - start]
                np.subtract(x[start + 2 * mj : stop + 2 * mj], x[start + mj : stop + mj], out=a)
                np.subtract(x[start + mj : stop + mj], x[start:stop], out=b)
                np.subtract(a, b, out=a)
                total += float(np.dot(a, a))
            adev[j, c] = total
        adev[j] /= 2.0 * (mj / fs) ** 2 * count
    adev = np.sqrt(adev)
    return m / fs, adev[:, 0] if y.ndim == 1 else adev


def equivalent_dof(n_samples: int, m: np.ndarray, alpha: int) -> np.ndarray:
    """Equivalent degrees of freedom of the overlapping Allan variance (NIST SP 1065 Table 5).

    The simple formulas of Howe, Allan and Barnes for power-law noise
    S_y(f) ∝ f^α, with N = n + 1 phase points and averaging factor m:

    ====  ========================================================
    α     edf
    ====  ========================================================
    2     (N+1)(N−2m) / (2(N−m))
    0     [3(N−1)/(2m) − 2(N−2)/N] · 4m²/(4m²+5)
    −1    2(N−2)/(2.3N−4.9) for m = 1, else 5N²/(4m(N+3m))
    −2    (N−2)/(m(N−3)²) · [(N−1)² − 3m(N−1) + 4m²]
    ====  ========================================================
    """
    big_n = float(n_samples + 1)
    m = np.asarray(m, dtype=float)
    if alpha == 2:
        return (big_n + 1) * (big_n - 2 * m) / (2 * (big_n - m))
    if alpha == 0:
        return (3 * (big_n - 1) / (2 * m) - 2 * (big_n - 2) / big_n) * (4 * m**2 / (4 * m**2 + 5))
    if alpha == -1:
        return np.where(
            m == 1, 2 * (big_n - 2) / (2.3 * big_n - 4.9), 5 * big_n**2 / (4 * m * (big_n + 3 * m))
        )
    if alpha == -2:
        return (
            (big_n - 2)
            / (m * (big_n - 3) ** 2)
            * ((big_n - 1) ** 2 - 3 * m * (big_n - 1) + 4 * m**2)
        )
    raise SpecError(f"alpha = {alpha!r} has no EDF formula here; allowed: 2, 0, -1, -2")


def mixed_dof(
    taus: np.ndarray, fs: float, n_samples: int, coefficients: AllanCoefficients
) -> np.ndarray:
    """EDF of each point for a mix of terms: (Σ vᵢ)² / Σ (vᵢ²/edfᵢ).

    vᵢ is term i's Allan variance at τ; the independent terms' estimate
    variances 2vᵢ²/edfᵢ add (their cross terms are neglected). With every
    coefficient zero the white-FM EDF is returned.
    """
    m = np.round(np.asarray(taus) * fs)
    parts = coefficients.term_variances(taus)
    dofs = np.stack([equivalent_dof(n_samples, m, a) for a in NOISE_ALPHA], axis=1)
    total = parts.sum(axis=1)
    spread = np.sum(parts**2 / dofs, axis=1)
    white = dofs[:, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(spread > 0, total**2 / np.where(spread > 0, spread, 1.0), white)


def confidence_interval(
    adev: np.ndarray, edf: np.ndarray, confidence: float = ONE_SIGMA
) -> tuple[np.ndarray, np.ndarray]:
    """Chi-squared interval of an Allan deviation (NIST SP 1065 eq. 45).

    σ²_low = σ̂²·edf/χ²(1 − p/2; edf), σ²_high = σ̂²·edf/χ²(p/2; edf), p = 1 − confidence.
    """
    tail = (1.0 - confidence) / 2.0
    edf = np.asarray(edf, dtype=float)
    low = np.asarray(adev) * np.sqrt(edf / chi2.ppf(1.0 - tail, edf))
    high = np.asarray(adev) * np.sqrt(edf / chi2.ppf(tail, edf))
    return low, high
