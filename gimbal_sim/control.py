"""Rate controllers: the stage that turns a rate command and the filter's estimate into torque.

Any object with the :class:`gimbal_sim.stages.Controller` methods plugs into the loop. The
shipped one, :class:`RateController`, is a per-axis PI/PID on the estimated
rate with output saturation, anti-windup, a filtered derivative and
sec(elevation) compensation of the azimuth loop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from gimbal_sim.plugins import StagePlan, plan_of
from gimbal_sim.signals import AXES, Estimate, Measurement
from gimbal_sim.stages import Controller
from gimbal_sim.tunable import Tunable, check_values
from gimbal_sim.units import DEG
from gimbal_sim.validation import (
    SpecError,
    as_float,
    per_axis,
    require_batch,
    require_choice,
    require_finite_array,
    require_positive,
    require_reset_indices,
    require_shape,
    spec_from_mapping,
)


class NonFiniteInputError(ValueError):
    """A controller input (command, estimate or encoder) holds NaN or ±inf."""


ANTI_WINDUP = ("back_calculation", "conditional", "none")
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
        if not isinstance(self.secant_compensation, bool):
            raise SpecError(f"secant_compensation = {self.secant_compensation!r} is not a boolean")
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


class RateController:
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
    elements.
    """

    def __init__(self, spec: RateControllerSpec | None = None) -> None:
        self.spec = spec or RateControllerSpec()
        s = self.spec
        self._kp, self._ki, self._kd = np.array(s.kp), np.array(s.ki), np.array(s.kd)
        self._tau, self._limit = np.array(s.derivative_time_constant), np.array(s.output_limit)
        self._kt = s.effective_tracking_gain()
        self._batch: int | None = None
        self._dt: float | None = None

    def reset(self, batch: int, dt: float, indices: np.ndarray | None = None) -> None:
        """Start ``batch`` controllers at period ``dt`` (s), or restart only ``indices``."""
        batch = require_batch(batch)
        dt = as_float("dt", dt)
        require_positive("dt", dt)
        selection = require_reset_indices(indices, batch)
        if selection is not None:
            if (self._batch, self._dt) != (batch, dt):
                raise SpecError(
                    f"partial reset with batch = {batch}, dt = {dt} of a controller running "
                    f"with batch = {self._batch}, dt = {self._dt}; "
                    "reset all elements first"
                )
            for state in (self._integral, self._derivative, self._previous):
                state[selection] = 0.0
            return
        if self.spec.anti_windup == "back_calculation" and np.any(self._kt * dt > 1):
            source = (
                f"tracking_gain = {list(self.spec.tracking_gain)}"
                if self.spec.tracking_gain is not None
                else f"ki/kp (ki = {list(self.spec.ki)}, kp = {list(self.spec.kp)})"
            )
            raise SpecError(
                f"tracking gain {self._kt.tolist()} 1/s from {source} with dt = {dt} s gives "
                "kt·dt > 1, an oscillating back-calculation; allowed: tracking_gain ≤ 1/dt"
            )
        self._batch, self._dt = int(batch), dt
        self._integral = np.zeros((batch, 2))
        self._derivative = np.zeros((batch, 2))
        self._previous = np.zeros((batch, 2))
        self._decay = self._tau / (self._tau + dt)
        self._derivative_gain = self._kd / (self._tau + dt)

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
        back-calculation gain follows ki/kp unless the spec fixes it.
        """
        if self._batch is None:
            raise SpecError("set_gains before reset: the gains are per gimbal of a batch")
        shape = (self._batch, 2)
        given = {}
        for key, value in (("kp", kp), ("ki", ki), ("kd", kd)):
            if value is None:
                continue
            arr = np.broadcast_to(require_shape(key, value, (None,) * np.ndim(value)), shape)
            require_finite_array(key, arr)
            if (arr < 0).any():
                raise SpecError(f"{key} holds negative gains; allowed: ≥ 0")
            given[key] = arr.copy()
        self._kp = given.get("kp", self._kp)
        self._ki = given.get("ki", self._ki)
        self._kd = given.get("kd", self._kd)
        if self.spec.tracking_gain is None:
            kp, ki = np.broadcast_arrays(self._kp, self._ki)
            self._kt = np.divide(ki, kp, out=np.zeros(kp.shape), where=kp > 0)
            if self.spec.anti_windup == "back_calculation" and np.any(self._kt * self._dt > 1):
                raise SpecError(
                    f"ki/kp reaches {self._kt.max():.4g} 1/s with dt = {self._dt} s: kt·dt > 1, "
                    "an oscillating back-calculation; allowed: ki/kp ≤ 1/dt"
                )
        self._derivative_gain = self._kd / (self._tau + self._dt)

    # -- tuning (gimbal_sim.tunable) ---------------------------------------------------
    TUNING_SPAN = 10.0
    """A gain is searched within a factor of this either side of its spec value."""

    def tunable_parameters(self) -> dict[str, Tunable]:
        """kp, ki (and kd where the spec has one) of each axis, on log scales.

        Names are ``kp_azimuth``, ``ki_elevation``, ...; bounds a factor of
        :attr:`TUNING_SPAN` either side of the spec's value (a zero gain is
        not tuned).
        """
        out = {}
        units = {"kp": "N·m·s/rad", "ki": "N·m/rad", "kd": "N·m·s²/rad"}
        for gain in ("kp", "ki", "kd"):
            for axis, name in enumerate(AXES):
                value = float(getattr(self.spec, gain)[axis])
                if value > 0:
                    out[f"{gain}_{name}"] = Tunable(
                        value,
                        value / self.TUNING_SPAN,
                        value * self.TUNING_SPAN,
                        True,
                        units[gain],
                    )
        return out

    def set_parameters(self, values: Mapping[str, np.ndarray]) -> None:
        """Per-gimbal values (each (B,)) of :meth:`tunable_parameters`, after a reset."""
        if self._batch is None:
            raise SpecError("set_parameters before reset: the values are per gimbal")
        arrays = check_values(values, self.tunable_parameters(), self._batch)
        gains = {}
        for gain in ("kp", "ki", "kd"):
            current = np.broadcast_to(getattr(self, f"_{gain}"), (self._batch, 2)).copy()
            for axis, name in enumerate(AXES):
                if f"{gain}_{name}" in arrays:
                    current[:, axis] = arrays[f"{gain}_{name}"]
            gains[gain] = current
        self.set_gains(**gains)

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

    def _check(self, key: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.shape != shape:
            raise SpecError(f"{key} has shape {arr.shape}; expected {shape}")
        bad = ~np.isfinite(arr)
        if np.any(bad):
            rows = np.flatnonzero(bad.reshape(shape[0], -1).any(axis=1))
            raise NonFiniteInputError(
                f"{key} holds non-finite values at batch element(s) {rows[:10].tolist()} "
                f"(first: {float(arr[bad][0])!r}); the controller refuses to propagate them"
            )
        return arr

    def step(
        self, command: np.ndarray, estimate: Estimate, measurement: Measurement
    ) -> np.ndarray:
        """Torque command (B, 2) in N·m for rate ``command`` (B, 2) in rad/s."""
        if self._batch is None:
            raise RuntimeError("RateController.step called before reset")
        shape = (self._batch, 2)
        command = self._check("command", command, shape)
        rate = self._check("estimate.rate", estimate.rate, shape)
        error = command - rate
        signal = error if self.spec.derivative_on == "error" else -rate
        self._derivative = self._decay * self._derivative + self._derivative_gain * (
            signal - self._previous
        )
        self._previous = signal
        unsaturated = self._kp * error + self._integral + self._derivative
        if self.spec.secant_compensation:
            elevation = self._check("measurement.encoder", measurement.encoder, shape)[:, 1]
            limit = self.spec.secant_elevation_limit
            secant = 1.0 / np.cos(np.clip(elevation, -limit, limit))
            scale = np.stack([secant, np.ones_like(secant)], axis=1)
            bound = self._limit / scale
        else:
            scale, bound = 1.0, self._limit
        output = np.clip(unsaturated, -bound, bound)
        if self.spec.anti_windup == "back_calculation":
            self._integral += self._dt * (self._ki * error + self._kt * (output - unsaturated))
        elif self.spec.anti_windup == "conditional":
            hold = (output != unsaturated) & (error * unsaturated > 0)
            self._integral += np.where(hold, 0.0, self._dt * self._ki * error)
        else:
            self._integral += self._dt * self._ki * error
        return output * scale


CONTROLLER_TYPES: dict[str, RateControllerSpec] = {
    "pi": RateControllerSpec(kd=0.0),
    # kd = 0.2·J: the derivative acts like 20 % more inertia, damping the
    # resonance the cable spring and the loop delay leave.
    "pid": RateControllerSpec(kd=(2.2e-3, 5.8e-4), derivative_time_constant=1e-3),
}
"""The named controllers and their default specs (see :class:`RateControllerSpec`)."""

_DERIVATIVE_KEYS = ("kd", "derivative_time_constant", "derivative_on")


def controller_stage(value: Any) -> RateControllerSpec | StagePlan:
    """A shipped controller's spec, or the :class:`~gimbal_sim.plugins.StagePlan` of a user's.

    A name is one of :data:`CONTROLLER_TYPES` (``"pi"``, ``"pid"``) with its
    default gains. A mapping has ``type`` (a name) and overrides any
    :class:`RateControllerSpec` field, e.g.
    ``{"type": "pi", "kp": [0.4, 0.8], "ki": 12, "secant_elevation_limit_deg": 75}``;
    a ``"pi"`` refuses derivative keys. A class, a dotted path
    (``"my_package.control:MyController"``), a table whose ``type`` is one, or
    an instance names a user's controller (see :mod:`gimbal_sim.plugins`).
    """
    plan = plan_of(value, "controller", Controller)
    if plan is not None:
        return plan
    if isinstance(value, RateControllerSpec):
        return value
    if isinstance(value, str):
        require_choice("controller", value, CONTROLLER_TYPES)
        return CONTROLLER_TYPES[value]
    if not isinstance(value, Mapping):
        raise SpecError(
            f"controller = {value!r} is not a name, a table, a RateControllerSpec, a class "
            "or a dotted path"
        )
    items = dict(value)
    name = items.pop("type", None)
    require_choice("controller type", name, CONTROLLER_TYPES)
    if name == "pi":
        given = [k for k in _DERIVATIVE_KEYS if k in items]
        if given:
            raise SpecError(
                f"{', '.join(given)} given for type = 'pi', which has no derivative; "
                "use type = 'pid'"
            )
    if "secant_elevation_limit_deg" in items:
        if "secant_elevation_limit" in items:
            raise SpecError("give secant_elevation_limit or secant_elevation_limit_deg, not both")
        degrees = as_float("secant_elevation_limit_deg", items.pop("secant_elevation_limit_deg"))
        if not 0 < degrees < 90:
            raise SpecError(
                f"secant_elevation_limit_deg = {degrees!r} is outside the allowed range (0, 90)"
            )
        items["secant_elevation_limit"] = degrees * DEG
    merged = {**asdict(CONTROLLER_TYPES[name]), **items}
    return spec_from_mapping(RateControllerSpec, merged, f"controller {name!r}")


def make_controller(value: Any, **context: Any) -> Controller:
    """A new controller from anything :func:`controller_stage` accepts.

    ``context`` (e.g. ``geometry``, ``inertia``) goes to a user's controller
    whose constructor names it; the shipped :class:`RateController` takes none.
    """
    stage = controller_stage(value)
    if isinstance(stage, StagePlan):
        return stage.build(**context)
    return RateController(stage)
