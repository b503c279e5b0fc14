"""A first-order complementary filter: gyro rate blended with the accelerometer-pair angle."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from gimbal_sim.filters.base import (
    FilterBase,
    axis_rate,
    check_geometry,
    check_on_nonfinite,
    geometry_array,
    pair_acceleration,
    pair_angle,
    register_row_kernels,
)
from gimbal_sim.kernels import NONFINITE_MEASUREMENT, OK, kernel
from gimbal_sim.signals import SensorGeometry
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


class ComplementaryState(NamedTuple):
    """:class:`ComplementaryFilter`'s live arrays (:mod:`gimbal_sim.filters.base`)."""

    skip: bool
    blend_rate: bool
    """Blend the rate with the integrated α (``rate_crossover_hz`` given)."""
    weights: np.ndarray
    """(a_θ, a_ω, T): the blend weights and the sample time (s); a_ω unused without
    ``blend_rate``."""
    geometry: np.ndarray
    """(d_az, d_el, g) (:func:`~gimbal_sim.filters.base.geometry_array`)."""
    angle: np.ndarray
    """(B,) θ̂ of the elevation axis (rad)."""
    rate: np.ndarray
    """(B, 2) ω̂ (rad/s)."""
    started: np.ndarray
    """(B,) bool: an accepted tick since the reset."""
    work: np.ndarray
    """(B, 5) the row's ω_az, ω_el (gyro), θ_el, α_az, α_el (pair)."""


@kernel(inline=True)
def complementary_measure(state, row, gyro, pairs):
    """Gyro rates, pair angle and pair α into ``work[row]``; True when the ones used
    (the rates, θ_el, and α with ``blend_rate``) are finite."""
    # no local names for the state's arrays: each would be reference-counted per row
    state.work[row, 0] = axis_rate(gyro, row, 0)
    state.work[row, 1] = axis_rate(gyro, row, 1)
    state.work[row, 2] = pair_angle(pairs, row, state.geometry, 1)
    state.work[row, 3] = pair_acceleration(pairs, row, state.geometry, 0)
    state.work[row, 4] = pair_acceleration(pairs, row, state.geometry, 1)
    used = 5 if state.blend_rate else 3
    accepted = True
    for j in range(used):
        accepted &= math.isfinite(state.work[row, j])
    return accepted


@kernel(inline=True)
def complementary_step(state, row, gyro, pairs, estimate, rejected):
    """The blends of the class docstring for one gimbal; estimate (ω_az, ω_el, NaN, θ_el)."""
    accepted = complementary_measure(state, row, gyro, pairs)
    if not accepted and not state.skip:
        return NONFINITE_MEASUREMENT
    a_angle, a_rate, dt = state.weights[0], state.weights[1], state.weights[2]
    if not accepted:
        state.angle[row] = state.angle[row] + dt * state.rate[row, 1]
    elif not state.started[row]:
        state.angle[row] = state.work[row, 2]
        state.rate[row, 0], state.rate[row, 1] = state.work[row, 0], state.work[row, 1]
    else:
        angle = state.angle[row] + dt * state.work[row, 1]
        state.angle[row] = a_angle * angle + (1.0 - a_angle) * state.work[row, 2]
        for axis in range(2):
            gyro_rate = state.work[row, axis]
            if state.blend_rate:
                blended = state.rate[row, axis] + dt * state.work[row, 3 + axis]
                state.rate[row, axis] = a_rate * blended + (1.0 - a_rate) * gyro_rate
            else:
                state.rate[row, axis] = gyro_rate
    state.started[row] |= accepted
    rejected[row] = not accepted
    estimate[row, 0], estimate[row, 1] = state.rate[row, 0], state.rate[row, 1]
    estimate[row, 2], estimate[row, 3] = math.nan, state.angle[row]
    return OK


register_row_kernels(ComplementaryState, complementary_measure, complementary_step)


class ComplementaryFilter(FilterBase):
    """Angle (elevation) from the gyro and the pair; rate from the gyro, optionally with α.

    With T = dt and weights a = τ/(τ+T) from :func:`blend_weight`, per tick

    .. math::

        \\hat\\theta_k = a_\\theta(\\hat\\theta_{k-1} + T\\,\\omega_{\\text{gyro},k})
            + (1 - a_\\theta)\\,\\theta_{\\text{acc},k},\\qquad
        \\hat\\omega_k = a_\\omega(\\hat\\omega_{k-1} + T\\,\\alpha_{\\text{acc},k})
            + (1 - a_\\omega)\\,\\omega_{\\text{gyro},k},

    the second only with ``rate_crossover_hz`` (else ω̂ = ω_gyro). θ_acc and
    α_acc are :func:`~gimbal_sim.filters.base.pair_angle` and
    :func:`~gimbal_sim.filters.base.pair_acceleration`.
    The first accepted tick after a reset starts at θ̂ = θ_acc, ω̂ = ω_gyro.
    The azimuth axis has no gravity angle: its ``angle`` column is NaN. A
    rejected batch element predicts θ̂ ← θ̂ + T·ω̂ and holds ω̂.

    A constant gyro drift b leaves a steady angle error b·τ_θ; the filter has
    no drift estimate (``gyro_drift`` is None). Row kernels
    ``complementary_measure(state, row, gyro, pairs) -> bool`` and
    ``complementary_step(state, row, gyro, pairs, estimate, rejected) -> status``
    on :class:`ComplementaryState` (:mod:`gimbal_sim.filters.base`).
    """

    fields = ("rate", "angle")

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
        rate_hz = self.spec.rate_crossover_hz
        a_rate = 0.0 if rate_hz is None else blend_weight(rate_hz, dt)
        self._state = ComplementaryState(
            skip=self.spec.on_nonfinite == "skip",
            blend_rate=rate_hz is not None,
            weights=np.array([blend_weight(self.spec.angle_crossover_hz, dt), a_rate, dt]),
            geometry=geometry_array(self.geometry),
            angle=np.zeros(batch),
            rate=np.zeros((batch, 2)),
            started=np.zeros(batch, dtype=bool),
            work=np.zeros((batch, 5)),
        )

    def _reset_elements(self, indices: np.ndarray | None) -> None:
        rows = slice(None) if indices is None else indices
        self._state.angle[rows] = 0.0
        self._state.rate[rows] = 0.0
        self._state.started[rows] = False

    def kernel_state(self) -> ComplementaryState:
        return self._state
