"""The pointing (angle-hold) loop: an outer P/PI on the pointing error over a rate loop.

The rate command r of the scenario stays a rate; its integral is the pointing
reference θ_ref = ∫r dt, counted from the reset. The pointing error is
θ_ref − θ̂, θ̂ = ∫ω̂ dt being the line of sight's angle integrated from the
rate estimate the inner loop uses (about the elevation axis and the
cross-elevation axis, as the metrics' ``angle_error``). A rate loop alone lets
that error wander (every rate error integrates into it, the gyro's bias
first); the outer loop pulls it back.

Kernels: the loop's own state is :class:`PointingState`, its math
``pointing_command_row(state, row, command, rate, inner_command) -> None``
(``command``, ``rate`` (2,) in rad/s, the inner controller's rate command
written into ``inner_command`` (2,)), which :meth:`PointingController.step`
runs whatever the inner controller. Over a shipped inner controller,
``PointingController.kernel_state()`` is a :class:`PointingKernelState` (its
own state and the inner's), whose registered ``controller_row`` is
``pointing_row(state, row, command, rate, gyro, encoder, torque) -> status``
(the contract of :mod:`gimbal_sim.control.base`), calling the inner's through
``controller_row``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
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
from gimbal_sim.control.tuning import TunableWrapper, axis_space, axis_values, spec_table
from gimbal_sim.kernels import NONFINITE_CONTROLLER_INPUT, kernel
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


class PointingState(NamedTuple):
    """A :class:`PointingController`'s own live arrays after a reset, each (B, 2)."""

    kp: np.ndarray
    """k_θ (1/s)."""
    ki: np.ndarray
    """k_i (1/s²)."""
    error: np.ndarray
    """e (rad)."""
    integral: np.ndarray
    """I (rad/s)."""
    inner_command: np.ndarray
    """Room for the inner controller's command in :func:`pointing_row`."""
    dt: float
    rate_feedforward: bool


@kernel
def pointing_command_row(
    state: PointingState,
    row: int,
    command: np.ndarray,
    rate: np.ndarray,
    inner_command: np.ndarray,
) -> None:
    """r^in (2,) of gimbal ``row`` (:class:`PointingController`'s recursion)."""
    for axis in range(2):
        error = state.error[row, axis] + state.dt * (command[axis] - rate[axis])
        state.error[row, axis] = error
        inner = state.kp[row, axis] * error + state.integral[row, axis]
        if state.rate_feedforward:
            inner = inner + command[axis]
        state.integral[row, axis] += state.dt * state.ki[row, axis] * error
        inner_command[axis] = inner


@kernel(allocates=False)
def _command_rows(
    state: PointingState, command: np.ndarray, rate: np.ndarray, inner: np.ndarray
) -> None:
    for row in range(command.shape[0]):
        pointing_command_row(state, row, command[row], rate[row], inner[row])


@kernel
def pointing_clear_row(state: PointingState, row: int) -> None:
    """The loop's own state of gimbal ``row`` from rest: e = I = 0."""
    state.error[row] = 0.0
    state.integral[row] = 0.0


class PointingKernelState(NamedTuple):
    """A :class:`PointingController` over a shipped controller: its state and the inner's."""

    own: PointingState
    inner: Any


@kernel
def pointing_reads_finite(
    state: PointingKernelState,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
) -> bool:
    """The command and rate, and what the inner controller reads (the command standing
    for the inner one, finite with it)."""
    return (
        all_finite(command)
        & all_finite(rate)
        & controller_reads_finite(state.inner, command, rate, gyro, encoder)
    )


@kernel
def pointing_row(
    state: PointingKernelState,
    row: int,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
    torque: np.ndarray,
) -> int:
    """``controller_row`` of a :class:`PointingController` over a shipped controller."""
    if not pointing_reads_finite(state, command, rate, gyro, encoder):
        return NONFINITE_CONTROLLER_INPUT
    inner = state.own.inner_command[row]
    pointing_command_row(state.own, row, command, rate, inner)
    return controller_row(state.inner, row, inner, rate, gyro, encoder, torque)


@kernel
def pointing_restart_row(state: PointingKernelState, row: int) -> None:
    """Gimbal ``row`` from rest, the inner controller's too."""
    controller_restart_row(state.inner, row)
    pointing_clear_row(state.own, row)


register_kernels(PointingKernelState, pointing_row, pointing_restart_row, pointing_reads_finite)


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
        shape = (batch, 2)
        # per-gimbal gains of the same batch are kept (as RateController.set_gains)
        self._gains = {
            name: np.broadcast_to(
                gain if np.shape(gain) in ((2,), shape) else getattr(self.spec, name), shape
            ).copy()
            for name, gain in self._gains.items()
        }
        self._own = PointingState(
            self._gains["kp"],
            self._gains["ki"],
            np.zeros(shape),
            np.zeros(shape),
            np.zeros(shape),
            dt,
            self.spec.rate_feedforward,
        )

    def _restart(self, rows: np.ndarray) -> None:
        self.inner.reset(self._batch, self._dt, indices=rows)
        for row in rows:
            pointing_clear_row(self._own, row)

    def kernel_state(self) -> PointingKernelState | None:
        """Its own live arrays and the inner controller's kernel state, after a reset; None
        where the inner controller has none."""
        self._require_started()
        inner = getattr(self.inner, "kernel_state", lambda: None)()
        return None if inner is None else PointingKernelState(self._own, inner)

    @property
    def pointing_error(self) -> np.ndarray:
        """e (B, 2) in rad after the last step: θ_ref − θ̂ per axis."""
        return self._own.error.copy()

    def step(
        self, command: np.ndarray, estimate: Estimate, measurement: Measurement
    ) -> np.ndarray:
        """Torque command (B, 2) in N·m; ``command`` (B, 2) is the reference's rate (rad/s)."""
        batch, _ = self._require_started()
        command = checked_input("command", command, (batch, 2))
        rate = checked_input("estimate.rate", estimate.rate, (batch, 2))
        inner = np.empty((batch, 2))
        _command_rows(self._own, command, rate, inner)
        return self.inner.step(inner, estimate, measurement)

    # -- tuning: the wrapper's own part (gimbal_sim.control.tuning.TunableWrapper) --------
    def _own_space(self) -> dict[str, Tunable]:
        return axis_space("kp", self.spec.kp, "1/s") | axis_space("ki", self.spec.ki, "1/s²")

    def _set_own(self, values: Mapping[str, np.ndarray]) -> None:
        for gain, current in self._gains.items():
            current[...] = axis_values(gain, values, current, self._batch)

    def _own_table(self, values: Mapping[str, float]) -> dict[str, Any]:
        return spec_table(self.spec, values)
