"""The model's noise from the sensor specs: Allan terms to Q and R (SI units throughout).

The discrete model (:mod:`gimbal_sim.filters.kalman.model`) takes its process
noise as W = diag(S_j/T, q_ω T, q_α T), the variances of the angular jerk and
of the two drift increments per tick, and its measurement noise as R =
diag(σ_θ², σ_g², σ_α²); this module gives those levels.

Unless overridden in :class:`~gimbal_sim.filters.kalman.spec.FusionKalmanSpec`,
with f_g, f_a the sensors' output rates (``output_rate``, or 1/T when it is 0 or inf), Q_g, N,
B, K the gyro's Allan coefficients (``quantization``, ``angle_random_walk``,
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

Gauss–Markov and sinusoid terms (``gauss_markov``, ``sinusoids`` of the
sensor spec) are folded into these levels rather than added as states, so the
model keeps the paper's five states per axis and its rank checks:

* a GM term (σ, T) with T·f ≥ 1 is slow at the sample rate: it adds
  2σ²/T to the drift random walk (q_ω, or q_α for the accelerometer), the
  intensity of its driving noise; for τ ≪ T its Allan variance is that
  random walk's, (2σ²/T)·τ/3, and the filter's drift estimate, which follows
  the drift over a window set by its gain, sees it as one. The random walk
  overstates the GM at τ ≫ T (the GM's variance stays σ²), which errs on the
  cautious side.
* a GM term with T·f < 1 decorrelates between samples: it adds its variance σ²
  to the per-sample white variance.
* a sinusoid of amplitude Ω₀ adds its mean power Ω₀²/2 to the white variance:
  right on average; its correlation makes the filter suboptimal, not
  overconfident.

Augmenting the drift state with each GM's dynamics would be exact for the GM
terms, but it changes the state vector every filter, controller and metric
reads, and does nothing for a tone; the fold keeps the model the paper's.

A vector-valued gyro term (x, y, z) gives each axis its own component (IMU z
for azimuth, y for elevation); an accelerometer term is read along the
member's sensitive axis x. A part's internal low-pass (``bandwidth``) is not
modelled: it lowers and colours the per-sample noise, so R is then
conservative. The pair's antisymmetric bias, if the sensor suite has one
apart from the accelerometer spec, belongs in ``initial_accel_drift_std``.

The jerk density S_j^{1/2} (``angular_jerk_noise``, rad/s³/√Hz) is a tuning
parameter, not a sensor property: it says how fast the angular acceleration
may change. See :class:`~gimbal_sim.filters.kalman.spec.FusionKalmanSpec` for
its default and the rationale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gimbal_sim.filters.kalman.spec import FusionKalmanSpec
from gimbal_sim.sensors.noise import FLICKER_FLOOR
from gimbal_sim.signals import GYRO_COMPONENT, SensorGeometry
from gimbal_sim.validation import SpecError

DEFAULT_BIAS_CORRELATION_TIME = 100.0
"""τ_B (s) when neither the spec nor the sensor's band gives one."""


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


def _folded_terms(spec: Any, index: int, fs: float) -> tuple[float, float]:
    """(white variance, drift random-walk intensity) the GM and sinusoid terms add (module doc)."""
    white, walk = 0.0, 0.0
    for term in getattr(spec, "gauss_markov", ()):
        variance = _component(term.sigma, index, "gauss_markov sigma") ** 2
        if term.correlation_time * fs >= 1.0:
            walk += 2.0 * variance / term.correlation_time
        else:
            white += variance
    for term in getattr(spec, "sinusoids", ()):
        white += _component(term.amplitude, index, "sinusoid amplitude") ** 2 / 2.0
    return white, walk


def _white_variance(spec: Any, white: str, index: int, kind: str, dt: float) -> float:
    """Per-sample variance N²f + 2Q²f² + LSB²/12 (+ folded terms) of one sensor channel."""
    fs = _rate(spec, dt)
    n = _component(_attribute(spec, white, kind), index, white)
    q = _component(_attribute(spec, "quantization", kind), index, "quantization")
    lsb = float(_attribute(spec, "lsb", kind, required=False) or 0.0)
    lsb = lsb if math.isfinite(lsb) else 0.0
    folded = _folded_terms(spec, index, fs)[0]
    return n * n * fs + 2.0 * q * q * fs * fs + lsb * lsb / 12.0 + folded


def _drift_walk(
    spec: Any, walk: str, index: int, kind: str, tau_spec: float | None, dt: float
) -> float:
    """q = K² + 3·(2 ln 2/π)·B²/τ_B (+ slow GM terms), the drift random-walk intensity."""
    k = _component(_attribute(spec, walk, kind), index, walk)
    b = _component(_attribute(spec, "bias_instability", kind), index, "bias_instability")
    tau = tau_spec
    if tau is None:
        band = getattr(spec, "bias_instability_band", None)
        tau = float(band[1]) if band is not None and float(band[1]) > 0 else None
    tau = DEFAULT_BIAS_CORRELATION_TIME if tau is None else tau
    folded = _folded_terms(spec, index, _rate(spec, dt))[1]
    return k * k + 3.0 * FLICKER_FLOOR * b * b / tau + folded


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
                _drift_walk(sensor, "rate_random_walk", GYRO_COMPONENT[a], "gyro", tau, dt)
                for a in range(2)
            ]
        )
    if spec.accel_drift_noise is not None:
        out["accel_drift"] = np.array(spec.accel_drift_noise)
    else:
        sensor = need(accelerometer, "accel_drift_noise", "accelerometer")
        q = _drift_walk(
            sensor, "acceleration_random_walk", 0, "accelerometer", spec.bias_correlation_time, dt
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
