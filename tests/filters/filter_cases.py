"""Shared set-up of the filter tests: the sensor geometry and the Kalman filter they use."""

from __future__ import annotations

import math

import numpy as np

from gimbal_sim.filters import FusionKalmanSpec
from gimbal_sim.signals import SensorGeometry

DEG = math.pi / 180.0
DT = 1e-3
GEOMETRY = SensorGeometry(np.array([0.05, 0.05]))


def kalman_spec(gain_tolerance: float) -> FusionKalmanSpec:
    """The tests' fusion filter (gyro 1 °/s, acceleration √5 °/s², drifts 1 and 10 °/s),
    its gain schedule built to ``gain_tolerance``·max|K∞|: 1e-9 to hold the exact gains,
    1e-2 to freeze after a few hundred ticks."""
    return FusionKalmanSpec(
        gyro_noise=1.0 * DEG,
        acceleration_noise=math.sqrt(5.0) * DEG,
        angle_noise=2e-4,
        gyro_drift_noise=1.0 * DEG,
        accel_drift_noise=10.0 * DEG,
        initial_gyro_drift_std=0.5 * DEG,
        initial_accel_drift_std=1.0 * DEG,
        gain_tolerance=gain_tolerance,
    )
