"""Rigid-body kinematics of the carrier and the two gimbal frames (no physics, no MuJoCo).

Shared by the plant (start states), the loop (stabilized starts) and the
metrics (the carrier rate each axis would see). Frames and signs are those of
:mod:`gimbal_sim.signals`: the carrier's attitude is R = Rz(yaw)·Ry(pitch)·Rx(roll),
the azimuth joint turns about the carrier's z, the elevation joint about the
outer frame's y.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "carrier_angular_velocity",
    "carrier_rotation",
    "stabilizing_joint_rates",
]


def carrier_angular_velocity(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """Inertial angular velocity of the carrier in the world frame (rad/s), shape (..., 3).

    With R = Rz(ψ)·Ry(θ)·Rx(φ) (yaw ψ, pitch θ, roll φ; channels 5, 4, 3),
    ω = ψ̇·ẑ + θ̇·Rz(ψ)ŷ + φ̇·Rz(ψ)Ry(θ)x̂.
    """
    phi_dot, theta_dot, psi_dot = (velocity[..., i] for i in (3, 4, 5))
    theta, psi = position[..., 4], position[..., 5]
    cpsi, spsi, cth, sth = np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta)
    return np.stack(
        [
            -spsi * theta_dot + cpsi * cth * phi_dot,
            cpsi * theta_dot + spsi * cth * phi_dot,
            psi_dot - sth * phi_dot,
        ],
        -1,
    )


def _rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotations about a coordinate axis by ``angle`` (...,), shape (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((*np.shape(angle), 3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., j, i] = s
    out[..., i, j] = -s
    return out


def carrier_rotation(position: np.ndarray) -> np.ndarray:
    """Carrier attitude R = Rz(yaw)·Ry(pitch)·Rx(roll) (world ← carrier), shape (..., 3, 3)."""
    return (
        _rotation(2, position[..., 5])
        @ _rotation(1, position[..., 4])
        @ _rotation(0, position[..., 3])
    )


def stabilizing_joint_rates(
    carrier_position: np.ndarray, carrier_velocity: np.ndarray, joint_angle: np.ndarray
) -> np.ndarray:
    """Joint rates (..., 2) that cancel the carrier's rotation about both gimbal axes.

    The payload rate is ω = ω_c + ψ̇·ẑ_o + ε̇·ŷ_p, with ω_c the carrier's
    inertial rate, ẑ_o = R_c·ẑ the azimuth axis and ŷ_p, ẑ_p the payload's
    elevation and cross-elevation axes. As ẑ_o ⊥ ŷ_p and ŷ_p ⊥ ẑ_p,
    ω·ŷ_p = 0 and ω·ẑ_p = 0 give ε̇ = −ω_c·ŷ_p and
    ψ̇ = −(ω_c·ẑ_p)/(ẑ_o·ẑ_p) = −(ω_c·ẑ_p)/cos ε. The payload keeps the
    carrier's rate about the line of sight, which no gimbal axis can cancel.
    """
    omega = carrier_angular_velocity(carrier_position, carrier_velocity)
    r_carrier = carrier_rotation(carrier_position)
    r_payload = r_carrier @ _rotation(2, joint_angle[..., 0]) @ _rotation(1, joint_angle[..., 1])
    z_outer = r_carrier[..., :, 2]
    y_payload, z_payload = r_payload[..., :, 1], r_payload[..., :, 2]
    elevation = -np.sum(omega * y_payload, axis=-1)
    azimuth = -np.sum(omega * z_payload, axis=-1) / np.sum(z_outer * z_payload, axis=-1)
    return np.stack([azimuth, elevation], -1)
