"""The gimbal plant's row kernels (the stage-kernel contract of :mod:`gimbal_sim.kernels`)
and the state they take.

One physics step of gimbal ``row`` besides MuJoCo's own: :func:`controls_row` (the
carrier servos' and motors' controls into ``ctrl``), then ``mj_step``, then
:func:`unstable_row` (the divergence check) and :func:`record_row` (warning
counters, the truth row with ``truth.derive_row``'s derived fields, the clock).
:class:`~gimbal_sim.plant.gimbal_plant.GimbalPlant` calls them through the row
loops :func:`write_controls` and :func:`unstable_rows`; the fast path
(:mod:`gimbal_sim.fused`) calls the row kernels directly with
:meth:`~gimbal_sim.plant.gimbal_plant.GimbalPlant.kernel_state`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np
from numba import types
from numba.extending import intrinsic

from gimbal_sim.kernels import HAND_OVER, OK, UNSTABLE, kernel
from gimbal_sim.plant.truth import derive_row

MAX_CONTROL = float(mujoco.mjMAXVAL)
"""MuJoCo's bound on a control value (``mjMAXVAL``, 1e10): beyond it MuJoCo zeroes the
control, so a torque command must be finite and below it (the one definition; the
compiled kernels check against it too)."""


def _pointer_intrinsic(item: types.Type):
    """An intrinsic giving an int64 address as a pointer to ``item`` values."""

    @intrinsic
    def pointer(typingctx, address):
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(item).as_pointer())

        return types.CPointer(item)(types.int64), codegen

    return pointer


_float64_pointer = _pointer_intrinsic(types.float64)
_int32_pointer = _pointer_intrinsic(types.int32)


class DataAddresses(NamedTuple):
    """Where each gimbal's ``MjData`` keeps the arrays a step reads and writes (MuJoCo
    never reallocates them): (B,) int64 addresses each."""

    ctrl: np.ndarray
    sensordata: np.ndarray
    qacc: np.ndarray
    warnings: np.ndarray
    """The first warning counter (``warning.number``, int32, one per ``mjWarningStat``)."""
    warning_stride: int
    """int32 values from one counter to the next (the struct's size)."""

    @classmethod
    def of(cls, datas: list) -> DataAddresses:
        """The addresses of ``datas``' arrays."""

        def addresses(arrays: list[np.ndarray]) -> np.ndarray:
            return np.array([a.ctypes.data for a in arrays], dtype=np.int64)

        counters = [d.warning.number for d in datas]
        stride = counters[0].strides[0] // counters[0].itemsize if counters else 1
        return cls(
            addresses([d.ctrl for d in datas]),
            addresses([d.sensordata for d in datas]),
            addresses([d.qacc for d in datas]),
            addresses(counters),
            stride,
        )


class PlantKernelState(NamedTuple):
    """The plant's arrays as its kernels take them
    (:meth:`~gimbal_sim.plant.gimbal_plant.GimbalPlant.kernel_state`): the first four are
    live (updated in place by the plant's step and by the fast path's), the rest fixed
    between full resets. Batch B, nu controls, arrays int64 where indices.
    """

    time: np.ndarray
    """(B,) s since each gimbal's reset: the time the next step starts from."""
    diverged: np.ndarray
    """(B,) bool, gimbals whose simulation went unstable."""
    ctrl: np.ndarray
    """(B, nu) the controls :func:`controls_row` wrote last (and into each ``MjData``)."""
    warnings: np.ndarray
    """(B, mjNWARNING) int32, MuJoCo's warning counters as last seen."""
    servo_columns: np.ndarray
    """(6,) the carrier servos' columns of ``ctrl``."""
    motor_columns: np.ndarray
    """(2,) the gimbal motors' columns of ``ctrl``."""
    feedforward: np.ndarray
    """(3, 6) the servo control's k_v/k_p, c_a and b/k_p (:func:`controls_row`)."""
    command_scale: np.ndarray
    """(2,) control per N·m of torque command, or (0,) for 1 (the torque is the control)."""
    instability: np.ndarray
    """MuJoCo's warnings that mean it reset an unstable simulation."""
    acc_dofs: np.ndarray
    """(8,) the carrier and gimbal dofs of ``qacc`` the truth keeps."""
    axes: np.ndarray
    """(9,) the ``sensordata`` columns of the payload's axes (``truth.derive_row``)."""
    angacc: np.ndarray
    """(3,) the ``sensordata`` columns of the payload's angular acceleration."""
    timestep: float
    """The physics step h (s)."""
    addresses: DataAddresses
    """Where each gimbal's ``MjData`` keeps its ``ctrl`` and outputs."""


@kernel
def _servo_control(feedforward, channel, position, velocity, acceleration):
    """u = q_r + (k_v/k_p)·q̇_r + c_a·q̈_r + b/k_p of one carrier channel (GimbalPlant, Notes).

    c_a = (M_ii + k_v·h/2)/k_p: implicitfast evaluates the servo's damping at
    the end-of-step velocity, which semi-implicit Euler makes the mean
    velocity over the step, so the reference velocity the damping should meet
    is the one half a step ahead.
    """
    return (
        position
        + feedforward[0, channel] * velocity
        + feedforward[1, channel] * acceleration
        + feedforward[2, channel]
    )


@kernel
def controls_row(state, row, position, velocity, acceleration, torque):
    """The controls of gimbal ``row`` into ``state.ctrl`` and its ``MjData.ctrl``: the
    carrier servos following the
    reference (``position``, ``velocity``, ``acceleration``, (6,) each, SI) and the
    motors' torque commands ``torque`` (2,) N·m times the command scale.

    Returns :data:`~gimbal_sim.kernels.HAND_OVER`, with the row untouched, where a
    control is not below MuJoCo's bound (NaN included); else
    :data:`~gimbal_sim.kernels.OK`.
    """
    ff = state.feedforward
    for a in range(torque.size):
        if not abs(torque[a]) < MAX_CONTROL:
            return HAND_OVER
    for c in range(position.size):
        u = _servo_control(ff, c, position[c], velocity[c], acceleration[c])
        if not abs(u) < MAX_CONTROL:
            return HAND_OVER
    for c in range(position.size):
        u = _servo_control(ff, c, position[c], velocity[c], acceleration[c])
        state.ctrl[row, state.servo_columns[c]] = u
    scale = state.command_scale
    for a in range(torque.size):
        control = torque[a] * scale[a] if scale.size else torque[a]
        state.ctrl[row, state.motor_columns[a]] = control
    target = _float64_pointer(state.addresses.ctrl[row])  # the MjData's own ctrl
    for c in range(state.ctrl.shape[1]):
        target[c] = state.ctrl[row, c]
    return OK


@kernel
def write_controls(state, position, velocity, acceleration, torque):
    """:func:`controls_row` of every gimbal ((B, 6) references, (B, 2) torques); the first
    status that is not OK, rows from there on untouched."""
    for row in range(torque.shape[0]):
        status = controls_row(
            state, row, position[row], velocity[row], acceleration[row], torque[row]
        )
        if status != OK:
            return status
    return OK


@kernel
def unstable_row(state, row, sensordata, warnings):
    """:data:`~gimbal_sim.kernels.UNSTABLE` where gimbal ``row``'s step went unstable: one of
    MuJoCo's instability warnings counted up from ``state.warnings[row]``, or a
    non-finite ``sensordata`` value; :data:`~gimbal_sim.kernels.OK` else. Changes
    nothing."""
    for w in state.instability:
        if warnings[w] > state.warnings[row, w]:
            return UNSTABLE
    for value in sensordata:
        if not math.isfinite(value):
            return UNSTABLE
    return OK


@kernel
def record_row(state, row, sensordata, qacc, warnings, truth):
    """The end of a stable step of gimbal ``row`` (``sensordata``, ``qacc``, ``warnings``
    its outputs): its warning counters kept, its truth into row ``row`` of ``truth``
    (a :class:`~gimbal_sim.plant.truth.TruthRows`: the step's start time, the outputs,
    the derived fields of ``derive_row``), its clock advanced by h."""
    # element by element: a whole-row copy needs numba's runtime (the composed tick runs
    # without it)
    for w in range(warnings.size):
        state.warnings[row, w] = warnings[w]
    truth.time[row] = state.time[row]
    for j in range(sensordata.size):
        truth.rows[row, j] = sensordata[j]
    for j in range(state.acc_dofs.size):
        truth.accelerations[row, j] = qacc[state.acc_dofs[j]]
    derive_row(
        state.axes, state.angacc, truth.rows, row, truth.angular_acceleration, truth.los_angles
    )
    state.time[row] += state.timestep


@kernel(allocates=False)
def unstable_rows(state, sensordata, warnings, unstable):
    """:func:`unstable_row` of every gimbal into ``unstable`` (B,) bool; True if any."""
    found = False
    for row in range(sensordata.shape[0]):
        unstable[row] = unstable_row(state, row, sensordata[row], warnings[row]) != OK
        found |= unstable[row]
    return found


@kernel(allocates=False)
def gather_outputs(addresses, sensordata, qacc, warnings):
    """Every gimbal's ``sensordata``, ``qacc`` and warning counters into the rows of the
    (B, n) arrays given."""
    for row in range(sensordata.shape[0]):
        source = _float64_pointer(addresses.sensordata[row])
        for c in range(sensordata.shape[1]):
            sensordata[row, c] = source[c]
        source = _float64_pointer(addresses.qacc[row])
        for c in range(qacc.shape[1]):
            qacc[row, c] = source[c]
        counts = _int32_pointer(addresses.warnings[row])
        for c in range(warnings.shape[1]):
            warnings[row, c] = counts[c * addresses.warning_stride]
