"""The extended noise model of an Allan variance: the five terms, Gauss–Markov terms,
sinusoids and the part's own low-pass.

.. math::

    \\sigma^2(\\tau) = \\frac{3Q^2}{\\tau^2} + g_{bw}(\\tau)\\frac{N^2}{\\tau}
        + \\frac{2\\ln 2}{\\pi}B^2 + \\frac{K^2\\tau}{3} + \\frac{R^2\\tau^2}{2}
        + \\sum_i \\sigma_{GM,i}^2 \\left(\\frac{T_i}{\\tau}\\right)^2
          \\left(\\frac{2\\tau}{T_i} - 3 + 4e^{-\\tau/T_i} - e^{-2\\tau/T_i}\\right)
        + \\sum_j |H(f_j)|^2\\,\\Omega_j^2 \\frac{\\sin^4(\\pi f_j\\tau)}{(\\pi f_j\\tau)^2}

with g_bw the factor by which the part's 2nd-order Butterworth low-pass
(``bandwidth``, at the sample rate) changes the white-noise Allan variance and
H its response. The terms are evaluated exactly for the sampled process the
sensor models generate (the GM and sinusoid formulas for a record sampled at
``fs``; see :mod:`gimbal_sim.sensors.noise`), so a preset written from a fit
reproduces the fitted curve when simulated at that rate. The slow terms (B,
K, R, Gauss–Markov) pass the low-pass unchanged; quantization is applied after it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, lfilter

from gimbal_sim.allan.model import AllanCoefficients
from gimbal_sim.sensors.models import FILTER_ORDER
from gimbal_sim.sensors.noise import gauss_markov_allan_variance, sinusoid_allan_variance
from gimbal_sim.sensors.spec import ALLAN_TERMS

_RESPONSE_TAIL = 1e-12
"""The low-pass impulse response is cut where it falls below this (relative)."""


@functools.lru_cache(maxsize=64)
def _response_correlation(bandwidth: float, fs: float) -> np.ndarray:
    """r(k) = Σ hᵢhᵢ₊ₖ of the part's low-pass impulse response h (cut at its tail)."""
    b, a = butter(FILTER_ORDER, bandwidth, fs=fs)
    length = max(64, int(64 * fs / bandwidth))
    h = lfilter(b, a, np.r_[1.0, np.zeros(length - 1)])
    h = h[: int(np.flatnonzero(np.abs(h) > _RESPONSE_TAIL * np.abs(h).max())[-1]) + 1]
    r = np.correlate(h, h, "full")[h.size - 1 :]
    r.flags.writeable = False
    return r


def lowpass_white_factor(m: np.ndarray, bandwidth: float, fs: float) -> np.ndarray:
    """g(m): Allan variance of white noise through the part's low-pass over that without it.

    With the filter's impulse response h (unit DC gain) and r(k) = Σ hᵢhᵢ₊ₖ,
    the variance of a sum of m samples is S(m) = m·r(0) + 2Σ_{k<m}(m − k)r(k),
    the Allan variance (4S(m) − S(2m))/(2m²) and the white one 1/m, so
    g(m) = (4S(m) − S(2m))/(2m); g → 1 for m ≫ fs/bandwidth.
    """
    r = _response_correlation(float(bandwidth), float(fs))
    lags = np.arange(r.size)
    # S(m) from prefix sums of r(k) and k·r(k), k = 1 .. min(m − 1, len(r) − 1)
    first, moment = np.cumsum(np.r_[0.0, r[1:]]), np.cumsum(np.r_[0.0, (lags * r)[1:]])

    def summed(count: np.ndarray) -> np.ndarray:
        top = np.minimum(count - 1, r.size - 1).astype(np.int64)
        return count * r[0] + 2 * (count * first[top] - moment[top])

    m = np.asarray(m, dtype=float)
    return (4 * summed(m) - summed(2 * m)) / (2 * m)


def lowpass_gain(frequency: float, bandwidth: float, fs: float) -> float:
    """|H(f)| of the part's low-pass at ``frequency`` (Hz).

    The digital Butterworth (bilinear, pre-warped at the bandwidth, as
    ``scipy.signal.butter``) has |H|² = 1/(1 + (tan(πf/fs)/tan(πf_c/fs))^(2·order)).
    """
    ratio = math.tan(math.pi * frequency / fs) / math.tan(math.pi * bandwidth / fs)
    return 1.0 / math.sqrt(1.0 + ratio ** (2 * FILTER_ORDER))


@dataclass(frozen=True)
class AllanModel:
    """An Allan-variance noise model beyond the five terms (SI).

    Attributes
    ----------
    five : AllanCoefficients
        Q, N, B, K, R.
    gauss_markov : tuple of (float, float)
        (σ, T) of each first-order Gauss–Markov term: rate unit, s.
    sinusoids : tuple of (float, float)
        (Ω₀, f₀) of each sinusoid as it enters the part, before its low-pass:
        rate unit, Hz.
    bandwidth : float
        −3 dB frequency of the part's 2nd-order Butterworth low-pass, Hz; 0 = none.
    fs : float
        Sample rate the model describes, Hz.
    """

    five: AllanCoefficients = field(default_factory=AllanCoefficients)
    gauss_markov: tuple[tuple[float, float], ...] = ()
    sinusoids: tuple[tuple[float, float], ...] = ()
    bandwidth: float = 0.0
    fs: float = math.inf

    def term_names(self) -> list[str]:
        """Labels of :meth:`term_variances`' columns: Q, N, B, K, R, GM1, ..., S1, ..."""
        return [
            *ALLAN_TERMS,
            *(f"GM{i + 1}" for i in range(len(self.gauss_markov))),
            *(f"S{j + 1}" for j in range(len(self.sinusoids))),
        ]

    def term_variances(self, taus: np.ndarray) -> np.ndarray:
        """Each term's Allan variance at ``taus``: shape (len(taus), 5 + #GM + #sinusoids)."""
        taus = np.asarray(taus, dtype=float)
        fs = self.fs if math.isfinite(self.fs) else None
        five = self.five.term_variances(taus)
        if self.bandwidth > 0:
            five[:, 1] *= lowpass_white_factor(np.round(taus * self.fs), self.bandwidth, self.fs)
        columns = [five]
        for sigma, time in self.gauss_markov:
            columns.append(gauss_markov_allan_variance(taus, sigma, time, fs)[:, None])
        for amplitude, frequency in self.sinusoids:
            gain = lowpass_gain(frequency, self.bandwidth, self.fs) if self.bandwidth > 0 else 1.0
            seen = sinusoid_allan_variance(taus, gain * amplitude, frequency, fs)
            columns.append(seen[:, None])
        return np.concatenate(columns, axis=1)

    def avar(self, taus: np.ndarray) -> np.ndarray:
        """The model's Allan variance at ``taus`` (rate unit²)."""
        return np.sum(self.term_variances(taus), axis=1)

    def adev(self, taus: np.ndarray) -> np.ndarray:
        """The model's Allan deviation at ``taus`` (rate unit)."""
        return np.sqrt(self.avar(taus))
