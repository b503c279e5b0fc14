"""The sensor stage of the closed loop: gyro, four pair accelerometers, two encoders.

**The kernel.** One gimbal's tick is one compiled function, which both paths
execute (the stage-kernel contract of :mod:`gimbal_sim.kernels`)::

    suite_row(state, gimbal, imu_rate, imu_force, accel_force, joint_angle,
              gyro, pairs, encoder, reading) -> status

``state`` is :meth:`SensorSuite.kernel_state` (a :class:`SensorSuiteState`);
the truth of gimbal ``gimbal``: ``imu_rate`` (3,), ``imu_specific_force``
(3,), ``accel_force`` (4, 3) the specific force at the pair accelerometers
(azimuth plus, minus, elevation plus, minus: ``accel_specific_force``
reshaped), ``joint_angle`` (2,); its measurement, written: ``gyro`` (3,),
``pairs`` (2, 2), ``encoder`` (2,); ``reading`` (3,) is scratch. Every array
float64. It runs :func:`~gimbal_sim.sensors.kernels.sensor_row` for the gyro
(row ``gimbal``) and the accelerometers (rows 4·gimbal … 4·gimbal + 3) and
rounds the encoders, and returns :data:`~gimbal_sim.kernels.OK`, or
:data:`~gimbal_sim.kernels.HAND_OVER` with nothing changed where a noise
stream has no sample ready (call :meth:`SensorSuite.ensure` first).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from gimbal_sim.kernels import HAND_OVER, OK, kernel
from gimbal_sim.sensors.kernels import InertialSensorState, sensor_ready, sensor_row
from gimbal_sim.sensors.models import AccelerometerModel, GyroModel
from gimbal_sim.sensors.stream import noise_short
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


class SensorSuiteState(NamedTuple):
    """The live arrays of a :class:`SensorSuite` that :func:`suite_row` reads and updates."""

    gyro: InertialSensorState
    """The gyro's, one row per gimbal."""
    accelerometers: InertialSensorState
    """The accelerometers', rows 4i … 4i + 3 for gimbal i."""
    pair_offset: np.ndarray
    """(4, 3) ± ``pair_bias`` added to each member's reading, m/s², or (4, 0): none."""
    encoder_resolution: float
    """rad (0: exact)."""


@kernel(counted=False)
def suite_row(
    state: SensorSuiteState,
    gimbal: int,
    imu_rate: np.ndarray,
    imu_force: np.ndarray,
    accel_force: np.ndarray,
    joint_angle: np.ndarray,
    gyro: np.ndarray,
    pairs: np.ndarray,
    encoder: np.ndarray,
    reading: np.ndarray,
) -> int:
    """One physics tick of gimbal ``gimbal``'s sensors (the module docstring): the
    gyro, the x reading of each pair accelerometer, and the encoders res·round(q/res)."""
    first = PAIR_MEMBERS * gimbal
    if not sensor_ready(state.gyro, gimbal):
        return HAND_OVER
    for k in range(PAIR_MEMBERS):
        if not sensor_ready(state.accelerometers, first + k):
            return HAND_OVER
    sensor_row(state.gyro, gimbal, imu_rate, imu_force, imu_force[:0], gyro)
    for k in range(PAIR_MEMBERS):
        force = accel_force[k]
        sensor_row(
            state.accelerometers, first + k, force, force[:0], state.pair_offset[k], reading
        )
        pairs[k // 2, k % 2] = reading[0]
    resolution = state.encoder_resolution
    for axis in range(2):
        q = joint_angle[axis]
        encoder[axis] = resolution * np.rint(q / resolution) if resolution > 0 else q
    return OK


@kernel(counted=False)
def suite_ready(state: SensorSuiteState, ticks: int) -> bool:
    """Whether every noise stream of the suite holds the samples of every gimbal's next
    ``ticks`` physics ticks (else :meth:`SensorSuite.ensure` refills): the check of
    ``ensure`` in one compiled call on the live arrays."""
    g, a = state.gyro, state.accelerometers
    return not (
        noise_short(g.rate_noise.position, g.rate_noise.end, ticks)
        or noise_short(g.angle_noise.position, g.angle_noise.end, ticks)
        or noise_short(a.rate_noise.position, a.rate_noise.end, ticks)
        or noise_short(a.angle_noise.position, a.angle_noise.end, ticks)
    )


@kernel(counted=False)
def _suite_rows(
    state: SensorSuiteState,
    imu_rate: np.ndarray,
    imu_force: np.ndarray,
    accel_force: np.ndarray,
    joint_angle: np.ndarray,
    gyro: np.ndarray,
    pairs: np.ndarray,
    encoder: np.ndarray,
    reading: np.ndarray,
) -> int:
    """:func:`suite_row` for every gimbal of the (B, ...) arrays (``reading`` (3,) scratch)."""
    for i in range(imu_rate.shape[0]):
        status = suite_row(
            state,
            i,
            imu_rate[i],
            imu_force[i],
            accel_force[i],
            joint_angle[i],
            gyro[i],
            pairs[i],
            encoder[i],
            reading,
        )
        if status != OK:
            return status
    return OK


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
        self._pair_offset = offset.reshape(PAIR_MEMBERS, 3) if np.any(bias) else np.empty((4, 0))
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
            self._state = self.kernel_state()
            return
        rows = require_reset_indices(indices, self.batch)
        self.gyro.reset(self.batch, self.physics_rate, rng, rows)
        members = (PAIR_MEMBERS * rows[:, None] + np.arange(PAIR_MEMBERS)).ravel()
        self.accelerometers.reset(PAIR_MEMBERS * self.batch, self.physics_rate, rng, members)

    def kernel_state(self) -> SensorSuiteState:
        """The live arrays that :func:`suite_row` reads and updates (the stage-kernel
        contract of :mod:`gimbal_sim.kernels`): take it again after a full reset and
        whenever :meth:`ensure` returns True."""
        if self.batch == 0:
            raise SpecError("SensorSuite: reset before kernel_state()")
        return SensorSuiteState(
            gyro=self.gyro.kernel_state(),
            accelerometers=self.accelerometers.kernel_state(),
            pair_offset=self._pair_offset,
            encoder_resolution=float(self.spec.encoder_resolution),
        )

    def ensure(self, ticks: int) -> bool:
        """Make the noise samples of every gimbal's next ``ticks`` physics ticks ready
        (:meth:`GyroModel.ensure`); True when :meth:`kernel_state` must be taken again."""
        for model in (self.gyro, self.accelerometers):
            model.ensure(ticks)
        # the models' states are replaced on a refill, whoever asked for it
        stale = (
            self._state.gyro is not self.gyro.kernel_state()
            or self._state.accelerometers is not self.accelerometers.kernel_state()
        )
        if stale:
            self._state = self.kernel_state()
        return stale

    def step(self, truth: PlantTruth) -> Measurement:
        """The measurement of this physics tick (:func:`suite_row` for every gimbal)."""
        batch = truth.imu_rate.shape[0]
        if batch != self.batch:
            raise SpecError(f"truth has batch {batch}, the sensors were reset for {self.batch}")
        imu_rate = _truth_rows(truth, "imu_rate", (batch, 3))
        imu_force = _truth_rows(truth, "imu_specific_force", (batch, 3))
        accel_force = _truth_rows(truth, "accel_specific_force", (batch, 2, 2, 3))
        joint_angle = _truth_rows(truth, "joint_angle", (batch, 2))
        self.ensure(1)
        gyro, pairs, encoder = np.empty((batch, 3)), np.empty((batch, 2, 2)), np.empty((batch, 2))
        status = _suite_rows(
            self._state,
            imu_rate,
            imu_force,
            accel_force.reshape(batch, PAIR_MEMBERS, 3),
            joint_angle,
            gyro,
            pairs,
            encoder,
            np.empty(3),
        )
        if status != OK:
            raise RuntimeError("a noise stream ran short after ensure(): a bug")
        return Measurement(time=truth.time.copy(), gyro=gyro, accel_pairs=pairs, encoder=encoder)


def _truth_rows(truth: PlantTruth, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """``truth.<name>`` as a C-ordered float64 array of ``shape``, or a SpecError naming it
    (the kernel reads it unchecked)."""
    array = np.ascontiguousarray(getattr(truth, name), dtype=float)
    if array.shape != shape:
        raise SpecError(f"truth.{name} has shape {array.shape}; {shape} is required")
    return array
