"""The identity filter: the gyro rate of each axis, unfiltered."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from gimbal_sim.filters.base import (
    FilterBase,
    axis_rate,
    check_on_nonfinite,
    register_row_kernels,
)
from gimbal_sim.kernels import NONFINITE_MEASUREMENT, OK, kernel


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


class PassThroughState(NamedTuple):
    """:class:`PassThrough`'s live arrays (:mod:`gimbal_sim.filters.base`)."""

    skip: bool
    last: np.ndarray
    """(B, 2) the last accepted rate of each axis (rad/s)."""
    work: np.ndarray
    """(B, 2) the row's measured rates."""


@kernel(inline=True)
def pass_through_measure(state, row, gyro, pairs):
    """The two axis rates into ``work[row]``; True when both are finite."""
    accepted = True
    for axis in range(2):
        state.work[row, axis] = axis_rate(gyro, row, axis)
        accepted &= math.isfinite(state.work[row, axis])
    return accepted


@kernel(inline=True)
def pass_through_step(state, row, gyro, pairs, estimate, rejected):
    """ω̂ = the measured rate, or the last accepted one for a rejected measurement."""
    accepted = pass_through_measure(state, row, gyro, pairs)
    if not accepted and not state.skip:
        return NONFINITE_MEASUREMENT
    for axis in range(2):
        if accepted:
            state.last[row, axis] = state.work[row, axis]
        estimate[row, axis] = state.last[row, axis]
    rejected[row] = not accepted
    return OK


register_row_kernels(PassThroughState, pass_through_measure, pass_through_step)


class PassThrough(FilterBase):
    """``Estimate.rate`` is the measured rate of each axis (IMU z for azimuth, y for elevation).

    Nothing else is estimated (the other fields are None). Its prediction is
    the last accepted rate, so a rejected (non-finite) batch element holds
    that value (0 before its first accepted sample). Row kernels
    ``pass_through_measure(state, row, gyro, pairs) -> bool`` and
    ``pass_through_step(state, row, gyro, pairs, estimate, rejected) -> status``
    on :class:`PassThroughState` (:mod:`gimbal_sim.filters.base`).
    """

    def __init__(self, spec: PassThroughSpec | None = None) -> None:
        self.spec = spec or PassThroughSpec()
        super().__init__(self.spec.on_nonfinite)

    def _setup(self, batch, dt) -> None:
        skip = self.spec.on_nonfinite == "skip"
        self._state = PassThroughState(skip, np.zeros((batch, 2)), np.zeros((batch, 2)))

    def _reset_elements(self, indices: np.ndarray | None) -> None:
        self._state.last[slice(None) if indices is None else indices] = 0.0

    def kernel_state(self) -> PassThroughState:
        return self._state
