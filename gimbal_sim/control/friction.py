"""Friction feed-forward: the bearing friction the model predicts, added to the motor torque.

The bearings' Coulomb friction F_c and viscous friction b act on the joint
rate q̇, the gimbal's rate relative to the carrier (not on the inertial rate
the gyro measures): a stabilized line of sight means q̇ ≈ −(carrier rate), and
the friction reverses with the carrier's rate, twice per sway period. The
joint rate comes from the encoders, which see exactly the relative angle.

Kernels (composed by :mod:`gimbal_sim.control.compensated`), on the state
:class:`FrictionFeedforwardState` (``FrictionFeedforward.kernel_state()``):

``feedforward_row(state, row, encoder, torque) -> None``
    τ_ff (2,) written into ``torque`` from the encoders (2,), rad;
``feedforward_restart_row(state, row) -> None``
    gimbal ``row`` at rest.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from gimbal_sim.control.nominal import axis_value
from gimbal_sim.control.tuning import axis_space, axis_values, spec_table
from gimbal_sim.kernels import kernel
from gimbal_sim.tunable import Tunable, check_values
from gimbal_sim.validation import SpecError, as_float, per_axis


@dataclass(frozen=True, kw_only=True)
class FrictionFeedforwardSpec:
    """The friction model the feed-forward cancels; pairs are (azimuth, elevation).

    Attributes
    ----------
    coulomb : float, pair or None
        F_c (N·m), ≥ 0; ``None`` takes the scenario's ``friction`` (its
        model's ``frictionloss``), or the shipped model's.
    viscous : float, pair or None
        b (N·m·s/rad), ≥ 0; ``None`` takes the scenario's ``damping``, or the
        shipped model's.
    smoothing_rate : float or pair
        ω_s (rad/s) of the smooth sign tanh(q̇/ω_s), > 0: below it the
        feed-forward fades out, so that encoder steps and a joint at rest do
        not chatter the torque by ±F_c. 0.03 rad/s (1.7 °/s) by default: MuJoCo's
        friction is itself a soft constraint, smooth near zero rate, and sharper
        signs left a larger spike on `Sway`.
    lead_time : float
        t_l (s), ≥ 0: the joint rate is extrapolated this far ahead, to when
        the torque acts (see :class:`FrictionFeedforward`); 2.5 ms by default.
    """

    coulomb: float | tuple[float, float] | None = None
    viscous: float | tuple[float, float] | None = None
    smoothing_rate: float | tuple[float, float] = 0.03
    lead_time: float = 2.5e-3

    def __post_init__(self) -> None:
        for key in ("coulomb", "viscous"):
            if getattr(self, key) is not None:
                object.__setattr__(self, key, per_axis(key, getattr(self, key), minimum=0.0))
        rate = per_axis("smoothing_rate", self.smoothing_rate)
        if min(rate) <= 0:
            raise SpecError(f"smoothing_rate = {self.smoothing_rate!r} is not positive")
        object.__setattr__(self, "smoothing_rate", rate)
        lead = as_float("lead_time", self.lead_time)
        if lead < 0:
            raise SpecError(f"lead_time = {lead!r} is negative; allowed: ≥ 0")
        object.__setattr__(self, "lead_time", lead)


class FrictionFeedforwardState(NamedTuple):
    """A :class:`FrictionFeedforward`'s live arrays after a start (module docstring)."""

    coulomb: np.ndarray
    """F_c (N·m), (B, 2)."""
    smoothing_rate: np.ndarray
    """ω_s (rad/s), (B, 2)."""
    viscous: np.ndarray
    """b (N·m·s/rad), (2,)."""
    angle: np.ndarray
    """θ_{k−1} (rad), (B, 2)."""
    rate: np.ndarray
    """v_{k−1} (rad/s), (B, 2)."""
    fresh: np.ndarray
    """(B,) bool: no encoder reading yet since the restart."""
    dt: float
    lead_time: float


def no_feedforward_state() -> FrictionFeedforwardState:
    """A state of no gimbals, of the feed-forward's numba type: what a composition without
    one holds in its place (:mod:`gimbal_sim.control.compensated`)."""
    empty = np.zeros((0, 2))
    return FrictionFeedforwardState(
        empty, empty, np.zeros(2), empty, empty, np.zeros(0, dtype=bool), 1.0, 0.0
    )


@kernel
def feedforward_row(
    state: FrictionFeedforwardState, row: int, encoder: np.ndarray, torque: np.ndarray
) -> None:
    """τ_ff (2,) in N·m of gimbal ``row`` from its encoders (:class:`FrictionFeedforward`)."""
    fresh = state.fresh[row]
    state.fresh[row] = False
    for axis in range(2):
        previous = encoder[axis] if fresh else state.angle[row, axis]
        rate = (encoder[axis] - previous) / state.dt
        predicted = rate + (state.lead_time / state.dt) * (rate - state.rate[row, axis])
        state.angle[row, axis] = encoder[axis]
        state.rate[row, axis] = rate
        torque[axis] = (
            state.coulomb[row, axis] * math.tanh(predicted / state.smoothing_rate[row, axis])
            + state.viscous[axis] * predicted
        )


@kernel(allocates=False)
def _feedforward_rows(
    state: FrictionFeedforwardState, encoder: np.ndarray, torque: np.ndarray
) -> None:
    for row in range(encoder.shape[0]):
        feedforward_row(state, row, encoder[row], torque[row])


@kernel
def feedforward_restart_row(state: FrictionFeedforwardState, row: int) -> None:
    """Gimbal ``row`` at rest: v₋₁ = 0 and θ₋₁ = the next reading."""
    state.rate[row] = 0.0
    state.fresh[row] = True


class FrictionFeedforward:
    """τ_ff = F_c·tanh(q̂̇/ω_s) + b·q̂̇ per axis, from the encoders, for B gimbals.

    With θ_k the encoder angle at tick k and T the period, the joint rate is
    the backward difference v_k = (θ_k − θ_{k−1})/T, the mean rate between the
    last two samples (centred 1.5 ticks before the torque starts to act, 2
    ticks with the motor's lag). It is extrapolated linearly by t_l:

    .. math::

        \\hat{\\dot q}_k = v_k + \\frac{t_l}{T}(v_k - v_{k-1}),\\qquad
        \\tau_{\\mathrm{ff},k} = F_c \\tanh(\\hat{\\dot q}_k/\\omega_s) + b\\,\\hat{\\dot q}_k .

    At a reset θ₋₁ = θ₀ and v₋₁ = 0 (the joint starts at rest). Exact
    encoders (the shipped sensors') make the differences noise-free; an
    encoder step δ gives rate steps δ/T, which ω_s should exceed.

    Parameters
    ----------
    spec : FrictionFeedforwardSpec
    friction, damping : pair, optional
        The scenario's design values (context keywords), used where the spec
        gives none.
    """

    def __init__(
        self,
        spec: FrictionFeedforwardSpec | None = None,
        friction: Any = None,
        damping: Any = None,
    ) -> None:
        self.spec = spec or FrictionFeedforwardSpec()
        # the built values (2,), which the tuning space is about, and the running ones
        self._built = {
            "coulomb": axis_value("friction", self.spec.coulomb, friction),
            "smoothing_rate": np.array(self.spec.smoothing_rate),
        }
        self._values = dict(self._built)
        self._viscous = axis_value("damping", self.spec.viscous, damping)

    def start(self, batch: int, dt: float) -> None:
        """Start ``batch`` gimbals at rest, period ``dt`` (s).

        Per-gimbal values set for a batch of this size are kept; else the built ones.
        """
        shape = (batch, 2)
        self._values = {
            name: np.broadcast_to(
                value if np.shape(value) in ((2,), shape) else self._built[name], shape
            ).copy()
            for name, value in self._values.items()
        }
        self._state = FrictionFeedforwardState(
            self._values["coulomb"],
            self._values["smoothing_rate"],
            self._viscous,
            np.zeros(shape),
            np.zeros(shape),
            np.ones(batch, dtype=bool),
            dt,
            self.spec.lead_time,
        )

    def kernel_state(self) -> FrictionFeedforwardState:
        """The live arrays (module docstring), valid until the next start."""
        return self._state

    def restart(self, rows: np.ndarray) -> None:
        """Restart the gimbals ``rows`` at rest."""
        for row in rows:
            feedforward_restart_row(self._state, row)

    def torque(self, encoder: np.ndarray) -> np.ndarray:
        """τ_ff (B, 2) in N·m from this tick's encoder angles (B, 2), rad."""
        out = np.empty(encoder.shape)
        _feedforward_rows(self._state, np.asarray(encoder, dtype=float), out)
        return out

    # -- tuning (gimbal_sim.tunable) ---------------------------------------------------
    def tunable_parameters(self) -> dict[str, Tunable]:
        """``coulomb_{axis}`` (N·m) and ``smoothing_rate_{axis}`` (rad/s), on log scales."""
        return axis_space("coulomb", self._built["coulomb"], "N·m") | axis_space(
            "smoothing_rate", self._built["smoothing_rate"], "rad/s"
        )

    def set_parameters(self, values: Mapping[str, np.ndarray], batch: int) -> None:
        """Per-gimbal values (each (B,)) of :meth:`tunable_parameters`."""
        arrays = check_values(values, self.tunable_parameters(), batch)
        for name, current in self._values.items():
            current[...] = axis_values(name, arrays, current, batch)

    def tuned_table(self, values: Mapping[str, float]) -> dict[str, Any]:
        """The ``friction`` table of this spec with ``values`` put in (F_c as resolved)."""
        check_values(values, self.tunable_parameters(), 1)
        coulomb = tuple(float(v) for v in self._built["coulomb"])
        return spec_table(replace(self.spec, coulomb=coulomb), values)
