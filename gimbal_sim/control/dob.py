"""The disturbance observer (DOB): an estimate of the torque the axis gets besides the motor's.

Per axis, the nominal plant is J·ω̇ + b·ω = τ + d: the motor torque τ and a
disturbance torque d (bearing friction, cable spring, imbalance, the carrier's
drag; everything the nominal model leaves out). The observer inverts the
nominal plant through a low-pass Q-filter,

.. math::

    \\hat d = Q(s)\\,\\big[(J s + b)\\,\\hat\\omega - \\tau\\big],\\qquad
    Q(s) = \\frac{1}{(\\tau_q s + 1)^n},\\ \\tau_q = \\frac{1}{2\\pi f_q},

from a rate ω̂ (the axis gyro's, or the filter's estimate) and the torque
already commanded;
:class:`~gimbal_sim.control.compensated.CompensatedRateController` subtracts d̂
from the rate loop's torque. Below f_q the axis then behaves as the nominal
J s + b whatever the disturbance (a disturbance reaches the rate as
(1 − Q)·d); above it the observer hands over to the rate loop. The order
n ≥ 2 makes Q·(J s + b) strictly proper: the observer never differentiates
the rate noise without limit. (The sign: d̂ estimates the torque acting on
the axis, J ω̇ + b ω − τ, and the controller subtracts it.)

Kernels (composed by :mod:`gimbal_sim.control.compensated`), on the state
:class:`DisturbanceObserverState` (``DisturbanceObserver.kernel_state()``):

``observer_estimate_row(state, row, rate, estimate) -> None``
    d̂ (2,) written into ``estimate`` from the observer's rate ω̂ (a pair of
    floats, rad/s: the gyro's or the estimate's, as ``state.from_gyro`` says);
``observer_record_row(state, row, torque) -> None``
    the torque (a pair of floats, N·m) commanded this tick;
``observer_restart_row(state, row) -> None``
    zero state for gimbal ``row``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from gimbal_sim.control.nominal import axis_value
from gimbal_sim.control.tuning import axis_space, axis_values, spec_table
from gimbal_sim.kernels import kernel
from gimbal_sim.tunable import Tunable, check_values
from gimbal_sim.validation import SpecError, per_axis, require_choice, require_int

RATE_SOURCES = ("estimate", "gyro")

BANDWIDTH_BOUNDS_HZ = (1.0, 250.0)
"""Where a tuner searches f_q: up to a quarter of the shipped 1 kHz control rate."""


@dataclass(frozen=True, kw_only=True)
class DisturbanceObserverSpec:
    """The Q-filter and nominal plant of a disturbance observer; pairs are (azimuth, elevation).

    Attributes
    ----------
    bandwidth_hz : float or pair
        f_q (Hz), the corner of each of Q's n first-order sections, > 0 and
        below the Nyquist rate 1/(2T). 80 Hz by default: well above the rate
        loop's 25 Hz crossover, low enough that the loop's 1.5-tick delay
        costs the observer little phase at f_q.
    order : int
        n, 2 to 4 (2 by default).
    torque_delay : int
        Ticks (≥ 0) by which the torque path lags the previous command
        (see :class:`DisturbanceObserver`); 1 matches the shipped loop.
    rate_source : str
        The rate ω̂ the observer differentiates: ``"gyro"`` (default, the raw
        axis gyro rates) or ``"estimate"`` (the filter's, as the rate loop
        uses). Why the gyro: a filter that smooths the rate costs the observer
        the phase it needs above the rate loop's crossover; the Kalman
        filter's estimate lags the gyro by 20° at 30 Hz, and on `Sway` an
        observer on it is unstable from f_q ≈ 50 Hz. With the pass-through
        filter the two are the same.
    inertia : float, pair or None
        J (kg·m²); ``None`` takes the scenario's ``inertia`` (its model's
        design value), or the shipped model's.
    damping : float, pair or None
        b (N·m·s/rad), the viscous friction of the nominal plant; ``None``
        takes the scenario's ``damping``, or the shipped model's.
    """

    bandwidth_hz: float | tuple[float, float] = 80.0
    order: int = 2
    torque_delay: int = 1
    rate_source: str = "gyro"
    inertia: float | tuple[float, float] | None = None
    damping: float | tuple[float, float] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "bandwidth_hz", per_axis("bandwidth_hz", self.bandwidth_hz))
        if min(self.bandwidth_hz) <= 0:
            raise SpecError(f"bandwidth_hz = {self.bandwidth_hz!r} is not positive")
        require_int("order", self.order, 2, 4)
        require_int("torque_delay", self.torque_delay, 0, 10)
        require_choice("rate_source", self.rate_source, RATE_SOURCES)
        for key in ("inertia", "damping"):
            if getattr(self, key) is not None:
                object.__setattr__(self, key, per_axis(key, getattr(self, key), minimum=0.0))
        if self.inertia is not None and min(self.inertia) <= 0:
            raise SpecError(f"inertia = {self.inertia!r} is not positive")


def _times_linear(poly: np.ndarray, lead: np.ndarray, constant: np.ndarray) -> np.ndarray:
    """Coefficients (highest power first, last axis) of poly(z)·(lead·z + constant)."""
    pad = np.zeros((*poly.shape[:-1], 1))
    return np.concatenate([poly * lead[..., None], pad], -1) + np.concatenate(
        [pad, poly * constant[..., None]], -1
    )


def observer_coefficients(
    bandwidth_hz: np.ndarray, inertia: np.ndarray, damping: np.ndarray, order: int, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tustin (bilinear, no prewarping) coefficients of Q(z) and of Q·(J s + b)(z).

    With s = (2/T)(z − 1)/(z + 1) and c = 2τ_q/T, multiplying through by (z + 1)ⁿ,

    .. math::

        Q(z) = \\frac{(z + 1)^n}{((1 + c) z + 1 - c)^n},\\qquad
        Q(J s + b)(z) = \\frac{((2J/T + b) z + b - 2J/T)\\,(z + 1)^{n-1}}
                            {((1 + c) z + 1 - c)^n}.

    Both keep their DC gains (1 and b). At f_q = 100 Hz and T = 1 ms the
    bilinear map moves the corner by tan(π f_q T)/(π f_q T) − 1 = 3 %.
    Arrays broadcast elementwise (the last axis of the inputs is the gimbal
    axis); returns ``(torque_numerator, rate_numerator, denominator)``, each
    shaped (..., n + 1), highest power of z first, normalized so that the
    denominator's first coefficient is 1.
    """
    c = 2.0 / (2.0 * math.pi * bandwidth_hz) / dt
    one = np.ones_like(c)
    denominator = np.ones((*c.shape, 1))
    binomial = np.ones((*c.shape, 1))
    for _ in range(order):
        denominator = _times_linear(denominator, 1.0 + c, 1.0 - c)
    for _ in range(order - 1):
        binomial = _times_linear(binomial, one, one)
    derivative = 2.0 * inertia / dt
    rate = _times_linear(binomial, derivative + damping, damping - derivative)
    torque = _times_linear(binomial, one, one)
    lead = denominator[..., :1]
    return torque / lead, rate / lead, denominator / lead


class DisturbanceObserverState(NamedTuple):
    """A :class:`DisturbanceObserver`'s live arrays after a start (module docstring)."""

    torque_numerator: np.ndarray
    """βᵤ, (B, 2, n + 1)."""
    rate_numerator: np.ndarray
    """β_ω, (B, 2, n + 1)."""
    denominator: np.ndarray
    """α, (B, 2, n + 1), α₀ = 1."""
    state: np.ndarray
    """The direct form II transposed states, (B, 2, n)."""
    torques: np.ndarray
    """u_{k−1}, ..., u_{k−1−D}, (B, 2, D + 1)."""
    from_gyro: bool
    """Whether ω̂ is the gyro's (``rate_source = "gyro"``) or the estimate's."""


def no_observer_state() -> DisturbanceObserverState:
    """A state of no gimbals, of the observer's numba type: what a composition without an
    observer holds in its place (:mod:`gimbal_sim.control.compensated`)."""
    empty = np.zeros((0, 2, 1))
    return DisturbanceObserverState(empty, empty, empty, empty, empty, False)


@kernel
def observer_estimate_row(
    state: DisturbanceObserverState,
    row: int,
    rate: tuple[float, float],
    estimate: np.ndarray,
) -> None:
    """d̂ (2,) in N·m of gimbal ``row`` from ω̂ (rad/s), :class:`DisturbanceObserver`'s
    recursion."""
    n = state.state.shape[2]
    bu, bw, a, s = state.torque_numerator, state.rate_numerator, state.denominator, state.state
    for axis in range(2):
        omega = rate[axis]
        torque = state.torques[row, axis, -1]
        out = bw[row, axis, 0] * omega - bu[row, axis, 0] * torque + s[row, axis, 0]
        for i in range(n):
            following = s[row, axis, i + 1] if i + 1 < n else 0.0
            s[row, axis, i] = (
                bw[row, axis, i + 1] * omega
                - bu[row, axis, i + 1] * torque
                - a[row, axis, i + 1] * out
                + following
            )
        estimate[axis] = out


@kernel
def observer_record_row(
    state: DisturbanceObserverState, row: int, torque: tuple[float, float]
) -> None:
    """Push this tick's commanded torque (N·m) into gimbal ``row``'s delay line."""
    torques = state.torques
    for axis in range(2):
        for k in range(torques.shape[2] - 1, 0, -1):
            torques[row, axis, k] = torques[row, axis, k - 1]
        torques[row, axis, 0] = torque[axis]


@kernel(allocates=False)
def _estimate_rows(
    state: DisturbanceObserverState, rate: np.ndarray, estimate: np.ndarray
) -> None:
    for row in range(rate.shape[0]):
        observer_estimate_row(state, row, (rate[row, 0], rate[row, 1]), estimate[row])


@kernel(allocates=False)
def _record_rows(state: DisturbanceObserverState, torque: np.ndarray) -> None:
    for row in range(torque.shape[0]):
        observer_record_row(state, row, (torque[row, 0], torque[row, 1]))


@kernel
def observer_restart_row(state: DisturbanceObserverState, row: int) -> None:
    """Gimbal ``row`` from rest: zero states and torques."""
    state.state[row] = 0.0
    state.torques[row] = 0.0


class DisturbanceObserver:
    """The DOB of the module docstring, for B gimbals, discretized with period T.

    Per axis, with the coefficients of :func:`observer_coefficients`
    (numerators βᵤ, β_ω, denominator α, α₀ = 1) and the torque path lagging
    the previous command by D ticks (``torque_delay``),

    .. math::

        \\hat D(z) = \\frac{\\beta_\\omega(z)\\,\\hat\\Omega(z)
                    - z^{-1-D}\\beta_u(z)\\,U(z)}{\\alpha(z)},

    u_k being the torque the controller commanded at tick k. Why the lag: the
    rate measured at tick k is the state at the start of the tick's physics
    step, which the torque commanded at tick k − 2 drove (it acts during the
    tick after the one it was computed in); the Tustin derivative of ω̂ at k
    spans ticks k − 1 to k, so the torque of the same interval is u_{k−1−D}
    with D = 1. The recursion is a direct form II transposed with n states
    per axis, elementwise over the batch (no product mixes gimbals), from
    zero initial conditions at a reset: with d̂ = y,

    .. math::

        y_k = \\beta_{\\omega,0}\\hat\\omega_k - \\beta_{u,0} u_{k-1-D} + s_{0,k},\\qquad
        s_{i,k+1} = \\beta_{\\omega,i+1}\\hat\\omega_k - \\beta_{u,i+1} u_{k-1-D}
                    - \\alpha_{i+1} y_k + s_{i+1,k}

    (s_n = 0), in :func:`observer_estimate_row`.

    Parameters
    ----------
    spec : DisturbanceObserverSpec
    inertia, damping : pair, optional
        The scenario's design values (context keywords), used where the spec
        gives none.
    """

    def __init__(
        self,
        spec: DisturbanceObserverSpec | None = None,
        inertia: Any = None,
        damping: Any = None,
    ) -> None:
        self.spec = spec or DisturbanceObserverSpec()
        self.inertia = axis_value("inertia", self.spec.inertia, inertia)
        self.damping = axis_value("damping", self.spec.damping, damping)
        self._bandwidth = np.array(self.spec.bandwidth_hz)

    def start(self, batch: int, dt: float) -> None:
        """Zero state for ``batch`` gimbals at period ``dt`` (s); refuses f_q ≥ 1/(2T)."""
        nyquist = 0.5 / dt
        if np.any(np.asarray(self.spec.bandwidth_hz) >= nyquist):
            raise SpecError(
                f"dob bandwidth_hz = {list(self.spec.bandwidth_hz)} with dt = {dt} s; "
                f"allowed: below the Nyquist rate {nyquist:g} Hz"
            )
        self._dt = dt
        self._bandwidth = np.array(self.spec.bandwidth_hz)
        n, delay = self.spec.order, self.spec.torque_delay
        coefficients = [np.empty((batch, 2, n + 1)) for _ in range(3)]
        self._state = DisturbanceObserverState(
            *coefficients,
            np.zeros((batch, 2, n)),
            np.zeros((batch, 2, delay + 1)),
            self.spec.rate_source == "gyro",
        )
        self._design()

    def _design(self) -> None:
        """The coefficients of the current f_q, written into the live arrays."""
        designed = observer_coefficients(
            self._bandwidth, self.inertia, self.damping, self.spec.order, self._dt
        )
        for live, value in zip(self._state[:3], designed, strict=True):
            live[...] = value

    def kernel_state(self) -> DisturbanceObserverState:
        """The live arrays (module docstring), valid until the next start."""
        return self._state

    def restart(self, rows: np.ndarray) -> None:
        """Zero the state of the gimbals ``rows``."""
        for row in rows:
            observer_restart_row(self._state, row)

    def estimate(self, rate: np.ndarray) -> np.ndarray:
        """d̂ (B, 2) in N·m from this tick's observer rate ω̂ (B, 2), rad/s."""
        out = np.empty(rate.shape)
        _estimate_rows(self._state, np.asarray(rate, dtype=float), out)
        return out

    def record(self, torque: np.ndarray) -> None:
        """The torque (B, 2) in N·m commanded this tick (after its saturation)."""
        _record_rows(self._state, np.asarray(torque, dtype=float))

    # -- tuning (gimbal_sim.tunable) ---------------------------------------------------
    def tunable_parameters(self) -> dict[str, Tunable]:
        """``bandwidth_hz_azimuth``, ``bandwidth_hz_elevation``: f_q on a log scale (Hz)."""
        return axis_space("bandwidth_hz", self.spec.bandwidth_hz, "Hz", bounds=BANDWIDTH_BOUNDS_HZ)

    def set_parameters(self, values: Mapping[str, np.ndarray], batch: int) -> None:
        """Per-gimbal f_q (each (B,)), after a start; the state is kept."""
        arrays = check_values(values, self.tunable_parameters(), batch)
        bandwidth = axis_values("bandwidth_hz", arrays, self._bandwidth, batch)
        if np.any(bandwidth >= 0.5 / self._dt):
            raise SpecError(f"dob bandwidth_hz reaches the Nyquist rate {0.5 / self._dt:g} Hz")
        self._bandwidth = bandwidth
        self._design()

    def tuned_table(self, values: Mapping[str, float]) -> dict[str, Any]:
        """The ``dob`` table of this spec with ``values`` put in."""
        check_values(values, self.tunable_parameters(), 1)
        return spec_table(self.spec, values)
