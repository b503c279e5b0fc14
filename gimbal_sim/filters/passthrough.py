"""The identity filter: the gyro rate of each axis, unfiltered."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gimbal_sim.filters.base import FilterBase, check_on_nonfinite
from gimbal_sim.signals import Estimate, Measurement


@dataclass(frozen=True)
class PassThroughSpec:
    """Configuration of :class:`PassThrough`.

    Attributes
    ----------
    on_nonfinite : {"skip", "raise"}
        What a non-finite gyro rate does (see :mod:`gimbal_sim.filters.base`).
    """

    on_nonfinite: str = "skip"

    def __post_init__(self) -> None:
        check_on_nonfinite(self.on_nonfinite)


class PassThrough(FilterBase):
    """``Estimate.rate`` is the measured rate of each axis (IMU z for azimuth, y for elevation).

    Nothing else is estimated (the other fields are None). Its prediction is
    the last accepted rate, so a rejected (non-finite) batch element holds
    that value (0 before its first accepted sample).
    """

    def __init__(self, spec: PassThroughSpec | None = None) -> None:
        self.spec = spec or PassThroughSpec()
        super().__init__(self.spec.on_nonfinite)

    def _setup(self, batch, dt) -> None:
        self._last = np.zeros((batch, 2))

    def _reset_elements(self, indices: np.ndarray | None) -> None:
        self._last[slice(None) if indices is None else indices] = 0.0

    def step(self, measurement: Measurement) -> Estimate:
        self._check(measurement)
        rates = measurement.axis_rates()
        rejected = self._screen(rates)
        if rejected.any():
            rates = np.where(rejected[:, None], self._last, rates)
        self._last = rates
        return Estimate(rate=rates.copy(), rejected=rejected)
