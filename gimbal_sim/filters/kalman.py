"""The paper's information-fusion Kalman filter (Guo & Hong, Sensors 2019), batch-first.

Model
-----
Per axis the full state is x = [θ, ω, b_ω, α, b_α] (angle rad, rate rad/s,
gyro drift rad/s, angular acceleration rad/s², drift of the pair's angular
acceleration rad/s²) and the full measurement z = [θ_acc, ω_gyro, α_acc]. With
sample time T,

.. math::

    x_{k+1} = A x_k + D w_k,\\qquad z_k = C x_k + v_k,

    A = \\begin{bmatrix} 1 & T & 0 & T^2/2 & 0\\\\ 0 & 1 & 0 & T & 0\\\\
        0 & 0 & 1 & 0 & 0\\\\ 0 & 0 & 0 & 1 & 0\\\\ 0 & 0 & 0 & 0 & 1\\end{bmatrix},\\quad
    C = \\begin{bmatrix} 1 & 0 & 0 & 0 & 0\\\\ 0 & 1 & 1 & 0 & 0\\\\
        0 & 0 & 0 & 1 & 1\\end{bmatrix},\\quad
    D = \\begin{bmatrix} T^3/6 & 0 & 0\\\\ T^2/2 & 0 & 0\\\\ 0 & 1 & 0\\\\
        T & 0 & 0\\\\ 0 & 0 & 1\\end{bmatrix},

w = [j, Δb_ω, Δb_α] (a piecewise-constant angular jerk over the tick and the
two drift increments), W = cov(w) = diag(S_j/T, q_ω T, q_α T), Q = D W Dᵀ,
R = cov(v) = diag(σ_θ², σ_g², σ_α²).

Each axis serves a chosen subset of states and measurements; the filter state
is the block-diagonal union of the two axes (azimuth block first). On the
azimuth axis gravity gives no angle, so the default azimuth model is
[ω, α, b_α] with z = [ω_gyro, α_acc]: there the gyro drift cannot be told from
the rate (only ω + b_ω reaches the measurements) and is left in the rate.

Noise from the sensor specs
---------------------------
Unless overridden in :class:`FusionKalmanSpec`, with f_g, f_a the sensors'
output rates (``output_rate``, or 1/T when it is 0 or inf), Q_g, N, B, K the
gyro's Allan coefficients (``quantization``, ``angle_random_walk``,
``bias_instability``, ``rate_random_walk``) and Q_a, N_a, B_a, K_a the
accelerometer's (``quantization``, ``velocity_random_walk``,
``bias_instability``, ``acceleration_random_walk``), d the pair distance and g
gravity:

* gyro sample: σ_g² = N² f_g + 2 Q_g² f_g² + LSB²/12. The N term is white rate
  noise (Allan N²/τ); the Q term is white angle noise of std Q_g differenced
  and divided by T (Allan 3Q²/τ², per-sample variance 2Q²/T², lag-1
  correlation −½, which the filter treats as white); ``lsb`` if the spec has it.
* each accelerometer of a pair: σ_a² = N_a² f_a + 2 Q_a² f_a² + LSB_a²/12, the
  two independent.
* α_acc = (a₊ − a₋)/(2d): σ_α² = 2σ_a²/(2d)².
* θ_acc = asin(−(a₊ + a₋)/(2g)): σ_θ² = 2σ_a²/(2g)² = σ_a²/(2g²) (at θ = 0;
  the carrier's linear acceleration, which also reaches θ_acc, is not
  included; raise ``angle_noise`` where it matters).
* gyro drift random walk: q_ω = K² + 3·(2 ln 2/π)·B²/τ_B (rad²/s³), the rate
  random walk plus the random walk whose Allan variance K_B²τ/3 equals the
  bias-instability floor (2 ln 2/π)·B² at τ = τ_B (``bias_correlation_time``,
  else the upper end of the spec's ``bias_instability_band``, else 100 s).
* pair drift random walk: q_α = 2·(K_a² + 3·(2 ln 2/π)·B_a²/τ_B)/(2d)².
* initial drift spread: P₀(b_ω) = bias² + turn_on_bias², P₀(b_α) =
  2·(bias_a² + turn_on_bias_a²)/(2d)², each member independent (``bias`` taken
  as the size of an unknown constant; ``turn_on_bias`` if the spec has it).

A vector-valued gyro term (x, y, z) gives each axis its own component (IMU z
for azimuth, y for elevation); an accelerometer term is read along the
member's sensitive axis x. A part's internal low-pass (``bandwidth``) is not
modelled: it lowers and colours the per-sample noise, so R is then
conservative. The pair's antisymmetric bias, if the sensor suite has one
apart from the accelerometer spec, belongs in ``initial_accel_drift_std``.

The jerk density S_j^{1/2} (``angular_jerk_noise``, rad/s³/√Hz) is a tuning
parameter, not a sensor property: it says how fast the angular acceleration
may change. See :class:`FusionKalmanSpec` for its default and the rationale.

Stability and the gain schedule
-------------------------------
:func:`fusion_model` checks the paper's stability conditions by rank: (A, D')
controllable, D' the columns of D with nonzero noise, and (A, C) observable,
each axis separately, on the model in units of the sample time (state k of
time order m scaled by T^m), where the matrices are T-free and the rank is
well conditioned. A model that fails is refused, naming the states that
cannot be estimated (or receive no noise) and the combination that the
measurements do not see, unless ``allow_unobservable`` / ``allow_uncontrollable``.

The covariance and gain of a fixed linear model do not depend on the data.
:class:`GainSchedule` computes the exact sequence K_k once for all batch
elements (Joseph-form update, lazily, as the oldest element ages) and stores
it as a piecewise-linear table whose interpolation error is bounded by
``gain_tolerance``·max|K_∞| entrywise; once K_k is within half that of the
steady-state gain K_∞ (discrete algebraic Riccati equation), it is frozen.
Each batch element has an age (ticks since its reset) and uses K_age.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from gimbal_sim.filters.base import FilterBase, check_geometry, check_on_nonfinite
from gimbal_sim.signals import (
    AXES,
    GYRO_COMPONENT,
    Estimate,
    Measurement,
    SensorGeometry,
    pair_angle_and_acceleration,
)
from gimbal_sim.validation import SpecError, require_nonnegative, require_positive

STATES = ("angle", "rate", "gyro_drift", "angular_acceleration", "accel_drift")
"""Full per-axis state, in order; the names are those of the Estimate fields."""

MEASUREMENTS = ("angle", "rate", "angular_acceleration")
"""Full per-axis measurement: θ_acc, ω_gyro, α_acc."""

# measurement rows are ordered θ_acc (az, el), ω_gyro (az, el), α_acc (az, el), the
# order in which the filter assembles them, so that z is a slice in the default set-up
_CANDIDATE = {(a, n): 2 * MEASUREMENTS.index(n) + a for a in range(2) for n in MEASUREMENTS}

FLICKER_FLOOR = 2.0 * math.log(2.0) / math.pi
"""Allan variance of flicker noise per B² (the floor 0.664·B)."""

DEFAULT_BIAS_CORRELATION_TIME = 100.0
"""τ_B (s) when neither the spec nor the sensor's band gives one."""

DEFAULT_ANGULAR_JERK_NOISE = 3.0
"""rad/s³/√Hz; see :class:`FusionKalmanSpec`."""

_CHUNK = (64, 4096)
"""Gain-schedule ages computed per extension: as many as are built, within these bounds."""

PerAxis = float | tuple[float, float] | None
"""A number for both axes, or (azimuth, elevation); None = derived from the sensor specs."""


def _per_axis(key: str, value: Any, *, positive: bool) -> tuple[float, float] | None:
    """None, or a number or [azimuth, elevation] as a pair of floats (> 0 or ≥ 0)."""
    if value is None:
        return None
    arr = np.asarray(value, dtype=float) if not isinstance(value, str) else None
    if arr is None or arr.shape not in ((), (2,)):
        raise SpecError(f"{key} = {value!r}; a number or [azimuth, elevation] is required")
    (require_positive if positive else require_nonnegative)(key, arr)
    pair = np.broadcast_to(arr, (2,))
    return float(pair[0]), float(pair[1])


def _names(key: str, value: Any, allowed: tuple[str, ...]) -> tuple[str, ...]:
    if isinstance(value, str) or not all(isinstance(v, str) for v in value):
        raise SpecError(
            f"{key} = {value!r}; a list of names from {', '.join(allowed)} is required"
        )
    unknown = [v for v in value if v not in allowed]
    if unknown or len(set(value)) != len(value) or not value:
        raise SpecError(
            f"{key} = {list(value)!r}; give each of {', '.join(allowed)} at most once, "
            "at least one"
        )
    return tuple(v for v in allowed if v in value)


@dataclass(frozen=True)
class FusionKalmanSpec:
    """Configuration of :class:`FusionKalmanFilter` (SI units; None = derived from the sensors).

    Noise values given as "a number or [azimuth, elevation]" apply to both
    axes or to each.

    Attributes
    ----------
    azimuth_states, elevation_states : list of str
        The states each axis estimates, from :data:`STATES`. Defaults: azimuth
        rate, angular_acceleration, accel_drift; elevation all five.
    azimuth_measurements, elevation_measurements : list of str
        The measurement rows each axis uses, from :data:`MEASUREMENTS`.
        Defaults: azimuth rate, angular_acceleration (no gravity angle there;
        "angle" is refused on azimuth); elevation all three.
    gyro_noise : number or pair, optional
        σ_g, std of one gyro sample (rad/s).
    angle_noise : float, optional
        σ_θ, std of θ_acc (rad), elevation.
    acceleration_noise : number or pair, optional
        σ_α, std of α_acc (rad/s²).
    angular_jerk_noise : float
        S_j^{1/2} (rad/s³/√Hz), the white angular jerk that drives α: a
        tuning parameter that sets the bandwidth of the α estimate. For a
        random walk of intensity S_j seen through white noise σ_α per sample,
        the steady-state gain is K ≈ S_j^{1/2}·√T/σ_α and the −3 dB bandwidth
        K/(2πT) = S_j^{1/2}/(2π σ_α √T). The default 3 rad/s³/√Hz gives about
        50 Hz for a typical MEMS pair (100 µg/√Hz at d = 5 cm, 1 kHz: σ_α ≈
        0.3 rad/s²), above the 5–20 Hz of carrier vibration a stabilized
        platform must follow, and a gain ≈ 0.3 that cuts the α noise variance
        about 5×, the reduction of the paper's experiment (176 → 36). With
        quieter accelerometers the bandwidth rises and α follows α_acc more
        closely. The rate's noise barely depends on this value: the rate is
        fused from the gyro and the integrated α_acc either way.
    gyro_drift_noise : number or pair, optional
        q_ω^{1/2} (rad/s/√s), random-walk density of the gyro drift. A sensor
        with neither bias instability nor a rate random walk derives 0: the
        drift is then a constant, its gain decays to 0 and never freezes, and
        the model is refused as uncontrollable; give a small value here (it
        sets how fast the drift estimate may follow a change).
    accel_drift_noise : number or pair, optional
        q_α^{1/2} (rad/s²/√s), random-walk density of the pair's α drift (the
        same remark applies).
    bias_correlation_time : float, optional
        τ_B (s) at which the random-walk stand-in for bias instability matches it.
    initial_angle_std, initial_rate_std, initial_angular_acceleration_std : float
        Prior std at reset of θ (rad), ω (rad/s), α (rad/s²); the prior mean is 0.
        Defaults 1 rad, 1 rad/s, 10 rad/s²: wide, so the first measurements
        decide.
    initial_gyro_drift_std, initial_accel_drift_std : number or pair, optional
        Prior std of b_ω (rad/s) and b_α (rad/s²).
    gain_tolerance : float
        Relative bound (to max|K_∞|) on the error of every gain used, 1e-15 … 1e-2.
    allow_unobservable, allow_uncontrollable : bool
        Build a model that fails the rank checks anyway (the gain then may
        never freeze, and an unobservable state's estimate means nothing).
    on_nonfinite : {"skip", "raise"}
        See :mod:`gimbal_sim.filters.base`. A skipped batch element only
        predicts; its age still advances, so it keeps using the gain of its
        age although its true covariance is a little larger (an approximation:
        the gain after a gap is slightly too small until the gap is forgotten).
    """

    azimuth_states: tuple[str, ...] = ("rate", "angular_acceleration", "accel_drift")
    azimuth_measurements: tuple[str, ...] = ("rate", "angular_acceleration")
    elevation_states: tuple[str, ...] = STATES
    elevation_measurements: tuple[str, ...] = MEASUREMENTS
    gyro_noise: PerAxis = None
    angle_noise: float | None = None
    acceleration_noise: PerAxis = None
    angular_jerk_noise: float = DEFAULT_ANGULAR_JERK_NOISE
    gyro_drift_noise: PerAxis = None
    accel_drift_noise: PerAxis = None
    bias_correlation_time: float | None = None
    initial_angle_std: float = 1.0
    initial_rate_std: float = 1.0
    initial_angular_acceleration_std: float = 10.0
    initial_gyro_drift_std: PerAxis = None
    initial_accel_drift_std: PerAxis = None
    gain_tolerance: float = 1e-9
    allow_unobservable: bool = False
    allow_uncontrollable: bool = False
    on_nonfinite: str = "skip"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for axis in AXES:
            set_(
                self,
                f"{axis}_states",
                _names(f"{axis}_states", getattr(self, f"{axis}_states"), STATES),
            )
            key = f"{axis}_measurements"
            set_(self, key, _names(key, getattr(self, key), MEASUREMENTS))
        if "angle" in self.azimuth_measurements:
            raise SpecError(
                "azimuth_measurements includes 'angle': gravity gives no angle about the "
                "azimuth (vertical) axis; allowed there: rate, angular_acceleration"
            )
        # measurement noise must be > 0 (R positive definite); a zero drift noise or
        # prior is a statement about the sensor, refused later only if it makes the
        # model uncontrollable
        for key in ("gyro_noise", "acceleration_noise"):
            set_(self, key, _per_axis(key, getattr(self, key), positive=True))
        for key in (
            "gyro_drift_noise",
            "accel_drift_noise",
            "initial_gyro_drift_std",
            "initial_accel_drift_std",
        ):
            set_(self, key, _per_axis(key, getattr(self, key), positive=False))
        for key in ("angle_noise", "bias_correlation_time"):
            if getattr(self, key) is not None:
                require_positive(key, getattr(self, key))
        require_nonnegative("angular_jerk_noise", self.angular_jerk_noise)
        for key in ("initial_angle_std", "initial_rate_std", "initial_angular_acceleration_std"):
            require_nonnegative(key, getattr(self, key))
        require_positive("gain_tolerance", self.gain_tolerance)
        if not 1e-15 <= self.gain_tolerance <= 1e-2:
            raise SpecError(
                f"gain_tolerance = {self.gain_tolerance!r} is outside the allowed range "
                "[1e-15, 0.01]"
            )
        for key in ("allow_unobservable", "allow_uncontrollable"):
            if not isinstance(getattr(self, key), bool):
                raise SpecError(f"{key} = {getattr(self, key)!r}; true or false is required")
        check_on_nonfinite(self.on_nonfinite)

    def states(self, axis: int) -> tuple[str, ...]:
        return getattr(self, f"{AXES[axis]}_states")

    def measurements(self, axis: int) -> tuple[str, ...]:
        return getattr(self, f"{AXES[axis]}_measurements")


# --- noise from the sensor specs ------------------------------------------------------------


def _attribute(spec: Any, name: str, kind: str, *, required: bool = True) -> Any:
    if hasattr(spec, name):
        return getattr(spec, name)
    if required:
        raise SpecError(f"the {kind} spec {type(spec).__name__} has no attribute {name!r}")
    return 0.0


def _component(value: Any, index: int, key: str) -> float:
    """A scalar term, or component ``index`` of an (x, y, z) term."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return float(arr)
    if arr.shape == (3,):
        return float(arr[index])
    raise SpecError(f"{key} = {value!r}; a number or (x, y, z) is required")


def _rate(spec: Any, dt: float) -> float:
    rate = float(getattr(spec, "output_rate", 0.0) or 0.0)
    return rate if 0.0 < rate < math.inf else 1.0 / dt


def _white_variance(spec: Any, white: str, index: int, kind: str, dt: float) -> float:
    """Per-sample variance N²f + 2Q²f² + LSB²/12 of the white part of one sensor channel."""
    fs = _rate(spec, dt)
    n = _component(_attribute(spec, white, kind), index, white)
    q = _component(_attribute(spec, "quantization", kind), index, "quantization")
    lsb = float(_attribute(spec, "lsb", kind, required=False) or 0.0)
    lsb = lsb if math.isfinite(lsb) else 0.0
    return n * n * fs + 2.0 * q * q * fs * fs + lsb * lsb / 12.0


def _drift_walk(spec: Any, walk: str, index: int, kind: str, tau_spec: float | None) -> float:
    """q = K² + 3·(2 ln 2/π)·B²/τ_B, the drift random-walk intensity of one channel."""
    k = _component(_attribute(spec, walk, kind), index, walk)
    b = _component(_attribute(spec, "bias_instability", kind), index, "bias_instability")
    tau = tau_spec
    if tau is None:
        band = getattr(spec, "bias_instability_band", None)
        tau = float(band[1]) if band is not None and float(band[1]) > 0 else None
    tau = DEFAULT_BIAS_CORRELATION_TIME if tau is None else tau
    return k * k + 3.0 * FLICKER_FLOOR * b * b / tau


def _bias_spread(spec: Any, index: int, kind: str) -> float:
    bias = _component(_attribute(spec, "bias", kind), index, "bias")
    turn_on = _component(
        _attribute(spec, "turn_on_bias", kind, required=False), index, "turn_on_bias"
    )
    return math.sqrt(bias * bias + turn_on * turn_on)


@dataclass(frozen=True, eq=False)
class NoiseLevels:
    """The noise of each axis (azimuth, elevation) as the model uses it, SI.

    Attributes
    ----------
    gyro, angle, angular_acceleration : ndarray, shape (2,)
        Measurement std σ_g (rad/s), σ_θ (rad; NaN for azimuth), σ_α (rad/s²).
    angular_jerk : float
        S_j^{1/2} (rad/s³/√Hz).
    gyro_drift, accel_drift : ndarray, shape (2,)
        Random-walk densities q_ω^{1/2} (rad/s/√s), q_α^{1/2} (rad/s²/√s).
    initial_gyro_drift, initial_accel_drift : ndarray, shape (2,)
        Prior std of b_ω (rad/s) and b_α (rad/s²).
    """

    gyro: np.ndarray
    angle: np.ndarray
    angular_acceleration: np.ndarray
    angular_jerk: float
    gyro_drift: np.ndarray
    accel_drift: np.ndarray
    initial_gyro_drift: np.ndarray
    initial_accel_drift: np.ndarray


def noise_levels(
    spec: FusionKalmanSpec,
    dt: float,
    geometry: SensorGeometry,
    gyro: Any = None,
    accelerometer: Any = None,
) -> NoiseLevels:
    """The noise levels of the model: the spec's overrides, else derived (see the module doc)."""
    d = np.asarray(geometry.pair_distance, dtype=float)
    g = float(geometry.gravity)

    def need(sensor: Any, key: str, kind: str) -> Any:
        if sensor is None:
            raise SpecError(
                f"{key} is not given and there is no {kind} spec to derive it from; give "
                f"{key} or pass {kind}=<spec> to the filter"
            )
        return sensor

    out: dict[str, np.ndarray] = {}
    if spec.gyro_noise is not None:
        out["gyro"] = np.array(spec.gyro_noise)
    else:
        sensor = need(gyro, "gyro_noise", "gyro")
        out["gyro"] = np.sqrt(
            [
                _white_variance(sensor, "angle_random_walk", GYRO_COMPONENT[a], "gyro", dt)
                for a in range(2)
            ]
        )
    member_var = None
    if spec.acceleration_noise is None or spec.angle_noise is None:
        sensor = need(
            accelerometer,
            "acceleration_noise" if spec.acceleration_noise is None else "angle_noise",
            "accelerometer",
        )
        member_var = _white_variance(sensor, "velocity_random_walk", 0, "accelerometer", dt)
    if spec.acceleration_noise is not None:
        out["angular_acceleration"] = np.array(spec.acceleration_noise)
    else:
        out["angular_acceleration"] = np.sqrt(2.0 * member_var) / (2.0 * d)
    angle = (
        spec.angle_noise if spec.angle_noise is not None else math.sqrt(member_var / (2 * g * g))
    )
    out["angle"] = np.array([math.nan, angle])
    if spec.gyro_drift_noise is not None:
        out["gyro_drift"] = np.array(spec.gyro_drift_noise)
    else:
        sensor = need(gyro, "gyro_drift_noise", "gyro")
        tau = spec.bias_correlation_time
        out["gyro_drift"] = np.sqrt(
            [
                _drift_walk(sensor, "rate_random_walk", GYRO_COMPONENT[a], "gyro", tau)
                for a in range(2)
            ]
        )
    if spec.accel_drift_noise is not None:
        out["accel_drift"] = np.array(spec.accel_drift_noise)
    else:
        sensor = need(accelerometer, "accel_drift_noise", "accelerometer")
        q = _drift_walk(
            sensor, "acceleration_random_walk", 0, "accelerometer", spec.bias_correlation_time
        )
        out["accel_drift"] = np.sqrt(2.0 * q) / (2.0 * d)
    if spec.initial_gyro_drift_std is not None:
        out["initial_gyro_drift"] = np.array(spec.initial_gyro_drift_std)
    else:
        sensor = need(gyro, "initial_gyro_drift_std", "gyro")
        out["initial_gyro_drift"] = np.array(
            [_bias_spread(sensor, GYRO_COMPONENT[a], "gyro") for a in range(2)]
        )
    if spec.initial_accel_drift_std is not None:
        out["initial_accel_drift"] = np.array(spec.initial_accel_drift_std)
    else:
        sensor = need(accelerometer, "initial_accel_drift_std", "accelerometer")
        out["initial_accel_drift"] = (
            math.sqrt(2.0) * _bias_spread(sensor, 0, "accelerometer") / (2.0 * d)
        )
    return NoiseLevels(angular_jerk=float(spec.angular_jerk_noise), **out)


# --- the model ------------------------------------------------------------------------------


def axis_matrices(dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's full per-axis A (5×5), C (3×5) and noise input D (5×3) at sample time ``dt``."""
    t = dt
    a = np.array(
        [
            [1, t, 0, t * t / 2, 0],
            [0, 1, 0, t, 0],
            [0, 0, 1, 0, 0],
            [0, 0, 0, 1, 0],
            [0, 0, 0, 0, 1],
        ],
        dtype=float,
    )
    c = np.array([[1, 0, 0, 0, 0], [0, 1, 1, 0, 0], [0, 0, 0, 1, 1]], dtype=float)
    d = np.array(
        [[t**3 / 6, 0, 0], [t * t / 2, 0, 0], [0, 1, 0], [t, 0, 0], [0, 0, 1]], dtype=float
    )
    return a, c, d


def observability_matrix(a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """[C; CA; …; CA^{n−1}]."""
    blocks = [c]
    for _ in range(a.shape[0] - 1):
        blocks.append(blocks[-1] @ a)
    return np.vstack(blocks)


def controllability_matrix(a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """[D, AD, …, A^{n−1}D]."""
    return observability_matrix(a.T, d.T).T


def _describe(vector: np.ndarray, names: tuple[str, ...]) -> str:
    v = vector / np.abs(vector).max()
    terms = [f"{c:+.3g}·{n}" for c, n in zip(v, names, strict=True) if abs(c) > 1e-9]
    return " ".join(terms)


def _rank_check(
    axis: str,
    names: tuple[str, ...],
    a: np.ndarray,
    c: np.ndarray,
    d: np.ndarray,
    measurements: tuple[str, ...],
    spec: FusionKalmanSpec,
) -> None:
    """Refuse an axis model that is not observable or not controllable (see the module doc)."""
    n = a.shape[0]
    obs = observability_matrix(a, c)
    rank = np.linalg.matrix_rank(obs)
    if rank < n and not spec.allow_unobservable:
        lost = [
            name
            for i, name in enumerate(names)
            if np.linalg.matrix_rank(np.vstack([obs, np.eye(n)[i]])) > rank
        ]
        blind = scipy.linalg.null_space(obs)
        combos = "; ".join(_describe(v, names) for v in blind.T)
        raise SpecError(
            f"{axis}: the state(s) {', '.join(lost)} cannot be estimated from the measurements "
            f"{', '.join(measurements)}: (A, C) has observability rank {rank} < {n}, the "
            f"measurements do not change along the direction(s) {combos}. Drop the state(s), "
            "add a measurement that separates them (on elevation: 'angle'), or set "
            "allow_unobservable = true"
        )
    ctrl = controllability_matrix(a, d)
    rank = np.linalg.matrix_rank(ctrl) if d.size else 0
    if rank < n and not spec.allow_uncontrollable:
        reach = ctrl if d.size else np.zeros((n, 1))
        lost = [
            name
            for i, name in enumerate(names)
            if np.linalg.matrix_rank(np.hstack([reach, np.eye(n)[:, [i]]])) > rank
        ]
        raise SpecError(
            f"{axis}: the state(s) {', '.join(lost)} receive no process noise ((A, D) has "
            f"controllability rank {rank} < {n}): their gain decays to 0 and the filter stops "
            "learning them. Give the drift noise (gyro_drift_noise, accel_drift_noise, a "
            "sensor with bias_instability or a random walk), a nonzero angular_jerk_noise, "
            "or set allow_uncontrollable = true"
        )


@dataclass(frozen=True, eq=False)
class FusionModel:
    """The discrete model of both axes, block-diagonal (azimuth block first).

    Attributes
    ----------
    A, C, D : ndarray
        Transition (n×n), measurement (m×n) and noise input (n×p) matrices.
    W : ndarray, shape (p,)
        Variances of the noise inputs w.
    Q, R : ndarray
        Process noise D·diag(W)·Dᵀ (n×n) and measurement noise (m×m) covariances.
    x0, P0 : ndarray
        Prior mean (n,) and covariance (n×n) at reset.
    states, measurements : tuple of (axis, name)
        What each state and each measurement row is.
    noise : NoiseLevels
    """

    A: np.ndarray
    C: np.ndarray
    D: np.ndarray
    W: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    x0: np.ndarray
    P0: np.ndarray
    states: tuple[tuple[int, str], ...]
    measurements: tuple[tuple[int, str], ...]
    noise: NoiseLevels = field(repr=False)

    def filterpy_filter(self) -> Any:
        """A ``filterpy.kalman.KalmanFilter`` set up with this model (F = A, H = C)."""
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=self.A.shape[0], dim_z=self.C.shape[0])
        kf.F, kf.H, kf.Q, kf.R = self.A.copy(), self.C.copy(), self.Q.copy(), self.R.copy()
        kf.x, kf.P = self.x0[:, None].copy(), self.P0.copy()
        return kf


def fusion_model(
    spec: FusionKalmanSpec,
    dt: float,
    geometry: SensorGeometry,
    gyro: Any = None,
    accelerometer: Any = None,
) -> FusionModel:
    """Build and check the model of both axes (see the module doc for the formulas)."""
    noise = noise_levels(spec, dt, geometry, gyro, accelerometer)
    full_a, full_c, full_d = axis_matrices(dt)
    full_a_unit, full_c_unit, full_d_unit = axis_matrices(1.0)
    blocks = []
    states: list[tuple[int, str]] = []
    rows: list[tuple[int, str]] = []
    for axis in range(2):
        s = [STATES.index(n) for n in spec.states(axis)]
        m = [MEASUREMENTS.index(n) for n in spec.measurements(axis)]
        names = tuple(STATES[i] for i in s)
        c_axis = full_c[np.ix_(m, s)]
        for row, meas in zip(c_axis, spec.measurements(axis), strict=True):
            if not row.any():
                raise SpecError(
                    f"{AXES[axis]}_measurements includes {meas!r}, but none of the states it "
                    f"measures is in {AXES[axis]}_states = {list(names)}"
                )
        w_full = np.array(
            [
                noise.angular_jerk**2 / dt,
                noise.gyro_drift[axis] ** 2 * dt,
                noise.accel_drift[axis] ** 2 * dt,
            ]
        )
        d_axis = full_d[s]
        keep = [j for j in range(3) if d_axis[:, j].any() and w_full[j] > 0]
        r_full = np.array([noise.angle[axis], noise.gyro[axis], noise.angular_acceleration[axis]])[
            m
        ]
        for value, meas in zip(r_full, spec.measurements(axis), strict=True):
            if not value > 0:
                raise SpecError(
                    f"{AXES[axis]}: the noise of the {meas!r} measurement is {float(value)!r}; "
                    "R must be positive definite (give a std > 0 or a sensor spec with a "
                    "white-noise term)"
                )
        p0 = np.array(
            [
                spec.initial_angle_std,
                spec.initial_rate_std,
                noise.initial_gyro_drift[axis],
                spec.initial_angular_acceleration_std,
                noise.initial_accel_drift[axis],
            ]
        )[s]
        # rank checks on the T-free model: x̃ = diag(T^order)·x
        _rank_check(
            AXES[axis],
            names,
            full_a_unit[np.ix_(s, s)],
            full_c_unit[np.ix_(m, s)],
            full_d_unit[s][:, keep],
            spec.measurements(axis),
            spec,
        )
        blocks.append(
            (
                full_a[np.ix_(s, s)],
                c_axis,
                d_axis[:, keep],
                w_full[keep],
                np.diag(r_full**2),
                p0**2,
            )
        )
        states += [(axis, n) for n in names]
        rows += [(axis, n) for n in spec.measurements(axis)]
    a = scipy.linalg.block_diag(*(b[0] for b in blocks))
    c = scipy.linalg.block_diag(*(b[1] for b in blocks))
    d = scipy.linalg.block_diag(*(b[2] for b in blocks))
    if d.size == 0:
        d = np.zeros((a.shape[0], 0))
    w = np.concatenate([b[3] for b in blocks])
    order = sorted(range(len(rows)), key=lambda i: _CANDIDATE[rows[i]])
    r = scipy.linalg.block_diag(*(b[4] for b in blocks))
    return FusionModel(
        A=a,
        C=c[order],
        D=d,
        W=w,
        Q=(d * w) @ d.T,
        R=r[np.ix_(order, order)],
        x0=np.zeros(a.shape[0]),
        P0=np.diag(np.concatenate([b[5] for b in blocks])),
        states=tuple(states),
        measurements=tuple(rows[i] for i in order),
        noise=noise,
    )


# --- the gain schedule ----------------------------------------------------------------------


def riccati_step(
    a: np.ndarray, c: np.ndarray, q: np.ndarray, r: np.ndarray, p: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One tick of the covariance recursion: gain K_k and posterior P_k from P_{k−1}.

    .. math::

        P^- = A P A^\\top + Q,\\quad S = C P^- C^\\top + R,\\quad K = P^- C^\\top S^{-1},

        P_k = (I - KC)\\,P^-\\,(I - KC)^\\top + K R K^\\top \\quad\\text{(Joseph form)},

    symmetrized as (P + Pᵀ)/2 against rounding.
    """
    prior = a @ p @ a.T + q
    s = c @ prior @ c.T + r
    gain = np.linalg.solve(s, c @ prior).T
    i_kc = -gain @ c
    i_kc.flat[:: a.shape[0] + 1] += 1.0
    post = i_kc @ prior @ i_kc.T + gain @ r @ gain.T
    return gain, 0.5 * (post + post.T)


def steady_state_gain(
    a: np.ndarray, c: np.ndarray, q: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """(K_∞, prior P_∞) from the discrete algebraic Riccati equation, or None if it has none."""
    try:
        prior = scipy.linalg.solve_discrete_are(a.T, c.T, q, r)
    except (ValueError, np.linalg.LinAlgError):
        return None
    gain = np.linalg.solve(c @ prior @ c.T + r, c @ prior).T
    return gain, prior


class GainSchedule:
    """The data-independent gain sequence K_0, K_1, … of one model, shared by a batch.

    Built lazily: :meth:`ensure` extends the exact recursion (:func:`riccati_step`
    from P0) as the oldest batch element ages, each extension doubling the
    ages built (64 at first, at most 4096 at a time), so the cost is one
    covariance step per tick of the oldest element, whatever the batch size,
    until the freeze. The sequence is stored as knots of a piecewise-linear
    function of the age: a segment [a, e] is closed when the bound M·(e − a)²/8
    on its interpolation error (M the largest second difference of K inside
    it, entrywise; the discrete maximum principle) would exceed
    ε = ``tolerance``·max|K_∞|, so every gain handed out is within ε of the
    exact K_age entrywise; in the fast transient every age is a knot. At the
    end of an extension that reached age k, if max|K_k − K_∞| ≤ ε/2 (or
    K_k = K_{k−1} exactly), the gain is frozen: ages > k use K_∞ (or K_k).
    That they stay within ε of the exact gains assumes the remaining error
    keeps shrinking, as it does near K_∞, where it evolves as F^j δP (F^j)ᵀ
    with F = (I − K_∞C)A stable.

    Memory is 2·n·m floats per knot (a few thousand knots for 10⁵ ages at
    ε = 1e-9·max|K_∞|); time about 20 µs per age.

    Attributes
    ----------
    frozen_age : int or None
        The age from which the gain is frozen (None: not reached yet).
    frozen_gain : ndarray or None
    steady_gain, steady_prior : ndarray or None
        K_∞ and the prior P_∞ from the DARE (None where the model has none).
    """

    def __init__(
        self,
        a: np.ndarray,
        c: np.ndarray,
        q: np.ndarray,
        r: np.ndarray,
        p0: np.ndarray,
        tolerance: float,
    ) -> None:
        self._model = (a, c, q, r)
        steady = steady_state_gain(a, c, q, r)
        self.steady_gain, self.steady_prior = steady if steady is not None else (None, None)
        self.tolerance = tolerance
        self._p = p0.copy()
        self._next = 0
        n, m = a.shape[0], c.shape[0]
        self._ages = np.zeros(64, dtype=np.int64)
        self._knots = np.zeros((64, 2, n, m))  # [knot, (gain, slope per age), n, m]
        self._count = 0
        self._abs_tol = math.nan
        self._start = 0  # age where the open segment starts
        self._prev: np.ndarray | None = None
        self._diff: np.ndarray | None = None
        self._curvature = 0.0
        self.frozen_age: int | None = None
        self.frozen_gain: np.ndarray | None = None
        self.ensure(0)

    @property
    def built_through(self) -> float:
        """The largest age whose gain is available (inf once frozen)."""
        return math.inf if self.frozen_age is not None else self._next - 1

    @property
    def knots(self) -> int:
        """Number of stored knots (memory: 2·n·m floats each)."""
        return self._count

    def ensure(self, age: int) -> None:
        """Extend the schedule until the gain of ``age`` is available."""
        while self.frozen_age is None and self._next - 1 < age:
            self._extend(min(max(self._next, _CHUNK[0]), _CHUNK[1]))

    def gains(self, ages: np.ndarray) -> np.ndarray:
        """K for each age, (B, n, m); call :meth:`ensure` (ages.max()) first."""
        knot_ages = self._ages[: self._count]
        j = np.searchsorted(knot_ages, ages, side="right") - 1
        knot = self._knots[j]
        return knot[:, 0] + (ages - knot_ages[j])[:, None, None] * knot[:, 1]

    def gain(self, age: int) -> np.ndarray:
        """K of one age, (n, m), by the same interpolation as :meth:`gains`."""
        j = bisect.bisect_right(self._ages, age, 0, self._count) - 1
        offset = age - int(self._ages[j])
        knot = self._knots[j]
        return knot[0] if offset == 0 else knot[0] + offset * knot[1]

    def _add_knot(self, age: int, gain: np.ndarray) -> None:
        if self._count == self._ages.size:
            grow = self._ages.size
            self._ages = np.concatenate([self._ages, np.zeros(grow, dtype=np.int64)])
            self._knots = np.concatenate([self._knots, np.zeros_like(self._knots)])
        if self._count:
            last = self._count - 1
            self._knots[last, 1] = (gain - self._knots[last, 0]) / (age - self._ages[last])
        self._ages[self._count] = age
        self._knots[self._count] = (gain, 0.0 * gain)
        self._count += 1

    def _close_at(self, age: int, gain: np.ndarray) -> None:
        """End the open segment at ``age`` and start the next one there."""
        if age > self._ages[self._count - 1]:
            self._add_knot(age, gain)
        self._start = age
        self._curvature = 0.0

    def _extend(self, ticks: int) -> None:
        a, c, q, r = self._model
        first, last = self._next, self._next + ticks - 1
        p = self._p
        if first == 0:
            gain, p = riccati_step(a, c, q, r, p)
            scale = np.abs(self.steady_gain if self.steady_gain is not None else gain).max()
            self._abs_tol = self.tolerance * scale
            self._add_knot(0, gain)
            self._start, self._prev, self._diff = 0, gain, None
            first = 1
        start, prev, prev_diff, curvature = self._start, self._prev, self._diff, self._curvature
        bound = 8.0 * self._abs_tol
        for k in range(first, last + 1):
            gain, p = riccati_step(a, c, q, r, p)
            diff = gain - prev
            if k - 1 > start:
                # second difference at k − 1, inside the segment [start, k]
                curvature = max(curvature, float(np.abs(diff - prev_diff).max()))
                if curvature * (k - start) ** 2 > bound:
                    self._add_knot(k - 1, prev)
                    start, curvature = k - 1, 0.0
            prev, prev_diff = gain, diff
        self._p, self._prev, self._diff, self._next = p, prev, prev_diff, last + 1
        self._start, self._curvature = start, curvature
        self._close_at(last, prev)
        steady = self.steady_gain
        if steady is not None and np.abs(prev - steady).max() <= 0.5 * self._abs_tol:
            self._freeze(last + 1, steady)
        elif prev_diff is not None and not prev_diff.any():
            self._freeze(last + 1, prev)

    def _freeze(self, age: int, gain: np.ndarray) -> None:
        self._add_knot(age, gain)
        self.frozen_age = age
        self.frozen_gain = gain
        self._next = age + 1


_SCHEDULES: dict[bytes, GainSchedule] = {}
_SCHEDULE_CACHE_SIZE = 8


def gain_schedule(model: FusionModel, tolerance: float) -> GainSchedule:
    """The (process-wide cached) gain schedule of ``model``; filters of one model share it."""
    key = (
        b"".join(
            np.ascontiguousarray(x).tobytes()
            for x in (model.A, model.C, model.Q, model.R, model.P0)
        )
        + np.float64(tolerance).tobytes()
    )
    schedule = _SCHEDULES.pop(key, None)
    if schedule is None:
        schedule = GainSchedule(model.A, model.C, model.Q, model.R, model.P0, tolerance)
        if len(_SCHEDULES) >= _SCHEDULE_CACHE_SIZE:
            _SCHEDULES.pop(next(iter(_SCHEDULES)))
    _SCHEDULES[key] = schedule
    return schedule


# --- the filter -----------------------------------------------------------------------------

_ESTIMATE_FIELDS = ("rate", "angle", "gyro_drift", "angular_acceleration", "accel_drift")
_GYRO_COLUMNS = np.array(GYRO_COMPONENT)


class FusionLayout:
    """How the fusion model's z is read from a Measurement and x written to an Estimate.

    Shared by :class:`FusionKalmanFilter` and the default
    :class:`~gimbal_sim.filters.filterpy_adapter.FilterPyAdapter`.
    """

    def __init__(self, model: FusionModel, geometry: SensorGeometry) -> None:
        self.geometry = geometry
        cols = [_CANDIDATE[row] for row in model.measurements]
        contiguous = cols == list(range(cols[0], cols[0] + len(cols)))
        self._z_cols = slice(cols[0], cols[-1] + 1) if contiguous else np.array(cols)
        # the estimate fields side by side, as x @ select + blank: a state one axis
        # lacks is NaN there (blank), every other column is exactly one state
        n = model.A.shape[0]
        self.fields = [
            name
            for name in _ESTIMATE_FIELDS
            if name == "rate" or any((a, name) in model.states for a in range(2))
        ]
        self._select = np.zeros((n, 2 * len(self.fields)))
        self._blank = np.zeros(2 * len(self.fields))
        for f, name in enumerate(self.fields):
            for a in range(2):
                if (a, name) in model.states:
                    self._select[model.states.index((a, name)), 2 * f + a] = 1.0
                else:
                    self._blank[2 * f + a] = np.nan

    def measurement_vector(self, measurement: Measurement) -> np.ndarray:
        """z (B, m), the rows of ``model.measurements``, from one tick's measurement."""
        angle, alpha = pair_angle_and_acceleration(measurement.accel_pairs, self.geometry)
        rates = measurement.gyro[:, _GYRO_COLUMNS]
        return np.concatenate((angle, rates, alpha), axis=1)[:, self._z_cols]

    def estimate(self, x: np.ndarray, rejected: np.ndarray | None = None) -> Estimate:
        """The Estimate of states x (B, n)."""
        out = x @ self._select + self._blank
        return Estimate(
            rejected=rejected,
            **{name: out[:, 2 * f : 2 * f + 2] for f, name in enumerate(self.fields)},
        )


class FusionKalmanFilter(FilterBase):
    """The paper's information-fusion Kalman filter on both axes, for B gimbals at once.

    Parameters
    ----------
    spec : FusionKalmanSpec, optional
    gyro, accelerometer : sensor specs, optional
        Anything with the attributes of :class:`gimbal_sim.sensors.GyroSpec`
        (``quantization``, ``angle_random_walk``, ``bias_instability``,
        ``rate_random_walk``, ``bias``, ``output_rate``; optionally ``lsb``,
        ``turn_on_bias``, ``bias_instability_band``) and of
        ``AccelerometerSpec`` (``velocity_random_walk``,
        ``acceleration_random_walk`` instead of the gyro's white and walk
        terms). Needed for every noise value the spec leaves None.
    geometry : SensorGeometry, optional
        The pair distances and gravity the filter assumes in θ_acc, α_acc and
        in Q and R: configuration, not truth (the nominal model's,
        :data:`~gimbal_sim.signals.NOMINAL_GEOMETRY`, by default).

    Notes
    -----
    Per tick, for all batch elements at once (x is (B, n)):

    .. math::

        x^- = A x,\\qquad x \\leftarrow x^- + K_{\\text{age}}\\,(z - C x^-),

    with z assembled from the gyro (IMU z for azimuth, y for elevation) and
    :func:`~gimbal_sim.signals.pair_angle_and_acceleration`, and K_age from the
    shared :class:`GainSchedule`. Once every element's age is past the freeze
    the update is x ← (I − K_∞C)A·x + K_∞·z, two matrix products for the whole
    batch. A rejected element gets x ← A·x. The estimate gives every state the
    model has; a state one axis lacks is NaN in that column, and a field no
    axis has is None. The model is built at the full reset (``dt`` and the
    pair distances enter Q and R), then checked (see :func:`fusion_model`);
    the schedule is shared by every filter of the same model in the process.
    """

    def __init__(
        self,
        spec: FusionKalmanSpec | None = None,
        gyro: Any = None,
        accelerometer: Any = None,
        geometry: SensorGeometry | None = None,
    ) -> None:
        self.spec = spec or FusionKalmanSpec()
        super().__init__(self.spec.on_nonfinite)
        self.gyro, self.accelerometer = gyro, accelerometer
        self.geometry = check_geometry(geometry)
        # fail now, not at reset, on a missing sensor spec or attribute: a trial
        # derivation with a placeholder dt (the real one comes at reset)
        noise_levels(self.spec, 1e-3, self.geometry, gyro, accelerometer)
        self.model: FusionModel | None = None
        self.schedule: GainSchedule | None = None

    @property
    def state(self) -> np.ndarray:
        """Current state estimates (B, n), ordered as ``model.states``."""
        return self._x.copy()

    @property
    def ages(self) -> np.ndarray:
        """Ticks since each element's reset (B,), the index into the gain schedule."""
        return self._age.copy()

    def _setup(self, batch, dt) -> None:
        self.model = model = fusion_model(
            self.spec, dt, self.geometry, self.gyro, self.accelerometer
        )
        self.schedule = gain_schedule(model, self.spec.gain_tolerance)
        self.layout = FusionLayout(model, self.geometry)
        self._at, self._ct = model.A.T.copy(), model.C.T.copy()
        self._x = np.zeros((batch, model.A.shape[0]))
        self._age = np.zeros(batch, dtype=np.int64)
        self._frozen = False
        self._fused: tuple[np.ndarray, np.ndarray] | None = None

    def _reset_elements(self, indices: np.ndarray | None) -> None:
        rows = slice(None) if indices is None else indices
        self._x[rows] = self.model.x0
        self._age[rows] = 0
        self._frozen = False
        if self.schedule.frozen_age == 0:
            self._freeze()

    def step(self, measurement: Measurement) -> Estimate:
        self._check(measurement)
        z = self.layout.measurement_vector(measurement)
        rejected = self._screen(z)
        if self._frozen:
            # x ← (I − K∞C)A·x + K∞·z, one product each for the whole batch
            transition, gain = self._fused
            x = self._x @ transition + z @ gain
            if rejected.any():
                x[rejected] = self._x[rejected] @ self._at
            self._age += 1
        else:
            x = self._x @ self._at
            innovation = z - x @ self._ct
            if rejected.any():
                innovation[rejected] = 0.0
            schedule = self.schedule
            youngest, oldest = int(self._age.min()), int(self._age.max())
            schedule.ensure(oldest)
            if youngest == oldest:  # e.g. a batch reset together: one gain for all
                x += innovation @ schedule.gain(oldest).T
            else:
                x += np.matmul(schedule.gains(self._age), innovation[:, :, None])[:, :, 0]
            self._age += 1
            if schedule.frozen_age is not None and youngest + 1 >= schedule.frozen_age:
                self._freeze()
        self._x = x
        return self.layout.estimate(x, rejected)

    def _freeze(self) -> None:
        gain = self.schedule.frozen_gain
        model = self.model
        self._fused = (((np.eye(len(gain)) - gain @ model.C) @ model.A).T.copy(), gain.T.copy())
        self._frozen = True
