"""Outliers of a static record: samples beyond a robust threshold, found and (optionally) replaced.

The centre is the median. The scale starts at the median absolute deviation
(1.4826·MAD, the standard deviation of a normal bulk) and is then refined as
the standard deviation of the samples within ``threshold`` scales of the
median, repeated until the kept set stops changing. The MAD alone is the
scale only of a normal bulk: the Xsens MTi-G record has a sharp core and wide
shoulders (1.4826·MAD = 2.0e-3 rad/s, standard deviation 5.6e-3 rad/s), and a
10-MAD threshold would call 1,954 ordinary samples outliers; the refined
scale (5.3e-3 rad/s) marks the 114 isolated spikes the source warns of. The
spikes never move the scale, because they are outside the set it is taken on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gimbal_sim.validation import require_positive

OUTLIER_THRESHOLD = 10.0
"""Default threshold, in robust scales from the median."""

MAD_TO_SIGMA = 1.4826
"""Standard deviation of a normal distribution per median absolute deviation."""

LISTED = 100
"""Most outlier indices listed in a report."""


@dataclass(frozen=True)
class Outliers:
    """The outliers of one channel.

    Attributes
    ----------
    indices : ndarray of int
        Sample indices beyond the threshold.
    centre, scale : float
        Median and refined robust scale (rate unit).
    mad_scale : float
        1.4826·MAD, the starting scale.
    threshold : float
        In scales.
    """

    indices: np.ndarray
    centre: float
    scale: float
    mad_scale: float
    threshold: float

    def report(self, fs: float) -> dict:
        """A JSON-ready summary: count, where (first :data:`LISTED` indices and times, s)."""
        shown = self.indices[:LISTED]
        return {
            "count": int(self.indices.size),
            "threshold_scales": self.threshold,
            "centre": self.centre,
            "scale": self.scale,
            "mad_scale": self.mad_scale,
            "indices": shown.tolist(),
            "times_s": (shown / fs).tolist(),
            "listed": int(shown.size),
        }


def find_outliers(samples: np.ndarray, threshold: float = OUTLIER_THRESHOLD) -> Outliers:
    """Samples of a 1-D record beyond ``threshold`` robust scales from its median (module doc)."""
    require_positive("outlier threshold", threshold)
    y = np.asarray(samples, dtype=float)
    centre = float(np.median(y))
    distance = np.abs(y - centre)
    mad_scale = MAD_TO_SIGMA * float(np.median(distance))
    scale = mad_scale
    kept = None
    for _ in range(100):
        inside = distance <= threshold * scale
        if kept is not None and np.array_equal(inside, kept):
            break
        kept = inside
        scale = float(np.sqrt(np.mean((y[inside] - centre) ** 2)))
        if scale == 0.0:
            break
    indices = np.flatnonzero(distance > threshold * scale) if scale > 0 else np.empty(0, int)
    return Outliers(indices, centre, scale, mad_scale, float(threshold))


def replace_outliers(samples: np.ndarray, outliers: Outliers) -> np.ndarray:
    """A copy with each outlier replaced by the linear interpolation of its clean neighbours.

    Replacing rather than dropping keeps the record's time base, which the
    Allan deviation needs; an outlier at either end takes the nearest clean value.
    """
    y = np.array(samples, dtype=float)
    if outliers.indices.size == 0:
        return y
    clean = np.ones(y.size, dtype=bool)
    clean[outliers.indices] = False
    where = np.flatnonzero(clean)
    y[outliers.indices] = np.interp(outliers.indices, where, y[where])
    return y
