"""The sensor stage of the closed loop: gyro, four pair accelerometers, two encoders."""

from __future__ import annotations

import numpy as np

from gimbal_sim.sensors.models import AccelerometerModel, GyroModel
from gimbal_sim.sensors.suite_spec import SensorSuiteSpec
from gimbal_sim.signals import Measurement, PlantTruth
from gimbal_sim.validation import (
    SpecError,
    require_batch,
    require_positive,
    require_reset_indices,
)

PAIR_MEMBERS = 4
"""Accelerometers per gimbal: (azimuth, elevation) × (plus, minus)."""


class SensorSuite:
    """Measurements of B gimbals from their truth, one physics tick at a time.

    =========================  ================================================
    Measurement field          source
    =========================  ================================================
    ``gyro`` (B, 3)            :class:`GyroModel` on ``truth.imu_rate``, with
                               ``truth.imu_specific_force`` for g-sensitivity
    ``accel_pairs`` (B, 2, 2)  x component (the sensitive axis) of an
                               :class:`AccelerometerModel` on each
                               ``truth.accel_specific_force[:, axis, member]``,
                               each of the 4 with its own noise, ± ``pair_bias``
    ``encoder`` (B, 2)         ``truth.joint_angle`` rounded to
                               ``encoder_resolution`` (exact when 0)
    =========================  ================================================

    Parameters
    ----------
    spec : SensorSuiteSpec
    physics_rate : float
        Physics tick rate (Hz): the sensors' input rate. Each sensor's
        ``output_rate`` must divide it; between outputs the sample is held.
    """

    def __init__(self, spec: SensorSuiteSpec, physics_rate: float) -> None:
        if not isinstance(spec, SensorSuiteSpec):
            raise SpecError(f"SensorSuite needs a SensorSuiteSpec, got {spec!r}")
        require_positive("physics_rate", physics_rate)
        self.spec = spec
        self.physics_rate = float(physics_rate)
        self.gyro = GyroModel(spec.gyro)
        self.accelerometers = AccelerometerModel(spec.accelerometer)
        self.gyro.check_rate(self.physics_rate)
        self.accelerometers.check_rate(self.physics_rate)
        bias = np.broadcast_to(np.asarray(spec.pair_bias, dtype=float), (2,))
        offset = np.zeros((2, 2, 3))
        offset[:, 0, 0] = bias
        offset[:, 1, 0] = -bias
        self._pair_offset = offset.reshape(PAIR_MEMBERS, 3) if np.any(bias) else None
        self.batch = 0

    def reset(
        self, batch: int, rng: np.random.Generator, indices: np.ndarray | None = None
    ) -> None:
        """Start ``batch`` gimbals' sensors, or restart only the gimbals ``indices``.

        The gyro draws from ``rng`` first (one row per gimbal), then the
        accelerometers (rows 4i … 4i + 3 for gimbal i: azimuth plus, minus,
        elevation plus, minus), each as :meth:`GyroModel.reset` says.
        A restart of ``indices`` draws what ``reset(len(indices), rng)``
        draws, so gimbal ``indices[k]`` gets what gimbal k of that reset gets.
        """
        batch = require_batch(batch)
        if indices is None:
            self.batch = batch
            self.gyro.reset(batch, self.physics_rate, rng)
            self.accelerometers.reset(PAIR_MEMBERS * batch, self.physics_rate, rng)
            return
        rows = require_reset_indices(indices, self.batch)
        self.gyro.reset(self.batch, self.physics_rate, rng, rows)
        members = (PAIR_MEMBERS * rows[:, None] + np.arange(PAIR_MEMBERS)).ravel()
        self.accelerometers.reset(PAIR_MEMBERS * self.batch, self.physics_rate, rng, members)

    def step(self, truth: PlantTruth) -> Measurement:
        """The measurement of this physics tick."""
        batch = truth.imu_rate.shape[0]
        if batch != self.batch:
            raise SpecError(f"truth has batch {batch}, the sensors were reset for {self.batch}")
        gyro = self.gyro.step(truth.imu_rate, truth.imu_specific_force)
        force = truth.accel_specific_force.reshape(PAIR_MEMBERS * batch, 3)
        offset = None
        if self._pair_offset is not None:
            offset = np.broadcast_to(self._pair_offset, (batch, PAIR_MEMBERS, 3))
            offset = offset.reshape(PAIR_MEMBERS * batch, 3)
        accel = self.accelerometers.step(force, offset)
        resolution = self.spec.encoder_resolution
        encoder = truth.joint_angle.copy()
        if resolution > 0:
            encoder = resolution * np.round(encoder / resolution)
        return Measurement(
            time=truth.time.copy(),
            gyro=gyro,
            accel_pairs=accel[:, 0].reshape(batch, 2, 2),
            encoder=encoder,
        )
