"""The fused control tick as a composition of the stages' own row kernels.

Every piece of per-tick math here is a stage's (:mod:`gimbal_sim.kernels`, the
stage-kernel contract): the plant's
(:func:`~gimbal_sim.plant.kernels.controls_row`,
:func:`~gimbal_sim.plant.kernels.unstable_row`,
:func:`~gimbal_sim.plant.kernels.record_row`), the profiles'
(:func:`~gimbal_sim.profiles.kernels.profile_row`), the sensors'
(:func:`~gimbal_sim.sensors.suite.suite_row`), the filters'
(:func:`~gimbal_sim.filters.base.filter_rows`) and the controllers'
(:func:`~gimbal_sim.control.base.controller_row`), each called with the
stage's ``kernel_state()``. The filters' and controllers' row kernels are
resolved, when these are compiled, from the class of the state they are given,
so one composition serves every shipped filter and controller. What this
module adds is the order, and where a stage's kernel may refuse, the checks
that let the tick hand over before anything of that stage changed.

Kernels run around each of a tick's physics steps
(:meth:`~gimbal_sim.plant.kernels.GimbalPlant.step_gimbals`):
:func:`before_physics` before each, :func:`sense` (plant, then sensors) after
each but the last, :func:`after_physics` (:func:`sense`, then :func:`decide`:
filter, command, controller) after the last. Each loops over the rows
(gimbals), every row computed alone, so that gimbal i of a batch equals a
batch-1 loop of it bit for bit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from gimbal_sim.control.base import controller_reads_finite, controller_row
from gimbal_sim.filters.base import filter_rows
from gimbal_sim.fused.stored import load
from gimbal_sim.kernels import HAND_OVER, NONFINITE_CONTROLLER_INPUT, OK, UNSTABLE, kernel
from gimbal_sim.plant.kernels import controls_row, gather_outputs, record_row, unstable_row
from gimbal_sim.profiles.kernels import profile_row
from gimbal_sim.sensors.suite import PAIR_MEMBERS, suite_ready, suite_row


@kernel(allocates=False)
def before_physics(plant, carrier, applied, reference):
    """Servo and motor controls of every gimbal into ``plant.ctrl`` (B, nu), before
    ``mj_step``: the carrier profile's reference (q_r, q̇_r, q̈_r) at the plant's time,
    written into ``reference`` (3, B, C), then the plant's :func:`controls_row` with the
    torques ``applied`` (B, 2) N·m.

    Returns :data:`HAND_OVER` for a diverged gimbal or a control not below
    MuJoCo's bound: the general engine then runs the physics step (and names the
    offending control), rewriting every control.
    """
    batch = applied.shape[0]
    for i in range(batch):
        if plant.diverged[i]:
            return HAND_OVER
    p, v, acc = reference[0], reference[1], reference[2]
    for i in range(batch):
        profile_row(carrier, i, plant.time[i], p, v, acc)
        status = controls_row(plant, i, p[i], v[i], acc[i], applied[i])
        if status != OK:
            return status
    return OK


@kernel(allocates=False)
def plant_rows(plant, sensordata, qacc, warnings, truth):
    """The plant's end of a step: :data:`UNSTABLE`, changing nothing, where a gimbal went
    unstable (:func:`unstable_row`); else every row's truth (:func:`record_row`) from
    ``sensordata``, ``qacc`` and ``warnings`` (B, n) each."""
    batch = sensordata.shape[0]
    for i in range(batch):
        if unstable_row(plant, i, sensordata[i], warnings[i]) != OK:
            return UNSTABLE
    for i in range(batch):
        record_row(plant, i, sensordata[i], qacc[i], warnings[i], truth)
    return OK


@kernel(allocates=False)
def sense(plant, sensordata, qacc, warnings, truth, columns, sensors, out):
    """The plant and the sensors after one ``mj_step``: :data:`UNSTABLE`, nothing changed
    (:func:`plant_rows`), or :data:`OK` with ``truth`` and every gimbal's measurement
    (:func:`suite_row` on its truth row, ``columns`` a
    :class:`~gimbal_sim.plant.truth.SensorColumns`) in ``out``. The noise streams
    must have this step's samples ready (``SensorSuite.ensure``)."""
    status = plant_rows(plant, sensordata, qacc, warnings, truth)
    if status != OK:
        return status
    reading = out.reading
    gyro, force, pairs, angle = columns.imu_rate, columns.imu_force, columns.pairs, columns.angle
    for i in range(truth.rows.shape[0]):
        r = truth.rows[i]
        status = suite_row(
            sensors,
            i,
            r[gyro : gyro + 3],
            r[force : force + 3],
            r[pairs : pairs + 3 * PAIR_MEMBERS].reshape((PAIR_MEMBERS, 3)),
            r[angle : angle + 2],
            out.gyro[i],
            out.pairs[i],
            out.encoder[i],
            reading,
        )
        if status != OK:
            return status
    return OK


@kernel(allocates=False)
def decide(filter_state, command, offset, controller, time, out):
    """The filter, the rate command and the controller on the measurement in ``out``.

    The filter's :func:`filter_rows` (its status, the filter untouched, where it
    refuses a measurement); the command: the command profile at ``time`` (B,) plus
    ``offset`` (B, 2, or empty); the controller's :func:`controller_row` on the
    estimate's rate (its first two columns). :data:`NONFINITE_CONTROLLER_INPUT`,
    the controller untouched, where an input it reads is not finite.
    """
    status = filter_rows(filter_state, out.gyro, out.pairs, out.estimate, out.rejected)
    if status != OK:
        return status
    batch, width = out.command.shape
    p, v, acc = out.profile[0], out.profile[1], out.profile[2]
    for i in range(batch):
        profile_row(command, i, time[i], p, v, acc)
        for axis in range(width):
            out.command[i, axis] = p[i, axis] + offset[i, axis] if offset.size else p[i, axis]
        rate = out.estimate[i, 0:2]
        if not controller_reads_finite(
            controller, out.command[i], rate, out.gyro[i], out.encoder[i]
        ):
            return NONFINITE_CONTROLLER_INPUT
    for i in range(batch):
        controller_row(
            controller,
            i,
            out.command[i],
            out.estimate[i, 0:2],
            out.gyro[i],
            out.encoder[i],
            out.torque[i],
        )
    return OK


@kernel(allocates=False)
def after_physics(
    plant,
    sensordata,
    qacc,
    warnings,
    truth,
    columns,
    sensors,
    filter_state,
    command,
    offset,
    controller,
    out,
):
    """A tick's last physics step's end: :func:`sense`, then :func:`decide`; :data:`OK`
    or the status of the one that stopped."""
    status = sense(plant, sensordata, qacc, warnings, truth, columns, sensors, out)
    if status != OK:
        return status
    return decide(filter_state, command, offset, controller, truth.time, out)


class FusedState(NamedTuple):
    """Everything a fused tick's kernels take, stored once
    (:class:`~gimbal_sim.fused.stored.StoredState`) and read back by :func:`stored_step`
    from its address. The stages' states
    are their ``kernel_state()``; the rest are the engine's buffers, (B, ...) each,
    allocated with the stored state and written in place."""

    plant: NamedTuple
    carrier: NamedTuple
    columns: NamedTuple
    sensors: NamedTuple
    filter: NamedTuple
    command: NamedTuple
    controller: NamedTuple
    applied: np.ndarray
    """(B, 2) N·m, the torque switching in at the tick's last physics step."""
    held: np.ndarray
    """(B, 2) N·m, the torque acting over a tick's first n − 1 physics steps."""
    offset: np.ndarray
    """(B, 2) rad/s, the rate command's offset this tick (read where one is given)."""
    no_offset: np.ndarray
    """(0, 2): no offset."""
    reference: np.ndarray
    """Scratch: the carrier's reference (3, B, C)."""
    sensordata: np.ndarray
    """(B, nsensordata) the step's outputs, gathered from each ``MjData``; then ``qacc``
    (B, nv) and the warning counters (B, mjNWARNING) int32."""
    qacc: np.ndarray
    warnings: np.ndarray
    truth: NamedTuple
    """The step's :class:`~gimbal_sim.plant.truth.TruthRows`."""
    out: NamedTuple
    """The tick's outputs (``gimbal_sim.fused.tick``)."""


READY, BEFORE, SENSE, AFTER = range(4)
"""The parts of a tick :func:`stored_step` runs."""


@kernel(allocates=False)
def stored_step(address, witness, part, flag):
    """One part of a fused tick on the stored state at ``address`` (one compiled entry
    for all four, compiled once per combination of stage types):

    - :data:`READY`: :data:`OK` if every noise stream holds the samples of the next
      ``flag`` physics ticks (:func:`~gimbal_sim.sensors.suite.suite_ready`), else
      :data:`HAND_OVER` (the sensors must refill);
    - :data:`BEFORE`: :func:`before_physics`, with ``applied`` where ``flag`` (the tick's
      last physics step), else ``held``;
    - :data:`SENSE`: the step's outputs gathered from each ``MjData``, :func:`sense`;
    - :data:`AFTER`: the same, :func:`after_physics` with the stored ``offset`` where
      ``flag``; where it finishes, ``applied`` becomes the controller's torque (what the
      next tick applies unless the caller gives its own).
    """
    s = load(address, witness)
    if part == READY:
        return OK if suite_ready(s.sensors, flag) else HAND_OVER
    if part == BEFORE:
        return before_physics(s.plant, s.carrier, s.applied if flag else s.held, s.reference)
    gather_outputs(s.plant.addresses, s.sensordata, s.qacc, s.warnings)
    if part == SENSE:
        return sense(
            s.plant, s.sensordata, s.qacc, s.warnings, s.truth, s.columns, s.sensors, s.out
        )
    status = after_physics(
        s.plant,
        s.sensordata,
        s.qacc,
        s.warnings,
        s.truth,
        s.columns,
        s.sensors,
        s.filter,
        s.command,
        s.offset if flag else s.no_offset,
        s.controller,
        s.out,
    )
    if status == OK:
        torque = s.out.torque
        for i in range(torque.shape[0]):
            for axis in range(torque.shape[1]):
                s.applied[i, axis] = torque[i, axis]
    return status
