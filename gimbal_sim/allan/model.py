"""The IEEE Std 952 five-term model of an Allan variance and its coefficients.

.. math::

    \\sigma^2(\\tau) = \\frac{3Q^2}{\\tau^2} + \\frac{N^2}{\\tau}
        + \\frac{2\\ln 2}{\\pi}B^2 + \\frac{K^2\\tau}{3} + \\frac{R^2\\tau^2}{2}.

Values are SI (a gyro in rad/s, an accelerometer in m/s²); datasheet units
appear only in :meth:`AllanCoefficients.datasheet`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gimbal_sim.sensors.datasheet import DATASHEET_KEYS, NOISE_DENSITY_KEY, datasheet_values
from gimbal_sim.sensors.noise import FLICKER_FLOOR
from gimbal_sim.sensors.spec import ALLAN_TERMS, AccelerometerSpec, GyroSpec
from gimbal_sim.validation import SpecError

SENSORS = {"gyro": GyroSpec, "accelerometer": AccelerometerSpec}
"""Sensor kinds by name; the kind chooses the datasheet units."""

NOISE_ALPHA = (2, 0, -1, -2, -2)
"""Power-law exponent α (S_y ∝ f^α) whose EDF formula serves Q, N, B, K, R; the
deterministic ramp borrows random-walk FM's, its estimate scattering through
the random terms."""

TERM_SLOPES = (-1.0, -0.5, 0.0, 0.5, 1.0)
"""Log-log slope of the Allan deviation of Q, N, B, K, R."""

TAU_SPACINGS = ("octave", "decade", "all")


def term_shapes(taus: np.ndarray) -> np.ndarray:
    """σ²(τ) per unit coefficient²: columns 3/τ², 1/τ, 2 ln 2/π, τ/3, τ²/2 → (len(taus), 5).

    The design matrix of the five-term model at averaging times ``taus`` (s): the
    model's Allan variance is ``term_shapes(taus) @ (Q², N², B², K², R²)``.
    """
    t = np.asarray(taus, dtype=float)
    return np.stack([3 / t**2, 1 / t, np.full_like(t, FLICKER_FLOOR), t / 3, t**2 / 2], axis=1)


@dataclass(frozen=True)
class AllanCoefficients:
    """The five IEEE Std 952 coefficients of a rate signal (SI; NaN = not read).

    Attributes
    ----------
    Q : float
        Angle (velocity) quantization, rad (m/s).
    N : float
        Angle (velocity) random walk, rad/√s (m/s/√s).
    B : float
        Bias instability, rad/s (m/s²).
    K : float
        Rate (acceleration) random walk, rad/s/√s (m/s²/√s).
    R : float
        Rate (acceleration) ramp, rad/s² (m/s³).
    """

    Q: float = 0.0
    N: float = 0.0
    B: float = 0.0
    K: float = 0.0
    R: float = 0.0

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        return (self.Q, self.N, self.B, self.K, self.R)

    def term_variances(self, taus: np.ndarray) -> np.ndarray:
        """Each term's Allan variance at ``taus``, shape (len(taus), 5)."""
        return term_shapes(taus) * np.square(self.as_tuple())

    def adev(self, taus: np.ndarray) -> np.ndarray:
        """The model's Allan deviation at ``taus``."""
        return np.sqrt(np.sum(self.term_variances(taus), axis=1))

    def datasheet(self, sensor: str = "gyro") -> dict[str, float]:
        """The coefficients under their datasheet keys, plus the noise density N·√2."""
        cls = SENSORS[sensor]
        out = datasheet_values(cls, self.as_tuple())
        density_key = NOISE_DENSITY_KEY[cls]
        out[density_key] = self.N / DATASHEET_KEYS[cls][density_key][1]
        return out


def tau_range_mask(taus: np.ndarray, tau_range: tuple[float, float] | None) -> np.ndarray:
    """Mask of the points with tau_min ≤ τ ≤ tau_max (s; all points without a range)."""
    if tau_range is None:
        return np.ones(taus.size, dtype=bool)
    return (taus >= tau_range[0]) & (taus <= tau_range[1])


def term_mask(terms: str) -> np.ndarray:
    """Which of Q, N, B, K, R ``terms`` names (e.g. ``"NBK"``), as a bool mask of shape (5,).

    Raises :class:`~gimbal_sim.validation.SpecError` naming ``terms`` when a letter is
    not one of ``QNBKR`` or none is given.
    """
    unknown = sorted(set(terms) - set(ALLAN_TERMS))
    if unknown or not terms:
        raise SpecError(
            f"terms = {terms!r}: each letter must be one of {''.join(ALLAN_TERMS)} (at least one)"
        )
    return np.array([t in terms for t in ALLAN_TERMS])
