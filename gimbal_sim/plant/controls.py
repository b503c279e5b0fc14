"""The controls a gimbal's ``MjData`` gets, set up and refused in Python: the carrier
servos' feed-forward coefficients from the model, and a clear refusal of a torque
command or a servo control MuJoCo would zero (beyond its bound
:data:`~gimbal_sim.plant.kernels.MAX_CONTROL`) before anything changes. The per-step
controls themselves are :func:`~gimbal_sim.plant.kernels.controls_row`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from gimbal_sim.plant.kernels import MAX_CONTROL
from gimbal_sim.plant.model import ModelLayout
from gimbal_sim.signals import CARRIER_CHANNELS
from gimbal_sim.validation import SpecError, require_finite_array


def zero_pose_dynamics(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal of the joint-space inertia M_ii (kg·m² or kg) and the bias force b
    (N·m or N) at ``qpos0``, at rest."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return np.diag(full).copy(), data.qfrc_bias.copy()


def servo_feedforward(model: mujoco.MjModel, layout: ModelLayout, timestep: float) -> np.ndarray:
    """The carrier servos' feed-forward (3, 6): rows k_v/k_p, c_a = (M_ii + k_v·h/2)/k_p and
    b/k_p per carrier channel, for u = q_r + (k_v/k_p)·q̇_r + c_a·q̈_r + b/k_p
    (:class:`~gimbal_sim.plant.gimbal_plant.GimbalPlant`, Notes; the half step h/2 is
    explained at ``plant.kernels._servo_control``).

    A servo without a positive gain k_p is refused.
    """
    inertia, bias = zero_pose_dynamics(model)
    act = layout.carrier_actuator
    kp = model.actuator_gainprm[act, 0].copy()
    kv = -model.actuator_biasprm[act, 2].copy()
    if np.any(kp <= 0):
        raise SpecError("model: carrier servos need a positive gain (gainprm[0] > 0)")
    return np.array(
        [
            kv / kp,
            (inertia[layout.carrier_dof] + 0.5 * timestep * kv) / kp,
            bias[layout.carrier_dof] / kp,
        ]
    )


def check_torque(cmd: np.ndarray) -> None:
    """Refuse a torque command ``cmd`` (B, 2) N·m that MuJoCo would zero: non-finite, or not
    below :data:`~gimbal_sim.plant.kernels.MAX_CONTROL` in magnitude."""
    # one reduction on the happy path: NaN fails the comparison too
    if not np.abs(cmd).max(initial=0.0) < MAX_CONTROL:
        require_finite_array("motor_command", cmd)
        # MuJoCo would zero a control beyond its bound with only a warning
        raise SpecError(
            f"motor_command = {np.abs(cmd).max():.3g} N·m is beyond MuJoCo's control "
            f"bound {MAX_CONTROL:g}; a torque command must be finite and below it"
        )


def refuse_servo(feedforward: np.ndarray, carrier_reference: list[np.ndarray]) -> None:
    """Raise a :class:`~gimbal_sim.validation.SpecError` naming the first gimbal and carrier
    channel whose servo control u (:func:`servo_feedforward`'s formula, (B, 6) from the
    position, velocity and acceleration references, SI) is not below MuJoCo's bound:
    what :func:`~gimbal_sim.plant.kernels.controls_row` handed over."""
    ff = feedforward
    servo = carrier_reference[0] + ff[0] * carrier_reference[1] + ff[1] * carrier_reference[2]
    servo = servo + ff[2]
    row, column = np.argwhere(~(np.abs(servo) < MAX_CONTROL))[0]
    channel = CARRIER_CHANNELS[column]
    position, velocity, acceleration = (np.asarray(r)[row, column] for r in carrier_reference)
    raise SpecError(
        f"the carrier reference of gimbal {row} on {channel} (position {position:.3g}, "
        f"velocity {velocity:.3g}, acceleration {acceleration:.3g}, SI) needs a servo "
        f"control {servo[row, column]:.3g}, beyond MuJoCo's bound {MAX_CONTROL:g}: "
        "the carrier profile is non-finite or far outside gimbal_sim.limits"
    )
