"""A first-order complementary filter: gyro rate blended with the accelerometer-pair angle."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gimbal_sim.filters.base import FilterBase, check_geometry, check_on_nonfinite
from gimbal_sim.signals import Estimate, Measurement, SensorGeometry, pair_angle_and_acceleration
from gimbal_sim.validation import SpecError, require_positive


@dataclass(frozen=True)
class ComplementarySpec:
    """Configuration of :class:`ComplementaryFilter`.

    Attributes
    ----------
    angle_crossover_hz : float
        f_θ (Hz): below it the angle follows the accelerometer pair, above it
        the integrated gyro. 1 Hz by default, the usual order of magnitude in
        attitude estimation: low enough that the pair's noise and the
        carrier's linear acceleration are smoothed, high enough that a gyro
        drift b costs only b·τ = b/(2π f_θ) of angle (0.08° for 0.5 °/s).
    rate_crossover_hz : float or None
        f_ω (Hz): if given, the rate is blended the same way, the gyro below
        f_ω and the integrated pair angular acceleration above it; None (the
        default) passes the gyro rate through.
    on_nonfinite : {"skip", "raise"}
        See :mod:`gimbal_sim.filters.base`.
    """

    angle_crossover_hz: float = 1.0
    rate_crossover_hz: float | None = None
    on_nonfinite: str = "skip"

    def __post_init__(self) -> None:
        require_positive("angle_crossover_hz", self.angle_crossover_hz)
        if self.rate_crossover_hz is not None:
            require_positive("rate_crossover_hz", self.rate_crossover_hz)
        check_on_nonfinite(self.on_nonfinite)


def blend_weight(crossover_hz: float, dt: float) -> float:
    """a = τ/(τ + T) with τ = 1/(2π f_c): the weight of the integrated (fast) path."""
    tau = 1.0 / (2.0 * math.pi * crossover_hz)
    return tau / (tau + dt)


class ComplementaryFilter(FilterBase):
    """Angle (elevation) from the gyro and the pair; rate from the gyro, optionally with α.

    With T = dt and weights a = τ/(τ+T) from :func:`blend_weight`, per tick

    .. math::

        \\hat\\theta_k = a_\\theta(\\hat\\theta_{k-1} + T\\,\\omega_{\\text{gyro},k})
            + (1 - a_\\theta)\\,\\theta_{\\text{acc},k},\\qquad
        \\hat\\omega_k = a_\\omega(\\hat\\omega_{k-1} + T\\,\\alpha_{\\text{acc},k})
            + (1 - a_\\omega)\\,\\omega_{\\text{gyro},k},

    the second only with ``rate_crossover_hz`` (else ω̂ = ω_gyro). θ_acc and
    α_acc come from :func:`~gimbal_sim.signals.pair_angle_and_acceleration`.
    The first accepted tick after a reset starts at θ̂ = θ_acc, ω̂ = ω_gyro.
    The azimuth axis has no gravity angle: its ``angle`` column is NaN. A
    rejected batch element predicts θ̂ ← θ̂ + T·ω̂ and holds ω̂.

    A constant gyro drift b leaves a steady angle error b·τ_θ; the filter has
    no drift estimate (``gyro_drift`` is None).
    """

    def __init__(
        self, spec: ComplementarySpec | None = None, geometry: SensorGeometry | None = None
    ) -> None:
        self.spec = spec or ComplementarySpec()
        super().__init__(self.spec.on_nonfinite)
        self.geometry = check_geometry(geometry)

    def _setup(self, batch, dt) -> None:
        nyquist = 0.5 / dt
        for key in ("angle_crossover_hz", "rate_crossover_hz"):
            value = getattr(self.spec, key)
            if value is not None and value >= nyquist:
                raise SpecError(
                    f"{key} = {value!r} is not below the Nyquist frequency {nyquist:g} Hz"
                )
        self._a_angle = blend_weight(self.spec.angle_crossover_hz, dt)
        rate_hz = self.spec.rate_crossover_hz
        self._a_rate = None if rate_hz is None else blend_weight(rate_hz, dt)
        self._angle = np.zeros(batch)
        self._rate = np.zeros((batch, 2))
        self._started = np.zeros(batch, dtype=bool)

    def _reset_elements(self, indices: np.ndarray | None) -> None:
        rows = slice(None) if indices is None else indices
        self._angle[rows] = 0.0
        self._rate[rows] = 0.0
        self._started[rows] = False

    def step(self, measurement: Measurement) -> Estimate:
        self._check(measurement)
        angle_acc, alpha = pair_angle_and_acceleration(measurement.accel_pairs, self.geometry)
        gyro = measurement.axis_rates()
        used = [gyro, angle_acc[:, 1:]]
        if self._a_rate is not None:
            used.append(alpha)
        rejected = self._screen(np.concatenate(used, axis=1))
        dt = self.dt
        a = self._a_angle
        angle = a * (self._angle + dt * gyro[:, 1]) + (1.0 - a) * angle_acc[:, 1]
        if self._a_rate is None:
            rate = gyro
        else:
            a = self._a_rate
            rate = a * (self._rate + dt * alpha) + (1.0 - a) * gyro
        first = ~self._started
        if first.any():
            angle = np.where(first, angle_acc[:, 1], angle)
            rate = np.where(first[:, None], gyro, rate)
        if rejected.any():
            angle = np.where(rejected, self._angle + dt * self._rate[:, 1], angle)
            rate = np.where(rejected[:, None], self._rate, rate)
        self._started |= ~rejected
        self._angle, self._rate = angle, rate
        out_angle = np.stack((np.full_like(angle, np.nan), angle), axis=1)
        return Estimate(rate=rate.copy(), angle=out_angle, rejected=rejected)
