"""What a row of the plant's ``sensordata`` holds: the columns of each true signal, and the
:class:`~gimbal_sim.signals.PlantTruth` of a step (the plant's, and the fused tick's).

Every field but two is a view of the step's stacked outputs: ``sensordata`` rows
(B, nsensordata) and the accelerations of the carrier and gimbal dofs (B, 8).
The two derived ones are the IMU-frame angular acceleration Rᵀα (B, 3) and
the line of sight (atan2(x_y, x_x), −asin(clip(x_z, ±1))) of the payload's
x axis (B, 2), rad.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from gimbal_sim.indexing import as_slice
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


def plant_truth(
    columns: Columns, rows: np.ndarray, qacc: np.ndarray, time: np.ndarray
) -> PlantTruth:
    """The truth of a step from ``time`` (B,) s, with its two derived fields computed."""
    axes = rows[:, columns["axes"]].reshape(-1, 3, 3)  # payload x, y, z in world
    los = axes[:, 0]
    los_angles = np.empty((rows.shape[0], 2))
    np.arctan2(los[:, 1], los[:, 0], out=los_angles[:, 0])
    # minimum/maximum: np.clip's dispatch costs more than the asin at batch 1
    np.arcsin(np.minimum(np.maximum(los[:, 2], -1.0), 1.0), out=los_angles[:, 1])
    np.negative(los_angles[:, 1], out=los_angles[:, 1])
    angular_acceleration = (axes @ rows[:, columns["angacc"], None])[..., 0]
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
