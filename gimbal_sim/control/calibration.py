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
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from gimbal_sim.control.base import ControllerBase, checked_input
from gimbal_sim.control.tuning import TunableWrapper, spec_table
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
        self._ticks = max(1, round(self.spec.duration / dt))
        self._sum = np.zeros((batch, 2))
        self._count = np.zeros(batch, dtype=int)
        self._offset = np.zeros((batch, 2))
        self._start_angle = np.zeros((batch, 2))

    def _restart(self, rows: np.ndarray) -> None:
        self.inner.reset(self._batch, self._dt, indices=rows)
        self._sum[rows] = 0.0
        self._count[rows] = 0
        self._offset[rows] = 0.0

    @property
    def offset(self) -> np.ndarray:
        """b̂ (B, 2) in rad/s: the offset removed (0 until a gimbal's calibration ends)."""
        return self._offset.copy()

    def step(
        self, command: np.ndarray, estimate: Estimate, measurement: Measurement
    ) -> np.ndarray:
        """Torque command (B, 2) in N·m: 0 while calibrating, then the inner controller's."""
        batch, dt = self._require_started()
        rate = checked_input("estimate.rate", estimate.rate, (batch, 2))
        encoder = checked_input("measurement.encoder", measurement.encoder, (batch, 2))
        self._start_angle = np.where((self._count == 0)[:, None], encoder, self._start_angle)
        averaging = self._count < self._ticks
        self._sum = self._sum + np.where(averaging[:, None], rate, 0.0)
        self._count = self._count + averaging
        done = averaging & (self._count == self._ticks)
        if done.any():
            moved = encoder[done] - self._start_angle[done]
            moved[:, 0] *= np.cos(encoder[done, 1])
            joint_rate = moved / (max(1, self._ticks - 1) * dt)
            self._offset[done] = (self._sum[done] / self._ticks - joint_rate) * self._mask
            self.inner.reset(batch, dt, indices=np.flatnonzero(done))
        torque = self.inner.step(command, replace(estimate, rate=rate - self._offset), measurement)
        return np.where((averaging & ~done)[:, None], 0.0, torque)

    def _own_table(self, values: Mapping[str, float]) -> dict[str, Any]:
        return spec_table(self.spec, values)
