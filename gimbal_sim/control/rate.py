"""The rate loop: a per-axis PI/PID on the estimated rate.

:class:`RateController` has output saturation, anti-windup, a filtered
derivative and sec(elevation) compensation of the azimuth loop; it takes an
optional torque ``feedforward`` inside its saturation, which is how the
disturbance observer and the friction feed-forward
(:mod:`gimbal_sim.control.compensated`) join it.

Kernels (the contract of :mod:`gimbal_sim.control.base`): the state is
:class:`RateControllerState` (``RateController.kernel_state()``); the law of
one row is

``rate_law_row(state, row, command, rate, encoder, feedforward, torque) -> None``
    ``command``, ``rate``, ``encoder`` (2,) and ``feedforward`` a pair of
    floats (N·m), ``torque`` (2,) written; no input check (see
    :meth:`RateController.step` for the math),

which :meth:`RateController.step` runs through ``rate_law_rows`` and which
``rate_row(state, row, command, rate, gyro, encoder, torque) -> status`` (the
registered ``controller_row``) runs with no feed-forward after
``rate_reads_finite``. ``secant_scale(state, encoder) -> float`` is the
azimuth's secant sₖ (1 without compensation).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

import numpy as np

from gimbal_sim.control.base import (
    ControllerBase,
    all_finite,
    checked_input,
    register_kernels,
    restart_rows,
)
from gimbal_sim.control.tuning import TUNING_SPAN, axis_space, axis_values
from gimbal_sim.kernels import NONFINITE_CONTROLLER_INPUT, OK, kernel
from gimbal_sim.signals import AXES, Estimate, Measurement
from gimbal_sim.tunable import Tunable, check_values
from gimbal_sim.units import DEG
from gimbal_sim.validation import (
    SpecError,
    as_float,
    per_axis,
    require_bool,
    require_choice,
    require_finite_array,
    require_positive,
    require_shape,
)

ANTI_WINDUP = ("back_calculation", "conditional", "none")
"""The anti-windup modes of :class:`RateControllerSpec` (the one list of their names)."""

ANTI_WINDUP_CODES = {name: code for code, name in enumerate(ANTI_WINDUP)}
"""Anti-windup mode → the integer a compiled kernel takes for it (its index in
:data:`ANTI_WINDUP`)."""
DERIVATIVE_ON = ("measurement", "error")


@dataclass(frozen=True, kw_only=True)
class RateControllerSpec:
    """Per-axis PI/PID rate controller; every gain is a scalar or a pair (azimuth, elevation).

    The defaults are tuned for the shipped ``gimbal.xml``, whose axis inertias
    are J = (1.11e-2, 2.89e-3) kg·m²: kp = J·ωc puts the crossover near
    ωc = 2π·25 rad/s, ki = kp·ωc/5 the integral corner a fifth of the way
    below it (phase margin ≈ 55° with the loop's one-sample delay and the
    motor lag). Retune them for another model.

    Attributes
    ----------
    kp : float or pair
        Proportional gain (N·m·s/rad), ≥ 0.
    ki : float or pair
        Integral gain (N·m/rad), ≥ 0.
    kd : float or pair
        Derivative gain (N·m·s²/rad), ≥ 0. 0 makes a PI.
    derivative_time_constant : float or pair
        τ (s) of the derivative's first-order filter, ≥ 0.
    derivative_on : str
        ``"measurement"`` (default: differentiate −rate, no kick on a command
        step) or ``"error"``.
    output_limit : float or pair
        Torque limit L (N·m), > 0; the output is clipped to [−L, L].
    anti_windup : str
        ``"back_calculation"`` (default), ``"conditional"`` (freeze the
        integral while saturated and the error pushes further into
        saturation) or ``"none"``.
    tracking_gain : float, pair or None
        Back-calculation gain kₜ = 1/Tₜ (1/s), > 0; ``None`` takes
        Tₜ = Tᵢ = kp/ki (Åström & Hägglund's rule for a PI), which needs kp > 0.
    secant_compensation : bool
        Scale the azimuth torque by 1/cos(elevation) (see :class:`RateController`).
    secant_elevation_limit : float
        |elevation| is clamped to this (rad) in the secant, 0 < limit < π/2;
        80° by default, where the gain is 5.76. TOML may give
        ``secant_elevation_limit_deg``.
    """

    kp: float | tuple[float, float] = (1.74, 0.454)
    ki: float | tuple[float, float] = (54.7, 14.3)
    kd: float | tuple[float, float] = 0.0
    derivative_time_constant: float | tuple[float, float] = 1e-3
    derivative_on: str = "measurement"
    output_limit: float | tuple[float, float] = 1.0
    anti_windup: str = "back_calculation"
    tracking_gain: float | tuple[float, float] | None = None
    secant_compensation: bool = True
    secant_elevation_limit: float = 80.0 * DEG

    def __post_init__(self) -> None:
        for key in ("kp", "ki", "kd", "derivative_time_constant", "output_limit"):
            value = per_axis(key, getattr(self, key))
            if any(v < 0 for v in value):
                raise SpecError(f"{key} = {getattr(self, key)!r} is negative; allowed: ≥ 0")
            object.__setattr__(self, key, value)
        require_positive("output_limit", self.output_limit)
        require_choice("derivative_on", self.derivative_on, DERIVATIVE_ON)
        require_choice("anti_windup", self.anti_windup, ANTI_WINDUP)
        require_bool("secant_compensation", self.secant_compensation)
        limit = as_float("secant_elevation_limit", self.secant_elevation_limit)
        if not 0 < limit < math.pi / 2:
            raise SpecError(
                f"secant_elevation_limit = {limit!r} is outside the allowed range (0, π/2) rad"
            )
        object.__setattr__(self, "secant_elevation_limit", limit)
        if self.tracking_gain is not None:
            object.__setattr__(
                self, "tracking_gain", per_axis("tracking_gain", self.tracking_gain)
            )
            require_positive("tracking_gain", self.tracking_gain)
        elif self.anti_windup == "back_calculation" and any(
            p == 0 < i for p, i in zip(self.kp, self.ki, strict=True)
        ):
            raise SpecError(
                f"tracking_gain = None takes ki/kp, undefined for kp = {self.kp!r}; "
                "give tracking_gain (1/s) > 0"
            )

    def effective_tracking_gain(self) -> np.ndarray:
        """The back-calculation gain kₜ per axis (1/s)."""
        if self.tracking_gain is not None:
            return np.array(self.tracking_gain)
        kp, ki = np.array(self.kp), np.array(self.ki)
        return np.divide(ki, kp, out=np.zeros(2), where=kp > 0)


class RateControllerState(NamedTuple):
    """A :class:`RateController`'s live arrays after a reset (kernels in the module docstring).

    Gains and states are (B, 2), the per-axis constants (2,); the scalars are
    fixed until the next full reset.
    """

    kp: np.ndarray
    ki: np.ndarray
    tracking_gain: np.ndarray
    """kₜ (1/s)."""
    derivative_gain: np.ndarray
    """k_d/(τ + T) (N·m·s/rad)."""
    decay: np.ndarray
    """τ/(τ + T), (2,)."""
    limit: np.ndarray
    """L (N·m), (2,)."""
    integral: np.ndarray
    derivative: np.ndarray
    previous: np.ndarray
    """x₋₁, the derivative's last input."""
    dt: float
    anti_windup: int
    """The index of the mode in :data:`ANTI_WINDUP`."""
    derivative_on_error: bool
    secant_limit: float
    """The clamp of |elevation| in the secant (rad); 0 without secant compensation."""


@kernel
def secant_scale(state: RateControllerState, encoder: np.ndarray) -> float:
    """sₖ = 1/cos(clip(el, ±limit)) from the encoders (2,); 1 without secant compensation."""
    limit = state.secant_limit
    if limit == 0.0:
        return 1.0
    return 1.0 / math.cos(min(max(encoder[1], -limit), limit))


@kernel
def rate_law_row(
    state: RateControllerState,
    row: int,
    command: np.ndarray,
    rate: np.ndarray,
    encoder: np.ndarray,
    feedforward: tuple[float, float],
    torque: np.ndarray,
) -> None:
    """One tick of :class:`RateController`'s law for gimbal ``row`` (its docstring's math)."""
    scale = secant_scale(state, encoder)
    for axis in range(2):
        # the secant acts on azimuth only: s = 1 on elevation (x/1 and x·1 are exact)
        s = scale if axis == 0 else 1.0
        error = command[axis] - rate[axis]
        signal = error if state.derivative_on_error else -rate[axis]
        derivative = state.decay[axis] * state.derivative[row, axis] + state.derivative_gain[
            row, axis
        ] * (signal - state.previous[row, axis])
        state.derivative[row, axis] = derivative
        state.previous[row, axis] = signal
        unsaturated = (
            state.kp[row, axis] * error + state.integral[row, axis] + derivative
        ) + feedforward[axis] / s
        bound = state.limit[axis] / s
        output = min(max(unsaturated, -bound), bound)
        ki = state.ki[row, axis]
        if state.anti_windup == 0:  # back-calculation
            state.integral[row, axis] += state.dt * (
                ki * error + state.tracking_gain[row, axis] * (output - unsaturated)
            )
        elif state.anti_windup == 1:  # conditional
            if not (output != unsaturated and error * unsaturated > 0):
                state.integral[row, axis] += state.dt * ki * error
        else:
            state.integral[row, axis] += state.dt * ki * error
        torque[axis] = output * s


@kernel(allocates=False)
def rate_law_rows(
    state: RateControllerState,
    command: np.ndarray,
    rate: np.ndarray,
    encoder: np.ndarray,
    feedforward: np.ndarray,
    torque: np.ndarray,
) -> None:
    """:func:`rate_law_row` for every row of the (B, 2) arrays."""
    for row in range(command.shape[0]):
        pair = (feedforward[row, 0], feedforward[row, 1])
        rate_law_row(state, row, command[row], rate[row], encoder[row], pair, torque[row])


@kernel
def rate_reads_finite(
    state: RateControllerState,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
) -> bool:
    """Whether the command, the rate estimate and (with the secant) the elevation are finite."""
    # & rather than and/or: branch-free, as all_finite
    elevation = math.isfinite(encoder[1]) | (state.secant_limit == 0.0)
    return all_finite(command) & all_finite(rate) & elevation


@kernel
def rate_row(
    state: RateControllerState,
    row: int,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
    torque: np.ndarray,
) -> int:
    """``controller_row`` of a :class:`RateController` (no feed-forward)."""
    if not rate_reads_finite(state, command, rate, gyro, encoder):
        return NONFINITE_CONTROLLER_INPUT
    rate_law_row(state, row, command, rate, encoder, (0.0, 0.0), torque)
    return OK


@kernel
def rate_restart_row(state: RateControllerState, row: int) -> None:
    """Gimbal ``row`` from rest: I = D = x₋₁ = 0."""
    for axis in range(2):
        state.integral[row, axis] = 0.0
        state.derivative[row, axis] = 0.0
        state.previous[row, axis] = 0.0


register_kernels(RateControllerState, rate_row, rate_restart_row, rate_reads_finite)


class RateController(ControllerBase):
    """Per-axis PI/PID on the estimated rate, batch-first.

    Per axis, with error e = command − ``estimate.rate``, the continuous law is
    u = kp e + ki ∫e dt + kd·s/(τs + 1)·x, x = e or −rate. It is discretized
    with period T (set at reset) as

    .. math::

        U(z) = k_p E(z) + \\frac{k_i T}{z - 1} E(z)
               + \\frac{k_d (z - 1)}{(\\tau + T) z - \\tau} X(z),

    i.e. forward Euler for the integral (the integral at tick k uses errors
    up to k − 1, so the anti-windup has no algebraic loop) and backward
    Euler for the filtered derivative (stable for every τ ≥ 0; τ = 0 is a
    plain backward difference). As recursions, with I and D the states:

    .. math::

        D_k = \\frac{\\tau}{\\tau + T} D_{k-1} + \\frac{k_d}{\\tau + T}(x_k - x_{k-1}),\\qquad
        v_k = k_p e_k + I_k + D_k,\\qquad u_k = \\mathrm{clip}(v_k, \\pm L_k),

    and for the integral

    - back-calculation: I_{k+1} = I_k + T (k_i e_k + k_t (u_k − v_k));
    - conditional: I_{k+1} = I_k + T k_i e_k unless u_k ≠ v_k and e_k v_k > 0;
    - none: I_{k+1} = I_k + T k_i e_k.

    A reset starts from rest: I = D = 0 and x₋₁ = 0 (zero initial conditions,
    as :func:`scipy.signal.lfilter`).

    Secant compensation: the azimuth gyro (IMU z) measures the
    cross-elevation rate ω_az·cos(el) + ..., so the azimuth torque's effect on
    the controlled rate falls as cos(el). With
    sₖ = 1/cos(clip(el, ±``secant_elevation_limit``)), el = the elevation
    encoder, the azimuth output is sₖ·u and its clip applies to the torque:
    Lₖ = L/sₖ in the recursion above, so the torque stays within ±L and the
    anti-windup sees the saturation that really happens.

    Inputs are checked every step: a NaN or infinite command, rate estimate
    or elevation encoder raises :class:`NonFiniteInputError` naming the batch
    elements. The law itself is :func:`rate_law_row`, one gimbal at a time.
    """

    def __init__(self, spec: RateControllerSpec | None = None) -> None:
        self.spec = spec or RateControllerSpec()
        s = self.spec
        self._kp, self._ki, self._kd = np.array(s.kp), np.array(s.ki), np.array(s.kd)
        self._tau, self._limit = np.array(s.derivative_time_constant), np.array(s.output_limit)
        self._kt = s.effective_tracking_gain()

    def _start(self, batch: int, dt: float) -> None:
        shape, s = (batch, 2), self.spec
        if self._kp.shape != shape:
            # the spec's gains, or per-gimbal ones of another batch: the spec's, per gimbal
            gains = (s.kp, s.ki, s.kd, s.effective_tracking_gain())
            self._kp, self._ki, self._kd, self._kt = (
                np.broadcast_to(np.array(g, dtype=float), shape).copy() for g in gains
            )
        if self.spec.anti_windup == "back_calculation" and np.any(self._kt * dt > 1):
            source = (
                f"tracking_gain = {list(self.spec.tracking_gain)}"
                if self.spec.tracking_gain is not None
                else f"ki/kp (ki = {list(self.spec.ki)}, kp = {list(self.spec.kp)})"
            )
            raise SpecError(
                f"tracking gain {self._kt.max(axis=0).tolist()} 1/s from {source} "
                f"with dt = {dt} s gives "
                "kt·dt > 1, an oscillating back-calculation; allowed: tracking_gain ≤ 1/dt"
            )
        self._integral = np.zeros(shape)
        self._derivative = np.zeros(shape)
        self._previous = np.zeros(shape)
        self._decay = self._tau / (self._tau + dt)
        self._derivative_gain = self._kd / (self._tau + dt)
        self._kernel = RateControllerState(
            self._kp,
            self._ki,
            self._kt,
            self._derivative_gain,
            self._decay,
            self._limit,
            self._integral,
            self._derivative,
            self._previous,
            dt,
            ANTI_WINDUP.index(s.anti_windup),
            s.derivative_on == "error",
            s.secant_elevation_limit if s.secant_compensation else 0.0,
        )

    def _restart(self, rows: np.ndarray) -> None:
        restart_rows(self.kernel_state(), rows)

    def kernel_state(self) -> RateControllerState:
        """The live arrays the kernels read and update (module docstring); after a reset,
        valid until the next full one (:meth:`set_gains` writes into them)."""
        self._require_started()
        return self._kernel

    def set_gains(
        self,
        kp: np.ndarray | None = None,
        ki: np.ndarray | None = None,
        kd: np.ndarray | None = None,
    ) -> None:
        """Give every gimbal gains of its own, each (B, 2) (or (2,) for all); after a reset.

        What a tuner needs to evaluate a population of candidate gains in one
        batched run. The spec's gains stay as they are (a full reset keeps the
        per-gimbal gains; build a new controller to return to the spec's). The
        back-calculation gain follows ki/kp unless the spec fixes it. Nothing
        changes where a value is refused; the arrays are written in place, so a
        :meth:`kernel_state` stays valid.
        """
        if self._batch is None:
            raise SpecError("set_gains before reset: the gains are per gimbal of a batch")
        shape = (self._batch, 2)
        given = {"kp": self._kp, "ki": self._ki, "kd": self._kd}
        for key, value in (("kp", kp), ("ki", ki), ("kd", kd)):
            if value is None:
                continue
            arr = np.broadcast_to(require_shape(key, value, (None,) * np.ndim(value)), shape)
            require_finite_array(key, arr)
            if (arr < 0).any():
                raise SpecError(f"{key} holds negative gains; allowed: ≥ 0")
            given[key] = arr
        tracking = self._kt
        if self.spec.tracking_gain is None:
            kp, ki = given["kp"], given["ki"]
            tracking = np.divide(ki, kp, out=np.zeros(shape), where=kp > 0)
            if self.spec.anti_windup == "back_calculation" and np.any(tracking * self._dt > 1):
                raise SpecError(
                    f"ki/kp reaches {tracking.max():.4g} 1/s with dt = {self._dt} s: kt·dt > 1, "
                    "an oscillating back-calculation; allowed: ki/kp ≤ 1/dt"
                )
        for live, value in zip(
            (self._kp, self._ki, self._kd, self._kt),
            (given["kp"], given["ki"], given["kd"], tracking),
            strict=True,
        ):
            live[...] = value
        np.divide(self._kd, self._tau + self._dt, out=self._derivative_gain)

    # -- tuning (gimbal_sim.tunable) ---------------------------------------------------
    TUNING_SPAN = TUNING_SPAN
    """A gain is searched within a factor of this either side of its spec value."""

    _GAIN_UNITS: ClassVar[dict[str, str]] = {
        "kp": "N·m·s/rad",
        "ki": "N·m/rad",
        "kd": "N·m·s²/rad",
    }

    def tunable_parameters(self) -> dict[str, Tunable]:
        """kp, ki (and kd where the spec has one) of each axis, on log scales.

        Names are ``kp_azimuth``, ``ki_elevation``, ...; bounds a factor of
        :attr:`TUNING_SPAN` either side of the spec's value (a zero gain is
        not tuned).
        """
        out = {}
        for gain, unit in self._GAIN_UNITS.items():
            out |= axis_space(gain, getattr(self.spec, gain), unit)
        return out

    def set_parameters(self, values: Mapping[str, np.ndarray]) -> None:
        """Per-gimbal values (each (B,)) of :meth:`tunable_parameters`, after a reset."""
        if self._batch is None:
            raise SpecError("set_parameters before reset: the values are per gimbal")
        arrays = check_values(values, self.tunable_parameters(), self._batch)
        self.set_gains(
            **{
                gain: axis_values(gain, arrays, getattr(self, f"_{gain}"), self._batch)
                for gain in self._GAIN_UNITS
            }
        )

    def tuned_table(self, values: Mapping[str, float]) -> dict[str, Any]:
        """The ``[controller]`` table of this spec with ``values`` put in."""
        check_values(values, self.tunable_parameters(), 1)
        table: dict[str, Any] = {
            "type": "pid" if any(self.spec.kd) else "pi",
            "kp": list(self.spec.kp),
            "ki": list(self.spec.ki),
        }
        if any(self.spec.kd):
            table["kd"] = list(self.spec.kd)
        for name, value in values.items():
            gain, axis = name.split("_", 1)
            table[gain][AXES.index(axis)] = float(value)
        return table

    def step(
        self,
        command: np.ndarray,
        estimate: Estimate,
        measurement: Measurement,
        feedforward: np.ndarray | None = None,
    ) -> np.ndarray:
        """Torque command (B, 2) in N·m for rate ``command`` (B, 2) in rad/s.

        ``feedforward`` (B, 2) is a torque (N·m) added to the output inside the
        saturation: the output is clip(s·v + f, ±L) and the anti-windup sees
        that clip (in the recursion above, f/s joins v).
        """
        batch, _ = self._require_started()
        shape = (batch, 2)
        command = checked_input("command", command, shape)
        rate = checked_input("estimate.rate", estimate.rate, shape)
        encoder = (
            checked_input("measurement.encoder", measurement.encoder, shape)
            if self.spec.secant_compensation
            else np.zeros(shape)  # not read without the secant (rate_law_row)
        )
        if feedforward is None:
            feedforward = np.zeros(shape)
        torque = np.empty(shape)
        rate_law_rows(self.kernel_state(), command, rate, encoder, feedforward, torque)
        return torque
