"""The rate loop with torque compensation: PI/PID + disturbance observer + friction feed-forward.

Why one controller around the rate loop rather than wrappers around its
output: the observer's estimate and the friction feed-forward are torques
that must share the motor's limit with the PI, and the PI's anti-windup must
see the saturation of their sum. They are therefore added inside the rate
loop's clip (:meth:`RateController.step`'s ``feedforward``), and the
observer is fed the torque actually commanded, after that clip.

Kernels: the state is :class:`CompensatedRateControllerState`
(``CompensatedRateController.kernel_state()``: the rate loop's, the
observer's and the feed-forward's states, a state of no gimbals for a part
left out); the registered ``controller_row`` is
``compensated_row(state, row, command, rate, gyro, encoder, torque) -> status``
(the contract of :mod:`gimbal_sim.control.base`): ``compensated_reads_finite``,
then ``compensated_law_row`` (same arguments, no check, returns nothing), which
composes the parts' row kernels (:func:`~gimbal_sim.control.rate.rate_law_row`,
:func:`~gimbal_sim.control.dob.observer_estimate_row`, ...): one compiled
kernel serves every composition (a part left out is skipped).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from gimbal_sim.control.base import (
    ControllerBase,
    all_finite,
    checked_input,
    register_kernels,
)
from gimbal_sim.control.dob import (
    DisturbanceObserver,
    DisturbanceObserverSpec,
    DisturbanceObserverState,
    no_observer_state,
    observer_estimate_row,
    observer_record_row,
    observer_restart_row,
)
from gimbal_sim.control.friction import (
    FrictionFeedforward,
    FrictionFeedforwardSpec,
    FrictionFeedforwardState,
    feedforward_restart_row,
    feedforward_row,
    no_feedforward_state,
)
from gimbal_sim.control.rate import (
    RateController,
    RateControllerSpec,
    RateControllerState,
    rate_law_row,
    rate_reads_finite,
    rate_restart_row,
    secant_scale,
)
from gimbal_sim.control.tuning import prefixed, unprefixed
from gimbal_sim.kernels import NONFINITE_CONTROLLER_INPUT, OK, kernel
from gimbal_sim.signals import GYRO_COMPONENT, Estimate, Measurement
from gimbal_sim.tunable import Tunable, check_values
from gimbal_sim.validation import SpecError


def type_name(rate: RateControllerSpec, dob: bool, feedforward: bool) -> str:
    """The controller type of a composition: ``pi``/``pid``, then ``_dob``, then ``_ff``."""
    return (
        ("pid" if any(rate.kd) else "pi")
        + ("_dob" if dob else "")
        + ("_ff" if feedforward else "")
    )


class CompensatedRateControllerState(NamedTuple):
    """The parts' states of a :class:`CompensatedRateController`.

    A part left out is held by a state of no gimbals (``no_observer_state()``,
    ``no_feedforward_state()``) that the kernels skip: every composition then has
    one numba type, so one compiled kernel serves them all.
    """

    rate: RateControllerState
    observer: DisturbanceObserverState
    feedforward: FrictionFeedforwardState
    has_observer: bool
    has_feedforward: bool


@kernel
def compensated_reads_finite(
    state: CompensatedRateControllerState,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
) -> bool:
    """The rate loop's inputs, and the observer's rate (or gyro) and the feed-forward's
    encoders where present."""
    # & and | rather than and/or: branch-free, as all_finite
    observed = all_finite(gyro if state.observer.from_gyro else rate)
    return (
        rate_reads_finite(state.rate, command, rate, gyro, encoder)
        & (observed | (not state.has_observer))
        & (all_finite(encoder) | (not state.has_feedforward))
    )


@kernel
def compensated_row(
    state: CompensatedRateControllerState,
    row: int,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
    torque: np.ndarray,
) -> int:
    """``controller_row`` of a :class:`CompensatedRateController`."""
    if not compensated_reads_finite(state, command, rate, gyro, encoder):
        return NONFINITE_CONTROLLER_INPUT
    compensated_law_row(state, row, command, rate, gyro, encoder, torque)
    return OK


@kernel
def compensated_law_row(
    state: CompensatedRateControllerState,
    row: int,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
    torque: np.ndarray,
) -> None:
    """Steps 1 to 4 of :class:`CompensatedRateController` for gimbal ``row``, no input
    check (``torque`` holds τ_ff, then d̂, before the output)."""
    scale = secant_scale(state.rate, encoder)
    friction = (0.0, 0.0)
    if state.has_feedforward:
        feedforward_row(state.feedforward, row, encoder, torque)
        friction = (torque[0], torque[1])
    compensation = friction
    observer = state.observer
    if state.has_observer:
        omega = (
            (gyro[GYRO_COMPONENT[0]], gyro[GYRO_COMPONENT[1]])
            if observer.from_gyro
            else (rate[0], rate[1])
        )
        observer_estimate_row(observer, row, omega, torque)
        # the secant s on azimuth, 1 on elevation
        compensation = (friction[0] - scale * torque[0], friction[1] - 1.0 * torque[1])
    rate_law_row(state.rate, row, command, rate, encoder, compensation, torque)
    if state.has_observer:
        # the observer estimates what the friction feed-forward leaves, so it is
        # told the torque without it: else it would cancel the friction twice
        seen = ((torque[0] - friction[0]) / scale, (torque[1] - friction[1]) / 1.0)
        observer_record_row(observer, row, seen)


@kernel(allocates=False)
def _law_rows(
    state: CompensatedRateControllerState,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
    torque: np.ndarray,
) -> None:
    for row in range(command.shape[0]):
        compensated_law_row(
            state, row, command[row], rate[row], gyro[row], encoder[row], torque[row]
        )


@kernel
def compensated_restart_row(state: CompensatedRateControllerState, row: int) -> None:
    """Every part of gimbal ``row`` from rest."""
    rate_restart_row(state.rate, row)
    if state.has_observer:
        observer_restart_row(state.observer, row)
    if state.has_feedforward:
        feedforward_restart_row(state.feedforward, row)


register_kernels(
    CompensatedRateControllerState,
    compensated_row,
    compensated_restart_row,
    compensated_reads_finite,
)


class CompensatedRateController(ControllerBase):
    """τ = clip(τ_PI + τ_ff − d̂, ±L): the rate loop, less the observed disturbance, plus friction.

    Per tick k, with ω̂_k the rate estimate and θ_k the encoders:

    1. d̂_k from the observer (:class:`~gimbal_sim.control.dob.DisturbanceObserver`)
       on ω̂_k and the earlier commanded torques;
    2. τ_ff,k from the encoders
       (:class:`~gimbal_sim.control.friction.FrictionFeedforward`);
    3. τ_k = the rate loop's output with the feed-forward f = τ_ff,k − s·d̂_k
       inside its saturation (:class:`RateController`), s being its azimuth
       secant;
    4. the observer records (τ_k − τ_ff,k)/s.

    Observer and feed-forward together: the observer is told the torque less
    the feed-forward, so it estimates the disturbance the feed-forward leaves,
    d + τ_ff. Below the Q-filter's band the two cancel and the observer
    rejects the whole disturbance (the friction model's error included);
    above it, where the observer cannot follow (the friction's reversals),
    the feed-forward acts. Told the whole torque, the observer would cancel
    the friction a second time.

    The observer works in the rate loop's units before the secant: the
    azimuth gyro measures the cross-elevation rate ≈ cos(el)·ω_az, so the
    torque the loop commands before the secant, τ/s, is what drives that rate
    through J. On the elevation axis s = 1.

    Parameters
    ----------
    rate : RateControllerSpec
    dob : DisturbanceObserverSpec, optional
        The observer; none without it.
    feedforward : FrictionFeedforwardSpec, optional
        The friction feed-forward; none without it.
    inertia, friction, damping : pair, optional
        The scenario's design values (context keywords, see
        :mod:`gimbal_sim.control.nominal`).
    """

    def __init__(
        self,
        rate: RateControllerSpec | None = None,
        dob: DisturbanceObserverSpec | None = None,
        feedforward: FrictionFeedforwardSpec | None = None,
        *,
        inertia: Any = None,
        friction: Any = None,
        damping: Any = None,
    ) -> None:
        if dob is None and feedforward is None:
            raise SpecError("a compensated rate controller needs a dob or a friction feed-forward")
        self.rate = RateController(rate)
        self.observer = None if dob is None else DisturbanceObserver(dob, inertia, damping)
        self.feedforward = (
            None if feedforward is None else FrictionFeedforward(feedforward, friction, damping)
        )
        self.spec = self.rate.spec
        self.type = type_name(self.spec, dob is not None, feedforward is not None)

    def _parts(self) -> dict[str, Any]:
        return {k: v for k, v in (("dob", self.observer), ("friction", self.feedforward)) if v}

    def _start(self, batch: int, dt: float) -> None:
        self.rate.reset(batch, dt)
        for part in self._parts().values():
            part.start(batch, dt)

    def _restart(self, rows: np.ndarray) -> None:
        self.rate.reset(self._batch, self._dt, indices=rows)
        for part in self._parts().values():
            part.restart(rows)

    def kernel_state(self) -> CompensatedRateControllerState:
        """The parts' live arrays (module docstring); after a reset, until the next full one."""
        observer, feedforward = self.observer, self.feedforward
        return CompensatedRateControllerState(
            self.rate.kernel_state(),
            no_observer_state() if observer is None else observer.kernel_state(),
            no_feedforward_state() if feedforward is None else feedforward.kernel_state(),
            observer is not None,
            feedforward is not None,
        )

    def step(
        self, command: np.ndarray, estimate: Estimate, measurement: Measurement
    ) -> np.ndarray:
        """Torque command (B, 2) in N·m for rate ``command`` (B, 2) in rad/s."""
        batch, _ = self._require_started()
        shape = (batch, 2)
        encoder = (
            checked_input("measurement.encoder", measurement.encoder, shape)
            if self.feedforward is not None or self.spec.secant_compensation
            else np.zeros(shape)
        )
        gyro = np.zeros((batch, 3))
        if self.observer is not None and self.observer.spec.rate_source == "gyro":
            gyro = checked_input("measurement.gyro", measurement.gyro, (batch, 3))
        command = checked_input("command", command, shape)
        rate = checked_input("estimate.rate", estimate.rate, shape)
        torque = np.empty(shape)
        # the inputs are checked above, so the law runs without its own check
        _law_rows(self.kernel_state(), command, rate, gyro, encoder, torque)
        return torque

    # -- tuning (gimbal_sim.tunable) ---------------------------------------------------
    def tunable_parameters(self) -> dict[str, Tunable]:
        """The rate loop's (``kp_azimuth``, ...), then ``dob_...`` and ``friction_...``."""
        space = self.rate.tunable_parameters()
        for prefix, part in self._parts().items():
            space |= prefixed(part.tunable_parameters(), prefix)
        return space

    def set_parameters(self, values: Mapping[str, np.ndarray]) -> None:
        """Per-gimbal values (each (B,)) of :meth:`tunable_parameters`, after a reset."""
        if self._batch is None:
            raise SpecError("set_parameters before reset: the values are per gimbal")
        check_values(values, self.tunable_parameters(), self._batch)
        parts = self._parts()
        own = {k: v for k, v in values.items() if k.split("_", 1)[0] not in parts}
        self.rate.set_parameters(own)
        for prefix, part in parts.items():
            part.set_parameters(unprefixed(values, prefix), self._batch)

    def tuned_table(self, values: Mapping[str, float]) -> dict[str, Any]:
        """The ``[controller]`` table of this composition with ``values`` put in."""
        check_values(values, self.tunable_parameters(), 1)
        parts = self._parts()
        own = {k: v for k, v in values.items() if k.split("_", 1)[0] not in parts}
        table = {**self.rate.tuned_table(own), "type": self.type}
        for prefix, part in parts.items():
            table[prefix] = part.tuned_table(unprefixed(values, prefix))
        return table
