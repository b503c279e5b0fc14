"""Sensor records of a prescribed elevation motion, and the filters the studies compare.

The filtering studies (static, dynamic, response speed) judge a filter by its
output against the true rate. That error does not depend on how the motion
came about, so these studies prescribe the true elevation motion θ(t), ω(t),
α(t) directly and run the preset's own sensor models on it
(:class:`~gimbal_sim.sensors.GyroModel`,
:class:`~gimbal_sim.sensors.AccelerometerModel`), without physics: the gyro
(IMU y) reads ω, each elevation pair member reads its tangential specific
force a± = −g·sin θ ± d·α plus its own noise and the pair's antisymmetric bias
±b_p, exactly the signals the plant and :class:`~gimbal_sim.sensors.SensorSuite`
give (``models/README.md``). The azimuth axis is still. An optional common-mode
noise of std σ_θ·g on both members of the elevation pair adds white noise of
std σ_θ (rad) to the angle θ_acc = asin(−(a₊ + a₋)/(2g)) and none to α_acc: the
knob of the angle-noise sweep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy import signal

from gimbal_sim.filters import (
    ForwardLinearPredictor,
    ForwardLinearPredictorSpec,
    FusionKalmanFilter,
    LowPassFilter,
    run_filter,
)
from gimbal_sim.filters.kalman import FusionKalmanSpec, noise_levels
from gimbal_sim.scenario.loader import load_scenario
from gimbal_sim.sensors import AccelerometerModel, GyroModel, SensorSuiteSpec
from gimbal_sim.signals import NOMINAL_GEOMETRY, Measurement
from gimbal_sim.stages import Filter

ELEVATION = 1
"""Axis index of the elevation (pitch) axis, the paper's."""

FILTERS = ("kalman", "flp", "lowpass")
"""The filters every filtering study compares with the raw gyro."""


@dataclass(frozen=True)
class Motion:
    """A true elevation motion sampled at ``dt``: arrays (B, T), rad, rad/s, rad/s²."""

    angle: np.ndarray
    rate: np.ndarray
    acceleration: np.ndarray
    dt: float

    @property
    def time(self) -> np.ndarray:
        """Sample times (T,), s."""
        return np.arange(self.rate.shape[1]) * self.dt


def still(batch: int, ticks: int, dt: float) -> Motion:
    """The platform at rest (the paper's static tests)."""
    zero = np.zeros((batch, ticks))
    return Motion(zero, zero, zero, dt)


def sine_rate(batch: int, ticks: int, dt: float, amplitude: float, frequency: float) -> Motion:
    """ω = A·sin(2πft) (rad/s), θ and α its exact integral and derivative."""
    t = np.arange(ticks) * dt
    w = 2.0 * math.pi * frequency
    one = np.ones((batch, 1))
    return Motion(
        one * amplitude / w * (1.0 - np.cos(w * t)),
        one * amplitude * np.sin(w * t),
        one * amplitude * w * np.cos(w * t),
        dt,
    )


def random_rate(
    batch: int, ticks: int, dt: float, rms: float, bandwidth: float, rng: np.random.Generator
) -> Motion:
    """A broadband random rate: white noise through a 4th-order Butterworth low-pass.

    The paper's hand-driven random motion (§4.1.2), scaled to ``rms`` (rad/s) per
    gimbal; θ is its running (trapezoidal) integral, α its central difference.
    """
    sos = signal.butter(4, bandwidth, fs=1.0 / dt, output="sos")
    rate = signal.sosfilt(sos, rng.standard_normal((batch, ticks)), axis=1)
    rate *= rms / rate.std(axis=1, keepdims=True)
    angle = np.concatenate(
        [np.zeros((batch, 1)), np.cumsum(0.5 * (rate[:, 1:] + rate[:, :-1]) * dt, axis=1)], 1
    )
    return Motion(angle, rate, np.gradient(rate, dt, axis=1), dt)


def sensor_record(
    sensors: SensorSuiteSpec,
    motion: Motion,
    rng: np.random.Generator,
    angle_noise: float = 0.0,
) -> Measurement:
    """What the preset's gyro and elevation pair report for ``motion`` (a filter record).

    Parameters
    ----------
    sensors : SensorSuiteSpec
        The preset; its sensors must output at 1/``motion.dt`` or a divisor of it.
    motion : Motion
    rng : numpy.random.Generator
        The gyro draws first, then the accelerometers, then the common-mode noise.
    angle_noise : float
        σ_θ (rad) of extra white angle noise (common mode on the elevation pair).

    Returns
    -------
    Measurement
        Arrays (B, T, ...): ``gyro`` (rad/s), ``accel_pairs`` (m/s²), ``encoder`` (rad).
    """
    batch, ticks = motion.rate.shape
    fs = 1.0 / motion.dt
    g = NOMINAL_GEOMETRY.gravity
    d = float(sensors.pair_distance or NOMINAL_GEOMETRY.pair_distance[ELEVATION])
    gyro = GyroModel(sensors.gyro)
    gyro.reset(batch, fs, rng)
    true_rate = np.zeros((batch, ticks, 3))
    true_rate[:, :, 1] = motion.rate  # IMU y measures the elevation rate
    measured = gyro.run(true_rate)
    force = np.zeros((batch, ticks, 2, 2, 3))  # [batch, tick, axis, member, xyz]
    tangential = -g * np.sin(motion.angle)
    force[:, :, ELEVATION, 0, 0] = tangential + d * motion.acceleration
    force[:, :, ELEVATION, 1, 0] = tangential - d * motion.acceleration
    bias = np.broadcast_to(np.asarray(sensors.pair_bias, dtype=float), (2,))
    offset = np.zeros((batch, 2, 2, 3))
    offset[:, :, 0, 0], offset[:, :, 1, 0] = bias, -bias
    members = AccelerometerModel(sensors.accelerometer)
    members.reset(4 * batch, fs, rng)
    rows = force.transpose(0, 2, 3, 1, 4).reshape(4 * batch, ticks, 3)
    pairs = members.run(rows, offset.reshape(4 * batch, 3))[:, :, 0]
    pairs = pairs.reshape(batch, 2, 2, ticks).transpose(0, 3, 1, 2).copy()
    if angle_noise > 0:
        pairs[:, :, ELEVATION, :] += (angle_noise * g * rng.standard_normal((batch, ticks)))[
            :, :, None
        ]
    encoder = np.zeros((batch, ticks, 2))
    encoder[:, :, ELEVATION] = motion.angle
    return Measurement(
        time=np.broadcast_to(motion.time, (batch, ticks)).copy(),
        gyro=measured,
        accel_pairs=pairs,
        encoder=encoder,
    )


def kalman_spec() -> FusionKalmanSpec:
    """The Kalman spec of the ``paper-static`` scenario (its assumed drift random walks)."""
    return load_scenario("paper-static").filter


def kalman_for(sensors: SensorSuiteSpec, angle_noise: float = 0.0) -> FusionKalmanSpec:
    """:func:`kalman_spec` for ``sensors``: the α-drift prior from the pair bias, σ_θ added.

    The pair's antisymmetric bias b_p (m/s²) is an α drift of b_p/d that the
    accelerometer spec does not carry; its size is the prior's std (the
    filter's spec asks for it there), so the drift estimate can converge.
    ``angle_noise`` (rad), the extra σ_θ :func:`sensor_record` injects, is
    added in quadrature to the filter's own angle-noise level.
    """
    d = float(sensors.pair_distance or NOMINAL_GEOMETRY.pair_distance[ELEVATION])
    bias = np.abs(np.broadcast_to(np.asarray(sensors.pair_bias, dtype=float), (2,))) / d
    spec = kalman_spec()
    if np.any(bias > 0):
        spec = replace(spec, initial_accel_drift_std=tuple(float(b) for b in bias))
    if angle_noise > 0:
        own = noise_levels(spec, 1e-3, NOMINAL_GEOMETRY, sensors.gyro, sensors.accelerometer)
        spec = replace(spec, angle_noise=math.hypot(float(own.angle[ELEVATION]), angle_noise))
    return spec


def make_filters(
    sensors: SensorSuiteSpec, flp_order: int, flp_step: float, angle_noise: float = 0.0
) -> dict[str, Filter]:
    """The three compared filters for ``sensors``: Kalman, FLP (NLMS, K, μ), 20 Hz low-pass."""
    return {
        "kalman": FusionKalmanFilter(
            kalman_for(sensors, angle_noise), sensors.gyro, sensors.accelerometer
        ),
        "flp": ForwardLinearPredictor(
            ForwardLinearPredictorSpec(order=flp_order, step_size=flp_step)
        ),
        "lowpass": LowPassFilter(),
    }


def filtered(filters: dict[str, Filter], record: Measurement, dt: float) -> dict[str, object]:
    """Each filter's Estimate over ``record`` from a fresh reset (arrays (B, T, 2))."""
    out = {}
    batch = record.time.shape[0]
    for name, f in filters.items():
        f.reset(batch, dt)
        out[name] = run_filter(f, record)
    return out


def error_variance(rate: np.ndarray, truth: np.ndarray, start: int) -> float:
    """Variance of (rate − truth) from tick ``start`` on, per gimbal, averaged (rad/s)²."""
    return float(np.var(rate[:, start:] - truth[:, start:], axis=1).mean())
