"""The rate loop with torque compensation: PI/PID + disturbance observer + friction feed-forward.

Why one controller around the rate loop rather than wrappers around its
output: the observer's estimate and the friction feed-forward are torques
that must share the motor's limit with the PI, and the PI's anti-windup must
see the saturation of their sum. They are therefore added inside the rate
loop's clip (:meth:`RateController.step`'s ``feedforward``), and the
observer is fed the torque actually commanded, after that clip.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from gimbal_sim.control.base import ControllerBase, checked_input
from gimbal_sim.control.dob import DisturbanceObserver, DisturbanceObserverSpec
from gimbal_sim.control.friction import FrictionFeedforward, FrictionFeedforwardSpec
from gimbal_sim.control.rate import RateController, RateControllerSpec
from gimbal_sim.control.tuning import prefixed, unprefixed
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

    def step(
        self, command: np.ndarray, estimate: Estimate, measurement: Measurement
    ) -> np.ndarray:
        """Torque command (B, 2) in N·m for rate ``command`` (B, 2) in rad/s."""
        batch, _ = self._require_started()
        scale = self.rate.output_scale(measurement)
        friction = np.zeros((batch, 2))
        if self.feedforward is not None:
            encoder = checked_input("measurement.encoder", measurement.encoder, (batch, 2))
            friction = self.feedforward.torque(encoder)
        feedforward = friction
        if self.observer is not None:
            rate = (
                checked_input("estimate.rate", estimate.rate, (batch, 2))
                if self.observer.spec.rate_source == "estimate"
                else checked_input("measurement.gyro", measurement.gyro, (batch, 3))[
                    :, GYRO_COMPONENT
                ]
            )
            feedforward = friction - scale * self.observer.estimate(rate)
        torque = self.rate.step(command, estimate, measurement, feedforward)
        if self.observer is not None:
            # the observer estimates what the friction feed-forward leaves, so it is
            # told the torque without it: else it would cancel the friction twice
            self.observer.record((torque - friction) / scale)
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
