"""Gyro zero-rate calibration at start: measure the rate offset while still, then remove it.

A MEMS gyro's zero-rate output changes at every power-up; on the azimuth axis,
which gravity gives no reference, no filter can observe it, and the line of
sight drifts at that rate. The usual cure is to average the gyro for a moment
at start, before the loop closes, and subtract the average.

Design: a controller wrapper, not a filter. The calibration both keeps the
loop open while it averages (a filter cannot) and corrects exactly the rate
the controller sees (the filter's estimate), whatever the filter; a
filter's own drift states (the Kalman filter's) are left alone.

During the still period the motors get no torque, and the gimbal's own
motion is taken out with the encoders: the gyro reads the carrier's rate plus
the joint rates plus its offset, the encoders the joint angles, so the mean
rate less the encoders' mean rate is the offset on a still carrier. Why not
trust the bearings to hold a free gimbal: the shipped model's 0.5 mm
imbalance gives 3.9 mN·m under gravity, below the 20 mN·m Coulomb friction,
but MuJoCo's friction is a soft constraint and lets the payload creep at
0.08 °/s in elevation, which the average would take for offset (an encoder
hold would still leave a displacement of gravity torque/stiffness). A
moving carrier's mean rate over the period is taken for offset: calibrate at
rest.

Kernels: the calibration's own state is :class:`CalibrationState`, its math
``calibration_rate_row(state, row, rate, encoder, corrected) -> phase``
(``rate``, ``encoder`` (2,); ω̂ − b̂ written into ``corrected`` (2,); the
phase :data:`AVERAGING`, :data:`DONE` or :data:`RUNNING`), which
:meth:`ZeroRateCalibration.step` runs whatever the inner controller. Over a
shipped inner controller, ``ZeroRateCalibration.kernel_state()`` is a
:class:`CalibrationKernelState` (its own state and the inner's), whose
registered ``controller_row`` is
``calibration_row(state, row, command, rate, gyro, encoder, torque) -> status``
(the contract of :mod:`gimbal_sim.control.base`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from gimbal_sim.control.base import (
    ControllerBase,
    all_finite,
    checked_input,
    controller_reads_finite,
    controller_restart_row,
    controller_row,
    register_kernels,
)
from gimbal_sim.control.tuning import TunableWrapper, spec_table
from gimbal_sim.kernels import NONFINITE_CONTROLLER_INPUT, kernel
from gimbal_sim.signals import AXES, Estimate, Measurement
from gimbal_sim.stages import Controller
from gimbal_sim.validation import SpecError, as_float, require_choice


@dataclass(frozen=True, kw_only=True)
class ZeroRateCalibrationSpec:
    """The still period and the axes it calibrates.

    Attributes
    ----------
    duration : float
        T_avg (s), > 0: how long the rate is averaged, with the loop open,
        after each reset; the offset's error is then about N/√T_avg for a
        gyro of angle random walk N (rad/√s). 0.5 s by default.
    axes : tuple of str
        The axes whose offset is removed, of ``("azimuth", "elevation")``
        (both by default). Leave out an axis whose filter estimates its drift
        itself (the Kalman filter's elevation, referenced to gravity).
    """

    duration: float = 0.5
    axes: tuple[str, ...] = AXES

    def __post_init__(self) -> None:
        duration = as_float("duration", self.duration)
        if duration <= 0:
            raise SpecError(f"duration = {duration!r} is not positive")
        object.__setattr__(self, "duration", duration)
        axes = (self.axes,) if isinstance(self.axes, str) else tuple(self.axes)
        for axis in axes:
            require_choice("axes", axis, AXES)
        if len(set(axes)) != len(axes):
            raise SpecError(f"axes = {list(axes)!r} repeats an axis")
        object.__setattr__(self, "axes", axes)


AVERAGING, DONE, RUNNING = range(3)
"""A gimbal's phase in a tick: averaging (torque 0), the average's last tick (the
inner controller restarts and runs), running on ω̂ − b̂."""


class CalibrationState(NamedTuple):
    """A :class:`ZeroRateCalibration`'s own live arrays after a reset."""

    ticks: int
    """N, the ticks averaged."""
    mask: np.ndarray
    """(2,): 1 on a calibrated axis, 0 on the others."""
    total: np.ndarray
    """Σω̂ (rad/s), (B, 2)."""
    count: np.ndarray
    """Ticks averaged so far, (B,)."""
    offset: np.ndarray
    """b̂ (rad/s), (B, 2)."""
    start_angle: np.ndarray
    """θ₀ (rad), (B, 2)."""
    corrected: np.ndarray
    """Room for ω̂ − b̂ in :func:`calibration_row`, (B, 2)."""
    dt: float


@kernel
def calibration_rate_row(
    state: CalibrationState,
    row: int,
    rate: np.ndarray,
    encoder: np.ndarray,
    corrected: np.ndarray,
) -> int:
    """One tick of gimbal ``row``'s average (:class:`ZeroRateCalibration`'s b̂); writes
    ω̂ − b̂ into ``corrected`` and returns the phase."""
    if state.count[row] == 0:
        state.start_angle[row] = encoder
    averaging = state.count[row] < state.ticks
    if averaging:
        for axis in range(2):
            state.total[row, axis] += rate[axis]
        state.count[row] += 1
    done = averaging and state.count[row] == state.ticks
    if done:
        span = max(1, state.ticks - 1) * state.dt
        for axis in range(2):
            moved = encoder[axis] - state.start_angle[row, axis]
            if axis == 0:
                # the azimuth gyro measures the cross-elevation rate, cos(el)·α̇
                moved *= math.cos(encoder[1])
            state.offset[row, axis] = (
                state.total[row, axis] / state.ticks - moved / span
            ) * state.mask[axis]
    for axis in range(2):
        corrected[axis] = rate[axis] - state.offset[row, axis]
    return DONE if done else AVERAGING if averaging else RUNNING


@kernel
def _rate_rows(
    state: CalibrationState,
    rate: np.ndarray,
    encoder: np.ndarray,
    corrected: np.ndarray,
    phase: np.ndarray,
) -> None:
    for row in range(rate.shape[0]):
        phase[row] = calibration_rate_row(state, row, rate[row], encoder[row], corrected[row])


@kernel
def calibration_clear_row(state: CalibrationState, row: int) -> None:
    """Gimbal ``row`` calibrates again from its next tick."""
    state.total[row] = 0.0
    state.count[row] = 0
    state.offset[row] = 0.0


class CalibrationKernelState(NamedTuple):
    """A :class:`ZeroRateCalibration` over a shipped controller: its state and the inner's."""

    own: CalibrationState
    inner: Any


@kernel
def calibration_reads_finite(
    state: CalibrationKernelState,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
) -> bool:
    """The rate and encoders, and what the inner controller reads (ω̂ − b̂ is finite with ω̂)."""
    return (
        all_finite(rate)
        & all_finite(encoder)
        & controller_reads_finite(state.inner, command, rate, gyro, encoder)
    )


@kernel
def calibration_row(
    state: CalibrationKernelState,
    row: int,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
    torque: np.ndarray,
) -> int:
    """``controller_row`` of a :class:`ZeroRateCalibration` over a shipped controller."""
    if not calibration_reads_finite(state, command, rate, gyro, encoder):
        return NONFINITE_CONTROLLER_INPUT
    corrected = state.own.corrected[row]
    phase = calibration_rate_row(state.own, row, rate, encoder, corrected)
    if phase == DONE:
        controller_restart_row(state.inner, row)
    status = controller_row(state.inner, row, command, corrected, gyro, encoder, torque)
    if phase == AVERAGING:
        torque[:] = 0.0
    return status


@kernel
def calibration_restart_row(state: CalibrationKernelState, row: int) -> None:
    """Gimbal ``row`` calibrates again, the inner controller from rest."""
    controller_restart_row(state.inner, row)
    calibration_clear_row(state.own, row)


register_kernels(
    CalibrationKernelState, calibration_row, calibration_restart_row, calibration_reads_finite
)


class ZeroRateCalibration(TunableWrapper, ControllerBase):
    """An inner controller that starts after a zero-rate calibration, batch-first.

    After a reset of gimbal b, for its first N = max(1, round(T_avg/T)) ticks
    the torque is 0 and the rate estimate ω̂ and the encoders θ (elevation ε,
    azimuth α) are read; at tick N − 1 the offset is fixed as

    .. math::

        \\hat b = \\frac{1}{N}\\sum_{k=0}^{N-1}\\hat\\omega_k
                 - \\frac{1}{(N-1)\\,T}
                   \\big(\\cos\\varepsilon_{N-1}\\,(\\alpha_{N-1} - \\alpha_0),\\;
                         \\varepsilon_{N-1} - \\varepsilon_0\\big)

    (the azimuth gyro measures the cross-elevation rate, cos ε·α̇; the
    encoder term is 0 for N = 1) on the calibrated axes, 0 on the others; the
    inner controller restarts from rest for that gimbal and from then on runs
    on ω̂ − b̂. With a white rate noise of density N (rad/√s) the error of b̂
    has the standard deviation N/√(N·T) = N/√T_avg.

    Parameters
    ----------
    inner : Controller
        The controller to start after the calibration.
    spec : ZeroRateCalibrationSpec
    """

    prefix = "calibration"

    def __init__(self, inner: Controller, spec: ZeroRateCalibrationSpec | None = None) -> None:
        self.inner = inner
        self.spec = spec or ZeroRateCalibrationSpec()
        self._mask = np.array([axis in self.spec.axes for axis in AXES], dtype=float)

    def _start(self, batch: int, dt: float) -> None:
        self.inner.reset(batch, dt)
        shape = (batch, 2)
        self._own = CalibrationState(
            max(1, round(self.spec.duration / dt)),
            self._mask,
            np.zeros(shape),
            np.zeros(batch, dtype=np.int64),
            np.zeros(shape),
            np.zeros(shape),
            np.zeros(shape),
            dt,
        )

    def _restart(self, rows: np.ndarray) -> None:
        self.inner.reset(self._batch, self._dt, indices=rows)
        for row in rows:
            calibration_clear_row(self._own, row)

    def kernel_state(self) -> CalibrationKernelState | None:
        """Its own live arrays and the inner controller's kernel state, after a reset; None
        where the inner controller has none."""
        self._require_started()
        inner = getattr(self.inner, "kernel_state", lambda: None)()
        return None if inner is None else CalibrationKernelState(self._own, inner)

    @property
    def offset(self) -> np.ndarray:
        """b̂ (B, 2) in rad/s: the offset removed (0 until a gimbal's calibration ends)."""
        return self._own.offset.copy()

    def step(
        self, command: np.ndarray, estimate: Estimate, measurement: Measurement
    ) -> np.ndarray:
        """Torque command (B, 2) in N·m: 0 while calibrating, then the inner controller's."""
        batch, dt = self._require_started()
        rate = checked_input("estimate.rate", estimate.rate, (batch, 2))
        encoder = checked_input("measurement.encoder", measurement.encoder, (batch, 2))
        corrected = np.empty((batch, 2))
        phase = np.empty(batch, dtype=np.int64)
        _rate_rows(self._own, rate, encoder, corrected, phase)
        done = np.flatnonzero(phase == DONE)
        if done.size:
            self.inner.reset(batch, dt, indices=done)
        torque = self.inner.step(command, replace(estimate, rate=corrected), measurement)
        return np.where((phase == AVERAGING)[:, None], 0.0, torque)

    def _own_table(self, values: Mapping[str, float]) -> dict[str, Any]:
        return spec_table(self.spec, values)
