"""Welch power spectra in dB and the largest reduction a filter achieves."""

from __future__ import annotations

import numpy as np
from scipy import signal

SEGMENT_SECONDS = 0.512
"""Welch segment length (s): 512 samples at 1 kHz, a 2 Hz resolution."""


def welch_db(x: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD of ``x`` (B, T) averaged over the batch, in dB of (unit)²/Hz.

    Hann-windowed Welch estimate with segments of :data:`SEGMENT_SECONDS`
    (halved overlap), the mean removed per segment.

    Returns
    -------
    frequency : ndarray (F,), Hz
    power_db : ndarray (F,), 10·log10(S(f))
    """
    per_segment = min(round(SEGMENT_SECONDS * fs), x.shape[-1])
    f, p = signal.welch(x, fs=fs, nperseg=per_segment, axis=-1)
    return f, 10.0 * np.log10(np.mean(np.atleast_2d(p), axis=0))


SMOOTHING_BINS = 9
"""Bins (18 Hz at 1 kHz) of the moving average applied before reading a reduction."""


def largest_reduction_db(
    raw_db: np.ndarray, filtered_db: np.ndarray, frequency: np.ndarray, low: float = 1.0
) -> float:
    """max over f ≥ ``low`` Hz of raw − filtered (dB): "up to N dB lower".

    Both spectra are first averaged (linear power) over :data:`SMOOTHING_BINS`
    bins, so the read-off is a band's level, not the depth of one notch (an
    order-K moving average has nulls every 1/(K·T) Hz).
    """
    kernel = np.ones(SMOOTHING_BINS) / SMOOTHING_BINS

    def smooth(db: np.ndarray) -> np.ndarray:
        return 10.0 * np.log10(np.convolve(10.0 ** (db / 10.0), kernel, mode="same"))

    keep = (frequency >= low) & (frequency <= frequency[-1] - SMOOTHING_BINS * frequency[1])
    return float(np.max(smooth(raw_db)[keep] - smooth(filtered_db)[keep]))


def db_at(frequency: np.ndarray, power_db: np.ndarray, at: float) -> float:
    """The PSD (dB) at the bin nearest ``at`` Hz."""
    return float(power_db[np.argmin(np.abs(frequency - at))])
