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

    obs (B, 15) float32: the estimated rates, the gyro's axis rates (columns
    ``gyro_columns``), the elevation pair angle asin(clip(−(a₊ + a₋)/(2g), ±1)),
    the pair angular accelerations (a₊ − a₋)/(2d), the encoders, the command,
    the drift estimate (``drift`` empty: zeros) and the previous action; a
    non-finite element reads 0, then each is clamped to [low, high].

    reward (B,): −Σₜ wₜ Σₐ (xₜₐ/sₜₐ)² over the rate error, the pointing error
    and the torque (``scales`` (6,), ``weights`` (3,), the task's weights already
    halved), each sum left to right.
    """
    distance, gravity = geometry[0:2], geometry[2]
    row = np.empty(15)
    for i in range(rate.shape[0]):
        row[0], row[1] = rate[i, 0], rate[i, 1]
        row[2], row[3] = gyro[i, gyro_columns[0]], gyro[i, gyro_columns[1]]
        sine = (pairs[i, 1, 0] + pairs[i, 1, 1]) * (-0.5 / gravity)
        row[4] = math.asin(min(max(sine, -1.0), 1.0))
        for axis in range(2):
            row[5 + axis] = (pairs[i, axis, 0] - pairs[i, axis, 1]) / (2.0 * distance[axis])
            row[7 + axis] = encoder[i, axis]
            row[9 + axis] = command[i, axis]
            row[11 + axis] = drift[i, axis] if drift.size else 0.0
            row[13 + axis] = previous_action[i, axis]
        for j in range(15):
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
