"""The fusion filter stays consistent with noise levels from Gauss–Markov and sinusoid terms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from gimbal_sim.filters.kalman import FusionKalmanSpec, noise_levels
from gimbal_sim.filters.kalman.model import fusion_model
from gimbal_sim.sensors import AccelerometerModel, AccelerometerSpec, GyroModel, GyroSpec
from gimbal_sim.signals import GYRO_COMPONENT, NOMINAL_GEOMETRY

DT = 0.01
BATCH = 80
BURN_IN = 1500
"""Ticks before the first NIS sample: 15 s, three correlation times of the slow GM term."""
SPACING = 1500
"""Ticks between NIS samples (15 s ≫ every correlation time): nearly independent samples."""
SAMPLES = 10
STATIC = FusionKalmanSpec(angular_jerk_noise=1e-3)
"""The record is static: a jerk noise far below the sensor noise, so that NIS tests the
sensor-derived levels and not the tuning (the default 3 rad/s³/√Hz makes NIS ≈ 4.3 of 5)."""

GYRO = GyroSpec(
    angle_random_walk=2e-3,
    gauss_markov=[(2e-3, 5.0), (1.5e-2, 0.003)],  # one slow (a drift), one fast (white-like)
    sinusoids=[(2e-2, 13.0)],
)
ACCELEROMETER = AccelerometerSpec(
    velocity_random_walk=2e-3, acceleration_random_walk=1e-5, sinusoids=[(5e-3, 7.0)]
)
PLAIN_ACCELEROMETER = AccelerometerSpec(velocity_random_walk=2e-3, acceleration_random_walk=1e-5)


def test_terms_are_folded_into_white_and_drift_levels():
    plain = noise_levels(
        FusionKalmanSpec(),
        DT,
        NOMINAL_GEOMETRY,
        GyroSpec(angle_random_walk=2e-3),
        PLAIN_ACCELEROMETER,
    )
    levels = noise_levels(FusionKalmanSpec(), DT, NOMINAL_GEOMETRY, GYRO, ACCELEROMETER)
    white = (2e-3) ** 2 / DT + (1.5e-2) ** 2 + (2e-2) ** 2 / 2
    assert levels.gyro**2 == pytest.approx([white, white])
    walk = plain.gyro_drift**2 + 2 * (2e-3) ** 2 / 5.0
    assert levels.gyro_drift**2 == pytest.approx(walk)
    member = (2e-3) ** 2 / DT + (5e-3) ** 2 / 2
    assert levels.angular_acceleration**2 == pytest.approx(2 * member / (2 * 0.05) ** 2)


def _measurements(model, rng):
    """z (BATCH, ticks, m) of a static gimbal, in the order of ``model.measurements``."""
    ticks = BURN_IN + SPACING * SAMPLES
    gyro = GyroModel(GYRO)
    gyro.reset(BATCH, 1.0 / DT, rng)
    rates = gyro.run(np.zeros((BATCH, ticks, 3)))
    members = AccelerometerModel(ACCELEROMETER)
    members.reset(4 * BATCH, 1.0 / DT, rng)
    # (B, ticks, axis, ±): the sensitive x axis of each pair member, at rest (θ = 0, α = 0)
    a = members.run(np.zeros((4 * BATCH, ticks, 3)))[:, :, 0].reshape(BATCH, 2, 2, ticks)
    a = a.transpose(0, 3, 1, 2)
    d, g = NOMINAL_GEOMETRY.pair_distance, NOMINAL_GEOMETRY.gravity
    columns = []
    for axis, name in model.measurements:
        if name == "rate":
            columns.append(rates[:, :, GYRO_COMPONENT[axis]])
        elif name == "angle":
            columns.append(np.arcsin(-(a[:, :, axis, 0] + a[:, :, axis, 1]) / (2 * g)))
        else:
            columns.append((a[:, :, axis, 0] - a[:, :, axis, 1]) / (2 * d[axis]))
    return np.stack(columns, axis=2)


def test_filter_stays_consistent_on_a_record_of_that_spec():
    model = fusion_model(STATIC, DT, NOMINAL_GEOMETRY, GYRO, ACCELEROMETER)
    z = _measurements(model, np.random.default_rng(5))
    a, c, q, r = model.A, model.C, model.Q, model.R
    x = np.tile(model.x0, (BATCH, 1))
    p = model.P0.copy()
    nis = []
    for k in range(z.shape[1]):
        # the textbook recursion (as filterpy's): the covariance is shared by the batch
        x, p = x @ a.T, a @ p @ a.T + q
        s = c @ p @ c.T + r
        innovation = z[:, k] - x @ c.T
        gain = p @ c.T @ np.linalg.inv(s)
        x = x + innovation @ gain.T
        p = (np.eye(len(p)) - gain @ c) @ p
        if k >= BURN_IN and (k - BURN_IN) % SPACING == 0:
            nis.append(np.einsum("bi,ij,bj->b", innovation, np.linalg.inv(s), innovation))
    nis = np.concatenate(nis)
    m = c.shape[0]
    count = nis.size
    low, high = chi2.ppf([0.025, 0.975], count * m) / count
    assert low <= nis.mean() <= high, (nis.mean(), low, high, m)
