"""The observation vector: only what a real controller could see, in SI, float32.

====  ===============================  ==========  =========================================
idx   element                          unit        bound (±)
====  ===============================  ==========  =========================================
0-1   filter's rate estimate az, el    rad/s       the gyro's range
2-3   raw gyro rate az (IMU z), el (y) rad/s       the gyro's range
4     pair angle, elevation            rad         π/2 (asin of the pair's mean)
5-6   pair angular acceleration az,el  rad/s²      accelerometer range / d
7-8   encoder angle az, el             rad         2π az (it may wind), el's stop
9-10  rate command az, el              rad/s       the gyro's range
11-12 filter's gyro-drift estimate     rad/s       the gyro's range (0 where none)
13-14 previous action                  1           1
====  ===============================  ==========  =========================================

A part without a stated range (ideal presets, a user's sensor stage) gets
:data:`DEFAULT_RATE_RANGE` and :data:`DEFAULT_ACCEL_RANGE`. Values are
clipped into the bounds, and a non-finite value (a frozen, diverged gimbal)
reads 0, so the observation always lies in its space.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from gimbal_sim.signals import SensorGeometry, pair_angle_and_acceleration
from gimbal_sim.units import DEG, STANDARD_GRAVITY

OBSERVATION_NAMES = (
    "estimated_rate_azimuth",
    "estimated_rate_elevation",
    "gyro_rate_azimuth",
    "gyro_rate_elevation",
    "pair_angle_elevation",
    "pair_angular_acceleration_azimuth",
    "pair_angular_acceleration_elevation",
    "encoder_azimuth",
    "encoder_elevation",
    "rate_command_azimuth",
    "rate_command_elevation",
    "gyro_drift_estimate_azimuth",
    "gyro_drift_estimate_elevation",
    "previous_action_azimuth",
    "previous_action_elevation",
)

DEFAULT_RATE_RANGE = 2000.0 * DEG
"""rad/s: the bound of rate elements when the gyro states no range (a MEMS part's widest)."""

DEFAULT_ACCEL_RANGE = 16.0 * STANDARD_GRAVITY
"""m/s²: the bound used when the accelerometers state no range."""


def _range(value: float, default: float) -> float:
    return value if 0 < value < math.inf else default


def observation_bounds(
    gyro_range: float, accel_range: float, geometry: SensorGeometry, elevation_stop: float
) -> np.ndarray:
    """The upper bounds (15,) of the table above (the lower ones are their negatives)."""
    rate = _range(gyro_range, DEFAULT_RATE_RANGE)
    alpha = _range(accel_range, DEFAULT_ACCEL_RANGE) / np.asarray(geometry.pair_distance)
    return np.array(
        [
            rate,
            rate,
            rate,
            rate,
            math.pi / 2,
            alpha[0],
            alpha[1],
            2 * math.pi,
            elevation_stop,
            rate,
            rate,
            rate,
            rate,
            1.0,
            1.0,
        ],
        dtype=np.float32,
    )


def observation_space(high: np.ndarray) -> spaces.Box:
    return spaces.Box(-high, high, dtype=np.float32)


def observe(
    tick, previous_action: np.ndarray, geometry: SensorGeometry, low: np.ndarray, high: np.ndarray
) -> np.ndarray:
    """The observations (B, 15) of a loop tick (:class:`gimbal_sim.loop.Tick`), within the
    bounds ``low`` and ``high`` (15,)."""
    m, est = tick.measurement, tick.estimate
    angle, alpha = pair_angle_and_acceleration(m.accel_pairs, geometry)
    drift = est.gyro_drift if est.gyro_drift is not None else np.zeros_like(est.rate)
    obs = np.concatenate(
        [
            est.rate,
            m.axis_rates(),
            angle[:, 1:],
            alpha,
            m.encoder,
            tick.command,
            drift,
            previous_action,
        ],
        axis=1,
    )
    # NaN and ±inf to 0, then clip: nan_to_num and np.clip give the same, slower
    obs = np.minimum(np.maximum(np.where(np.isfinite(obs), obs, 0.0), low), high)
    return obs.astype(np.float32)
