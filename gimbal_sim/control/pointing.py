"""The pointing (angle-hold) loop: an outer P/PI on the pointing error over a rate loop.

The rate command r of the scenario stays a rate; its integral is the pointing
reference θ_ref = ∫r dt, counted from the reset. The pointing error is
θ_ref − θ̂, θ̂ = ∫ω̂ dt being the line of sight's angle integrated from the
rate estimate the inner loop uses (about the elevation axis and the
cross-elevation axis, as the metrics' ``angle_error``). A rate loop alone lets
that error wander (every rate error integrates into it, the gyro's bias
first); the outer loop pulls it back.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gimbal_sim.control.base import ControllerBase, checked_input
from gimbal_sim.control.tuning import TunableWrapper, axis_space, axis_values, spec_table
from gimbal_sim.signals import Estimate, Measurement
from gimbal_sim.stages import Controller
from gimbal_sim.tunable import Tunable
from gimbal_sim.validation import per_axis, require_bool


@dataclass(frozen=True, kw_only=True)
class PointingSpec:
    """Gains of the pointing loop; pairs are (azimuth, elevation).

    Attributes
    ----------
    kp : float or pair
        k_θ (1/s), ≥ 0: the error's closing rate; the step response's time
        constant is 1/k_θ while the inner rate loop is much faster. 2π·5 rad/s
        by default, a fifth of the shipped rate loop's 25 Hz crossover.
    ki : float or pair
        k_i (1/s²), ≥ 0: an integral of the error (0 by default).
    rate_feedforward : bool
        Pass r on to the inner loop besides the correction (default): the line
        of sight then follows a moving reference without lag. Off, the loop
        is a pure regulator of the pointing error.
    """

    kp: float | tuple[float, float] = 31.4
    ki: float | tuple[float, float] = 0.0
    rate_feedforward: bool = True

    def __post_init__(self) -> None:
        for key in ("kp", "ki"):
            object.__setattr__(self, key, per_axis(key, getattr(self, key), minimum=0.0))
        require_bool("rate_feedforward", self.rate_feedforward)


class PointingController(TunableWrapper, ControllerBase):
    """An inner rate controller driven by a P/PI on the pointing error, batch-first.

    Per axis, with T the period, r_k the rate command and ω̂_k the rate
    estimate, the error is integrated by backward Euler (it includes this
    tick's rate) and its integral by forward Euler:

    .. math::

        e_k = e_{k-1} + T\\,(r_k - \\hat\\omega_k),\\qquad
        r^{\\mathrm{in}}_k = [r_k] + k_\\theta e_k + I_k,\\qquad
        I_{k+1} = I_k + T\\,k_i e_k,

    [r_k] present with ``rate_feedforward``. r^in_k is the inner
    controller's rate command. A reset zeroes e and I: the reference is the
    line of sight at the reset.

    Parameters
    ----------
    inner : Controller
        The rate loop (any :class:`gimbal_sim.stages.Controller`).
    spec : PointingSpec
    """

    prefix = "pointing"

    def __init__(self, inner: Controller, spec: PointingSpec | None = None) -> None:
        self.inner = inner
        self.spec = spec or PointingSpec()
        self._gains = {"kp": np.array(self.spec.kp), "ki": np.array(self.spec.ki)}

    def _start(self, batch: int, dt: float) -> None:
        self.inner.reset(batch, dt)
        self._error = np.zeros((batch, 2))
        self._integral = np.zeros((batch, 2))

    def _restart(self, rows: np.ndarray) -> None:
        self.inner.reset(self._batch, self._dt, indices=rows)
        self._error[rows] = 0.0
        self._integral[rows] = 0.0

    @property
    def pointing_error(self) -> np.ndarray:
        """e (B, 2) in rad after the last step: θ_ref − θ̂ per axis."""
        return self._error.copy()

    def step(
        self, command: np.ndarray, estimate: Estimate, measurement: Measurement
    ) -> np.ndarray:
        """Torque command (B, 2) in N·m; ``command`` (B, 2) is the reference's rate (rad/s)."""
        batch, dt = self._require_started()
        command = checked_input("command", command, (batch, 2))
        rate = checked_input("estimate.rate", estimate.rate, (batch, 2))
        self._error = self._error + dt * (command - rate)
        inner = self._gains["kp"] * self._error + self._integral
        if self.spec.rate_feedforward:
            inner = inner + command
        self._integral = self._integral + dt * self._gains["ki"] * self._error
        return self.inner.step(inner, estimate, measurement)

    # -- tuning: the wrapper's own part (gimbal_sim.control.tuning.TunableWrapper) --------
    def _own_space(self) -> dict[str, Tunable]:
        return axis_space("kp", self.spec.kp, "1/s") | axis_space("ki", self.spec.ki, "1/s²")

    def _set_own(self, values: Mapping[str, np.ndarray]) -> None:
        for gain, current in self._gains.items():
            self._gains[gain] = axis_values(gain, values, current, self._batch)

    def _own_table(self, values: Mapping[str, float]) -> dict[str, Any]:
        return spec_table(self.spec, values)
