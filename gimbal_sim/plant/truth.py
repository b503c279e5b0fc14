"""What a row of the plant's ``sensordata`` holds: the columns of each true signal, and the
:class:`~gimbal_sim.signals.PlantTruth` of a step (the plant's, and the fused tick's).

Every field but two is a view of the step's stacked outputs: ``sensordata`` rows
(B, nsensordata) and the accelerations of the carrier and gimbal dofs (B, 8).
The two derived ones are the IMU-frame angular acceleration Rᵀα (B, 3) and
the line of sight (atan2(x_y, x_x), −asin(clip(x_z, ±1))) of the payload's
x axis (B, 2), rad: one row kernel, :func:`derive_row`, computes them on both
paths (the plant's step through :func:`plant_truth`, the fused tick directly).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from gimbal_sim.indexing import as_slice
from gimbal_sim.kernels import kernel
from gimbal_sim.plant.model import PAIR_SITES
from gimbal_sim.signals import CARRIER_CHANNELS, PlantTruth

Columns = dict[str, slice | np.ndarray]
"""Column indices of each truth field in a row of ``sensordata``."""


def sensor_columns(sensor: Mapping[str, range | slice]) -> Columns:
    """The :data:`Columns` of a model, from the ``sensordata`` span of each named sensor."""

    def cols(*names: str) -> slice | np.ndarray:
        return as_slice(
            np.concatenate([np.arange(sensor[n].start, sensor[n].stop) for n in names])
        )

    return {
        "imu_gyro": cols("imu_gyro"),
        "imu_accelerometer": cols("imu_accelerometer"),
        "payload_quat": cols("payload_quat"),
        "angacc": cols("payload_angacc"),
        "axes": cols("payload_xaxis", "payload_yaxis", "payload_zaxis"),
        "pairs": cols(*(name for pair in PAIR_SITES for name in pair)),
        "joint_angle": cols("azimuth_angle", "elevation_angle"),
        "joint_rate": cols("azimuth_rate", "elevation_rate"),
        "motor_torque": cols("azimuth_torque", "elevation_torque"),
        "carrier_position": cols(*(f"carrier_{c}_pos" for c in CARRIER_CHANNELS)),
        "carrier_velocity": cols(*(f"carrier_{c}_vel" for c in CARRIER_CHANNELS)),
    }


class SensorColumns(NamedTuple):
    """The first ``sensordata`` column of each truth the sensors measure (contiguous
    spans: :func:`sensor_spans`): what a sensor kernel reads of a truth row."""

    imu_rate: int
    """The IMU's true rate (3)."""
    imu_force: int
    """The IMU's specific force (3)."""
    pairs: int
    """The pair accelerometers' specific forces (4 × 3)."""
    angle: int
    """The gimbal joint angles (2)."""


def sensor_spans(columns: Columns) -> SensorColumns | None:
    """:class:`SensorColumns` of a model, or None where one of those truths is not one
    contiguous span of ``sensordata``."""
    spans = [columns[n] for n in ("imu_gyro", "imu_accelerometer", "pairs", "joint_angle")]
    if not all(isinstance(span, slice) for span in spans):
        return None
    return SensorColumns(*(span.start for span in spans))


class TruthRows(NamedTuple):
    """A step's truth as a kernel fills it, row by row (``GimbalPlant``'s ``record_row``),
    before :func:`assemble_truth` makes it a :class:`~gimbal_sim.signals.PlantTruth`."""

    time: np.ndarray
    """(B,) s, the time the step started from."""
    rows: np.ndarray
    """(B, nsensordata) the ``sensordata`` rows."""
    accelerations: np.ndarray
    """(B, 8) the accelerations of the carrier and gimbal dofs."""
    angular_acceleration: np.ndarray
    """(B, 3) Rᵀα (:func:`derive_row`)."""
    los_angles: np.ndarray
    """(B, 2) the line of sight (:func:`derive_row`)."""

    @classmethod
    def empty(cls, batch: int, sensordata: int, accelerations: int) -> TruthRows:
        """Uninitialised arrays for ``batch`` gimbals."""
        return cls(
            np.empty(batch),
            np.empty((batch, sensordata)),
            np.empty((batch, accelerations)),
            np.empty((batch, 3)),
            np.empty((batch, 2)),
        )

    def truth(self, columns: Columns) -> PlantTruth:
        """The :class:`~gimbal_sim.signals.PlantTruth` these rows hold."""
        return assemble_truth(
            columns,
            self.rows,
            self.accelerations,
            self.time,
            self.angular_acceleration,
            self.los_angles,
        )


def derived_columns(columns: Columns) -> tuple[np.ndarray, np.ndarray]:
    """The ``sensordata`` columns :func:`derive_row` reads: the payload's axes (9,) and its
    angular acceleration (3,), as index arrays."""
    return tuple(
        np.arange(c.start, c.stop) if isinstance(c, slice) else np.asarray(c, dtype=np.int64)
        for c in (columns["axes"], columns["angacc"])
    )


@kernel
def derive_row(axes, angacc, rows, row, angular_acceleration, los_angles):
    """The two derived fields of gimbal ``row`` from its ``sensordata`` row ``rows[row]``.

    R's rows are the payload's x, y, z axes in the world (columns ``axes``, 9),
    α the payload's angular acceleration in the world (columns ``angacc``, 3):
    ``angular_acceleration[row]`` = Rα summed k = 0, 1, 2 (the IMU frame's
    components, rad/s²), ``los_angles[row]`` = (atan2(x_y, x_x),
    −asin(clip(x_z, ±1))) of the x axis (rad).
    """
    r = rows[row]
    for j in range(3):
        s = 0.0
        for k in range(3):
            s += r[axes[3 * j + k]] * r[angacc[k]]
        angular_acceleration[row, j] = s
    los_angles[row, 0] = math.atan2(r[axes[1]], r[axes[0]])
    los_angles[row, 1] = -math.asin(min(max(r[axes[2]], -1.0), 1.0))


@kernel(allocates=False)
def derive_rows(axes, angacc, rows, angular_acceleration, los_angles):
    """:func:`derive_row` of every row."""
    for row in range(rows.shape[0]):
        derive_row(axes, angacc, rows, row, angular_acceleration, los_angles)


def plant_truth(
    columns: Columns, rows: np.ndarray, qacc: np.ndarray, time: np.ndarray
) -> PlantTruth:
    """The truth of a step from ``time`` (B,) s, with its two derived fields computed
    (:func:`derive_row`)."""
    angular_acceleration = np.empty((rows.shape[0], 3))
    los_angles = np.empty((rows.shape[0], 2))
    derive_rows(*derived_columns(columns), rows, angular_acceleration, los_angles)
    return assemble_truth(columns, rows, qacc, time, angular_acceleration, los_angles)


def assemble_truth(
    columns: Columns,
    rows: np.ndarray,
    qacc: np.ndarray,
    time: np.ndarray,
    angular_acceleration: np.ndarray,
    los_angles: np.ndarray,
) -> PlantTruth:
    """The truth of a step whose two derived fields are already computed (B, 3) and (B, 2)."""
    c = columns
    return PlantTruth(
        time=time,
        imu_rate=rows[:, c["imu_gyro"]],
        imu_specific_force=rows[:, c["imu_accelerometer"]],
        imu_angular_acceleration=angular_acceleration,
        accel_specific_force=rows[:, c["pairs"]].reshape(-1, 2, 2, 3),
        joint_angle=rows[:, c["joint_angle"]],
        joint_rate=rows[:, c["joint_rate"]],
        joint_acceleration=qacc[:, 6:],
        payload_quat=rows[:, c["payload_quat"]],
        payload_rotation=rows[:, c["axes"]].reshape(-1, 3, 3).transpose(0, 2, 1),
        los_angles=los_angles,
        carrier_position=rows[:, c["carrier_position"]],
        carrier_velocity=rows[:, c["carrier_velocity"]],
        carrier_acceleration=qacc[:, :6],
        motor_torque=rows[:, c["motor_torque"]],
    )
