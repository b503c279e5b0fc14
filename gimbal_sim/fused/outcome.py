"""The environment's observation and reward of a fused loop's tick (:mod:`gimbal_sim.fused`)."""

from __future__ import annotations

import numpy as np

from gimbal_sim.env.observation import OBSERVATION_OFFSETS, OBSERVATION_SIZE
from gimbal_sim.fused._outcome_kernel import observe_and_reward
from gimbal_sim.loop import Tick
from gimbal_sim.signals import GYRO_COLUMNS, SensorGeometry


class FusedOutcome:
    """The environment's observation and reward of a fused loop's tick in one kernel call
    (:func:`gimbal_sim.fused._outcome_kernel.observe_and_reward`): what
    :func:`~gimbal_sim.env.observation.observe` and the task's reward compute, to rounding
    (libm's asin for the pair angle, as the fused filter uses).

    Parameters
    ----------
    geometry : SensorGeometry
    low, high : ndarray, shape (:data:`~gimbal_sim.env.observation.OBSERVATION_SIZE`,)
        The observation's bounds.
    scales : ndarray, shape (6,)
        The reward's normalising scales: rate error, pointing error, torque, per axis.
    weights : ndarray, shape (3,)
        The reward's weights of the three terms.
    """

    def __init__(
        self,
        geometry: SensorGeometry,
        low: np.ndarray,
        high: np.ndarray,
        scales: np.ndarray,
        weights: np.ndarray,
    ) -> None:
        self._geometry = np.array([*geometry.pair_distance, geometry.gravity])
        self._low, self._high = low, high
        self._scales, self._weights = scales, weights
        self._no_drift = np.empty((0, 2))

    def __call__(
        self,
        tick: Tick,
        previous_action: np.ndarray,
        error: np.ndarray,
        pointing_error: np.ndarray,
        torque: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Observation (B, :data:`~gimbal_sim.env.observation.OBSERVATION_SIZE`) float32 and
        reward (B,) before divergence, both new arrays."""
        m, est = tick.measurement, tick.estimate
        batch = len(error)
        obs = np.empty((batch, OBSERVATION_SIZE), dtype=np.float32)
        reward = np.empty(batch)
        observe_and_reward(
            est.rate,
            m.gyro,
            GYRO_COLUMNS,
            m.accel_pairs,
            m.encoder,
            tick.command,
            self._no_drift if est.gyro_drift is None else est.gyro_drift,
            previous_action,
            self._geometry,
            OBSERVATION_OFFSETS,
            self._low,
            self._high,
            error,
            pointing_error,
            torque,
            self._scales,
            self._weights,
            obs,
            reward,
        )
        return obs, reward
