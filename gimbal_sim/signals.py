"""The records that pass between the stages of one control tick.

Every array is batch-first: its first axis indexes the B gimbals simulated side
by side. Gimbal axes are indexed 0 = azimuth (yaw, the outer frame), 1 =
elevation (pitch, the inner frame). All values are SI.

Frames and signs (right-handed, z up, as MuJoCo's world):

======================  =====================================================
payload / IMU frame     x along the line of sight, y along the elevation
                        axis, z completing the triad ("cross-elevation")
elevation angle         right-handed about +y of the inner frame: a positive
                        angle tips the line of sight *down* (ROS REP-103)
azimuth angle           right-handed about +z of the outer frame: positive
                        turns the line of sight to the left
gyro channel of an axis azimuth → IMU z (cross-elevation rate),
                        elevation → IMU y
accelerometer pairs     elevation pair at ±d along the inner z, sensitive
                        along the inner x; azimuth pair at ±d along the inner
                        x, sensitive along the inner y. Each site's own x axis
                        is its sensitive axis.
======================  =====================================================

Truth (:class:`PlantTruth`) goes to ``info`` and to the metrics only; the filter
and controller stages see :class:`Measurement` and :class:`Estimate`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gimbal_sim.units import STANDARD_GRAVITY

AXES = ("azimuth", "elevation")
"""Gimbal axis names, in array order."""

GYRO_COMPONENT = (2, 1)
"""IMU-frame gyro component that measures each gimbal axis's rate (azimuth, elevation)."""

GYRO_COLUMNS = np.array(GYRO_COMPONENT)
GYRO_COLUMNS.flags.writeable = False
""":data:`GYRO_COMPONENT` as an index array (a tuple index is converted on every use)."""

CARRIER_CHANNELS = ("x", "y", "z", "roll", "pitch", "yaw")
"""Carrier degrees of freedom in array order: translations (m), then rotations (rad).

The rotations are applied yaw (about z), then pitch (about the new y), then
roll (about the newest x): R = Rz(yaw)·Ry(pitch)·Rx(roll).
"""


@dataclass(frozen=True)
class SensorGeometry:
    """What a filter must know about where the accelerometers sit.

    Attributes
    ----------
    pair_distance : ndarray, shape (2,)
        Distance d (m) of each accelerometer of a pair from its axis, per
        gimbal axis (azimuth, elevation).
    gravity : float
        Magnitude of gravity g (m/s²).
    """

    pair_distance: np.ndarray
    gravity: float = STANDARD_GRAVITY


NOMINAL_GEOMETRY = SensorGeometry(pair_distance=np.array([0.05, 0.05]))
"""Pair distances and gravity of the shipped ``gimbal.xml``: what a filter assumes by default."""


@dataclass(frozen=True)
class PlantTruth:
    """The true state of B gimbals at one physics tick (never an observation).

    Attributes
    ----------
    time : ndarray, shape (B,)
        Time since each gimbal's reset (s).
    imu_rate : ndarray, shape (B, 3)
        Inertial angular velocity of the payload in the IMU frame (rad/s).
    imu_specific_force : ndarray, shape (B, 3)
        Specific force (acceleration minus gravity) at the IMU site, IMU frame (m/s²).
    imu_angular_acceleration : ndarray, shape (B, 3)
        Inertial angular acceleration of the payload in the IMU frame (rad/s²).
    accel_specific_force : ndarray, shape (B, 2, 2, 3)
        Specific force at each accelerometer site in that site's frame (m/s²),
        indexed [batch, axis (azimuth, elevation), member (plus, minus), xyz].
    joint_angle, joint_rate, joint_acceleration : ndarray, shape (B, 2)
        Gimbal joint angles (rad), rates (rad/s) and accelerations (rad/s²),
        (azimuth, elevation).
    payload_quat : ndarray, shape (B, 4)
        Orientation of the payload in the inertial frame, (w, x, y, z).
    payload_rotation : ndarray, shape (B, 3, 3)
        The same orientation as a matrix whose columns are the payload's x, y
        and z axes in the inertial frame.
    los_angles : ndarray, shape (B, 2)
        Line of sight in the inertial frame (rad): azimuth atan2(y, x) and
        elevation in the sign convention of the joint, −asin(z).
    carrier_position, carrier_velocity, carrier_acceleration : ndarray, shape (B, 6)
        Carrier joint coordinates in :data:`CARRIER_CHANNELS` order and their
        first two derivatives (m, rad and their rates).
    motor_torque : ndarray, shape (B, 2)
        Torque the motors deliver after lag and limit (N·m).
    """

    time: np.ndarray
    imu_rate: np.ndarray
    imu_specific_force: np.ndarray
    imu_angular_acceleration: np.ndarray
    accel_specific_force: np.ndarray
    joint_angle: np.ndarray
    joint_rate: np.ndarray
    joint_acceleration: np.ndarray
    payload_quat: np.ndarray
    payload_rotation: np.ndarray
    los_angles: np.ndarray
    carrier_position: np.ndarray
    carrier_velocity: np.ndarray
    carrier_acceleration: np.ndarray
    motor_torque: np.ndarray


@dataclass(frozen=True)
class Measurement:
    """What the sensors report at one control tick: the filter stage's only input.

    Attributes
    ----------
    time : ndarray, shape (B,)
        Time since each gimbal's reset (s).
    gyro : ndarray, shape (B, 3)
        Measured angular rate in the IMU frame (rad/s).
    accel_pairs : ndarray, shape (B, 2, 2)
        Each pair member's reading along its sensitive axis (m/s²),
        indexed [batch, axis (azimuth, elevation), member (plus, minus)].
    encoder : ndarray, shape (B, 2)
        Gimbal joint angles from the axis encoders (rad).
    """

    time: np.ndarray
    gyro: np.ndarray
    accel_pairs: np.ndarray
    encoder: np.ndarray

    def axis_rates(self) -> np.ndarray:
        """Gyro rate of each gimbal axis, shape (B, 2): IMU z (azimuth) and y (elevation)."""
        return self.gyro[:, GYRO_COLUMNS]


@dataclass(frozen=True)
class Estimate:
    """What the filter stage hands the controller. A field the filter does not
    estimate is ``None``; a column an axis cannot have (the azimuth angle) is NaN.

    Attributes
    ----------
    rate : ndarray, shape (B, 2)
        Filtered angular rate of each axis (rad/s).
    angle : ndarray, shape (B, 2) or None
        Angle of each axis relative to gravity (rad).
    gyro_drift : ndarray, shape (B, 2) or None
        Estimated gyro drift of each axis (rad/s).
    angular_acceleration : ndarray, shape (B, 2) or None
        Angular acceleration of each axis (rad/s²).
    accel_drift : ndarray, shape (B, 2) or None
        Estimated drift of the pair-derived angular acceleration (rad/s²).
    rejected : ndarray of bool, shape (B,) or None
        True where this tick's measurement was refused (non-finite) and the
        filter only predicted.
    """

    rate: np.ndarray
    angle: np.ndarray | None = None
    gyro_drift: np.ndarray | None = None
    angular_acceleration: np.ndarray | None = None
    accel_drift: np.ndarray | None = None
    rejected: np.ndarray | None = None


def pair_angle_and_acceleration(
    accel_pairs: np.ndarray, geometry: SensorGeometry
) -> tuple[np.ndarray, np.ndarray]:
    """Angle and angular acceleration from the symmetric accelerometer pairs.

    For a pair at ±d from its axis, sensitive along the tangential direction,

    .. math::

        \\frac{a_+ + a_-}{2} = -g \\sin\\theta + a_\\text{axis},\\qquad
        \\frac{a_+ - a_-}{2d} = \\alpha + \\omega_\\perp\\omega_\\parallel,

    where ``a_axis`` is the linear acceleration of the axis point along the
    sensitive direction (zero on a fixed base) and the last term is the
    centripetal cross-coupling (zero for rotation about the axis alone).

    Parameters
    ----------
    accel_pairs : ndarray, shape (B, 2, 2)
        Pair readings (m/s²) as in :attr:`Measurement.accel_pairs`.
    geometry : SensorGeometry

    Returns
    -------
    angle : ndarray, shape (B, 2)
        θ = asin(−(a₊ + a₋)/(2g)) (rad), clipped to the asin domain; NaN for
        the azimuth axis, where gravity gives no angle.
    angular_acceleration : ndarray, shape (B, 2)
        α = (a₊ − a₋)/(2d) (rad/s²).
    """
    plus = accel_pairs[..., 0]
    minus = accel_pairs[..., 1]
    alpha = (plus - minus) / (2.0 * geometry.pair_distance)
    sine = (plus + minus) * (-0.5 / geometry.gravity)
    # minimum/maximum: np.clip's dispatch costs more than the asin at batch 1
    angle = np.arcsin(np.minimum(np.maximum(sine, -1.0), 1.0))
    angle[..., 0] = np.nan
    return angle, alpha
