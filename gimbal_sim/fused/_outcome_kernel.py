"""The environment's observation and reward of a fused tick (:func:`gimbal_sim.kernels.kernel`)."""

from __future__ import annotations

import math

import numpy as np

from gimbal_sim.kernels import kernel


@kernel
def observe_and_reward(
    rate,
    gyro,
    gyro_columns,
    pairs,
    encoder,
    command,
    drift,
    previous_action,
    geometry,
    offsets,
    low,
    high,
    error,
    pointing_error,
    torque,
    scales,
    weights,
    obs,
    reward,
):
    """The environment's observation and reward of a tick, row by row, as
    ``gimbal_sim.env.observation.observe`` and ``GimbalTask._reward`` compute them.

    obs (B, n) float32: the estimated rates, the gyro's axis rates (columns
    ``gyro_columns``), the elevation pair angle asin(clip(−(a₊ + a₋)/(2g), ±1)),
    the pair angular accelerations (a₊ − a₋)/(2d), the encoders, the command,
    the drift estimate (``drift`` empty: zeros) and the previous action, each
    field from its index in ``offsets``
    (:data:`gimbal_sim.env.observation.OBSERVATION_OFFSETS`, the layout's one
    definition); a non-finite element reads 0, then each is clamped to
    [low, high].

    reward (B,): −Σₜ wₜ Σₐ (xₜₐ/sₜₐ)² over the rate error, the pointing error
    and the torque (``scales`` (6,), ``weights`` (3,), the task's weights already
    halved), each sum left to right.
    """
    distance, gravity = geometry[0:2], geometry[2]
    size = obs.shape[1]
    row = np.empty(size)
    for i in range(rate.shape[0]):
        sine = (pairs[i, 1, 0] + pairs[i, 1, 1]) * (-0.5 / gravity)
        row[offsets.pair_angle] = math.asin(min(max(sine, -1.0), 1.0))  # elevation only
        for axis in range(2):
            row[offsets.estimated_rate + axis] = rate[i, axis]
            row[offsets.gyro_rate + axis] = gyro[i, gyro_columns[axis]]
            alpha = (pairs[i, axis, 0] - pairs[i, axis, 1]) / (2.0 * distance[axis])
            row[offsets.pair_angular_acceleration + axis] = alpha
            row[offsets.encoder + axis] = encoder[i, axis]
            row[offsets.rate_command + axis] = command[i, axis]
            row[offsets.gyro_drift_estimate + axis] = drift[i, axis] if drift.size else 0.0
            row[offsets.previous_action + axis] = previous_action[i, axis]
        for j in range(size):
            value = row[j] if math.isfinite(row[j]) else 0.0
            obs[i, j] = min(max(value, np.float64(low[j])), np.float64(high[j]))
        total = 0.0
        for term in range(3):
            if term == 0:
                a, b = error[i, 0] / scales[0], error[i, 1] / scales[1]
            elif term == 1:
                a, b = pointing_error[i, 0] / scales[2], pointing_error[i, 1] / scales[3]
            else:
                a, b = torque[i, 0] / scales[4], torque[i, 1] / scales[5]
            weighted = (a * a + b * b) * weights[term]
            total = weighted if term == 0 else total + weighted
        reward[i] = -total
