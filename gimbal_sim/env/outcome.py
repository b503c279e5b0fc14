"""The environment's outcome of a control tick: observation, reward, termination and info,
in one compiled row kernel that both paths run.

:func:`outcome_row` is the one copy of that math (one row = one gimbal), a
``@kernel`` of :mod:`gimbal_sim.kernels`; :func:`outcome_rows` is its loop over
the rows. :class:`Outcome` owns the preallocated arrays the kernel writes into
(and the task's running sums, the pointing error and the clipped-step count)
and hands them out as :meth:`Outcome.kernel_state`, the stage-kernel contract
of :mod:`gimbal_sim.kernels`: the general path's
:meth:`GimbalTask.outcome <gimbal_sim.env.task.GimbalTask.outcome>` calls
:func:`outcome_rows` through :meth:`Outcome.step`, and a composed fast-path tick
calls :func:`outcome_row` with the same state.

Per gimbal i, with e the line-of-sight rate error (rad/s), θ the pointing error
(rad), τ the delivered torque (N·m):

- observation: the fields of :data:`~gimbal_sim.env.observation.OBSERVATION_FIELDS`
  at :data:`~gimbal_sim.env.observation.OBSERVATION_OFFSETS`: the filter's rate,
  the gyro's axis columns (IMU z, y), the elevation pair angle
  asin(clip(−(a₊ + a₋)/(2g), ±1)), each pair's α = (a₊ − a₋)/(2d), the encoders,
  the command, the drift estimate (none: 0) and the previous action; a
  non-finite element reads 0, then each is clamped to its bounds;
- e = ω_los − (command − rate offset), θ ← θ + e·T;
- reward r = −Σₜ wₜ Σₐ (xₜₐ/sₜₐ)² over e, θ and τ (the weights of
  :class:`~gimbal_sim.scenario.task_spec.TaskSpec`, halved: each term is the mean over
  the two axes), 0 for a diverged gimbal;
- terminated: diverged, or |elevation| ≥ the stop angle.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from gimbal_sim.env.info import INFO_FLAGS, INFO_OFFSETS, INFO_WIDTH, StepInfo
from gimbal_sim.env.observation import OBSERVATION_OFFSETS, OBSERVATION_SIZE, ObservationOffsets
from gimbal_sim.fused.stored import StoredState, entry_point, load
from gimbal_sim.kernels import OK, kernel
from gimbal_sim.loop import Tick
from gimbal_sim.plant.truth import Columns
from gimbal_sim.signals import CARRIER_CHANNELS, GYRO_COLUMNS, SensorGeometry


class OutcomeState(NamedTuple):
    """An :class:`Outcome`'s live arrays and constants, as its kernels take them.

    Attributes
    ----------
    offsets : ObservationOffsets
        Where each observation field starts.
    gyro_columns : ndarray of int, shape (2,)
        The IMU gyro column of each gimbal axis.
    geometry : ndarray, shape (3,)
        The pairs' distances from their axes (m), then g (m/s²).
    low, high : ndarray of float32, shape (n,)
        The observation's bounds.
    scales : ndarray, shape (6,)
        The reward's scales: rate error (rad/s), pointing error (rad), torque (N·m), per axis.
    weights : ndarray, shape (3,)
        The reward's weights of the three terms, halved.
    dt : float
        The control period (s).
    stop_angle : float
        |elevation| (rad) at which an episode terminates.
    obs : ndarray of float32, shape (B, n)
    reward : ndarray, shape (B,)
    terminated : ndarray of bool, shape (B,)
    info : ndarray, shape (B, :data:`INFO_WIDTH`)
        The real-valued info entries of :data:`~gimbal_sim.env.info.INFO_VALUES`, side by
        side.
    flags : ndarray of bool, shape (B, 3)
        The info's :data:`~gimbal_sim.env.info.INFO_FLAGS`.
    pointing_error : ndarray, shape (B, 2)
        θ (rad), the integral of the rate error since each gimbal's reset.
    clipped_steps : ndarray of int64, shape (B,)
        Steps with a clipped action since each gimbal's reset.
    """

    offsets: ObservationOffsets
    gyro_columns: np.ndarray
    geometry: np.ndarray
    low: np.ndarray
    high: np.ndarray
    scales: np.ndarray
    weights: np.ndarray
    dt: float
    stop_angle: float
    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    info: np.ndarray
    flags: np.ndarray
    pointing_error: np.ndarray
    clipped_steps: np.ndarray


@kernel
def outcome_row(
    state,
    i,
    rate,
    gyro,
    pairs,
    encoder,
    command,
    drift,
    previous_action,
    imu_rate,
    rate_offset,
    torque,
    joint_angle,
    time,
    carrier_position,
    carrier_velocity,
    gyro_bias,
    diverged,
    clipped,
):
    """Row ``i`` of the outcome (module docstring) into ``state``'s arrays; updates its
    pointing error and clipped-step count. Inputs are a tick's (B, ...) arrays: the
    estimate's ``rate`` (B, 2) rad/s and ``drift`` (B, 2) rad/s (empty: none), the
    measurement's ``gyro`` (B, 3) rad/s, ``pairs`` (B, 2, 2) m/s², ``encoder`` (B, 2) rad,
    the rate ``command`` (B, 2) rad/s, the ``previous_action`` (B, 2), the truth's
    ``imu_rate`` (B, 3) rad/s, the agent's ``rate_offset`` (B, 2) rad/s, ``torque``
    (B, 2) N·m, ``joint_angle`` (B, 2) rad, ``time`` (B,) s, the carrier's
    ``carrier_position`` and ``carrier_velocity`` (B, 6), the gyro's true ``gyro_bias``
    (B, 3) rad/s, ``diverged`` and ``clipped`` (B,) bool. Returns :data:`OK`."""
    o, distance, gravity = state.offsets, state.geometry, state.geometry[2]
    sine = (pairs[i, 1, 0] + pairs[i, 1, 1]) * (-0.5 / gravity)
    # NaN stays NaN (reads 0); ±inf is clipped, as np.minimum/np.maximum do
    angle = sine if sine != sine else math.asin(min(max(sine, -1.0), 1.0))
    obs = state.obs
    obs[i, o.pair_angle] = angle  # elevation only: no angle on the azimuth
    s, w, n = state.scales, state.weights, INFO_OFFSETS
    total = 0.0
    for axis in range(2):
        obs[i, o.estimated_rate + axis] = rate[i, axis]
        obs[i, o.gyro_rate + axis] = gyro[i, state.gyro_columns[axis]]
        alpha = (pairs[i, axis, 0] - pairs[i, axis, 1]) / (2.0 * distance[axis])
        obs[i, o.pair_angular_acceleration + axis] = alpha
        obs[i, o.encoder + axis] = encoder[i, axis]
        obs[i, o.rate_command + axis] = command[i, axis]
        obs[i, o.gyro_drift_estimate + axis] = drift[i, axis] if drift.size else 0.0
        obs[i, o.previous_action + axis] = previous_action[i, axis]
        los = imu_rate[i, state.gyro_columns[axis]]
        reference = command[i, axis] - rate_offset[i, axis]
        error = los - reference
        theta = state.pointing_error[i, axis] + error * state.dt
        state.pointing_error[i, axis] = theta
        state.info[i, n.los_rate + axis] = los
        state.info[i, n.reference + axis] = reference
        state.info[i, n.los_rate_error + axis] = error
        state.info[i, n.pointing_error + axis] = theta
        state.info[i, n.motor_torque + axis] = torque[i, axis]
    # rounded to float32, then read as 0 if not finite and clamped: as clamping first,
    # since rounding is monotonic and the bounds are float32 numbers
    for j in range(obs.shape[1]):
        value = obs[i, j] if math.isfinite(obs[i, j]) else np.float32(0.0)
        obs[i, j] = min(max(value, state.low[j]), state.high[j])
    # the three terms, each summed over the axes, added left to right
    for term in range(3):
        info_column = (n.los_rate_error, n.pointing_error, n.motor_torque)[term]
        a = state.info[i, info_column] / s[2 * term]
        b = state.info[i, info_column + 1] / s[2 * term + 1]
        weighted = (a * a + b * b) * w[term]
        total = weighted if term == 0 else total + weighted
    state.reward[i] = 0.0 if diverged[i] else -total
    at_stop = abs(joint_angle[i, 1]) >= state.stop_angle
    state.terminated[i] = diverged[i] or at_stop
    _episode_row(state, i, time, carrier_position, carrier_velocity, gyro_bias)
    state.flags[i, 0] = diverged[i]
    state.flags[i, 1] = at_stop and not diverged[i]
    state.flags[i, 2] = clipped[i]
    state.clipped_steps[i] += clipped[i]
    return OK


@kernel(inline=True)
def _episode_row(state, i, time, carrier_position, carrier_velocity, gyro_bias):
    """The info's time (s), carrier position and velocity (B, 6) and the gyro's true bias
    (B, 3) rad/s of row ``i``, copied into ``state.info``."""
    n = INFO_OFFSETS
    state.info[i, n.time] = time[i]
    for k in range(carrier_position.shape[1]):
        state.info[i, n.carrier_position + k] = carrier_position[i, k]
        state.info[i, n.carrier_velocity + k] = carrier_velocity[i, k]
    for k in range(gyro_bias.shape[1]):
        state.info[i, n.gyro_bias + k] = gyro_bias[i, k]


@kernel(allocates=False)
def outcome_rows(
    state,
    rate,
    gyro,
    pairs,
    encoder,
    command,
    drift,
    previous_action,
    imu_rate,
    rate_offset,
    torque,
    joint_angle,
    time,
    carrier_position,
    carrier_velocity,
    gyro_bias,
    diverged,
    clipped,
):
    """:func:`outcome_row` of every row, in order."""
    for i in range(state.obs.shape[0]):
        outcome_row(
            state, i, rate, gyro, pairs, encoder, command, drift, previous_action,
            imu_rate, rate_offset, torque, joint_angle, time, carrier_position,
            carrier_velocity, gyro_bias, diverged, clipped,
        )  # fmt: skip
    return OK


class TickSpans(NamedTuple):
    """Where the truths the outcome reads start in a ``sensordata`` row of a fused tick's
    buffers (:class:`~gimbal_sim.fused.composed.FusedState`), and the estimate's first
    drift column (−1: the filter estimates none)."""

    imu_rate: int
    motor_torque: int
    joint_angle: int
    carrier_position: int
    carrier_velocity: int
    drift: int

    @classmethod
    def of(cls, columns: Columns, fields: tuple[str, ...]) -> TickSpans:
        """The spans of a plant's :data:`~gimbal_sim.plant.truth.Columns` (contiguous, as a
        fused loop's are) and a filter's estimate ``fields`` (two columns each)."""
        names = ("imu_gyro", "motor_torque", "joint_angle", "carrier_position")
        starts = [columns[name].start for name in (*names, "carrier_velocity")]
        drift = 2 * fields.index("gyro_drift") if "gyro_drift" in fields else -1
        return cls(*starts, drift)


@kernel(allocates=False)
def stored_outcome(
    tick_address, tick_witness, address, witness, previous_action, rate_offset, gyro_bias, clipped
):
    """:func:`outcome_rows` on a fused tick's buffers (stored at ``tick_address``) and the
    outcome's state (``address``: an :class:`OutcomeState` and the :class:`TickSpans`),
    with the arguments of :meth:`Outcome.step`."""
    tick, (state, spans) = load(tick_address, tick_witness), load(address, witness)
    out, truth = tick.out, tick.truth
    rows, carrier = truth.rows, len(CARRIER_CHANNELS)
    start = spans.drift if spans.drift >= 0 else 0
    drift = out.estimate[:, start : start + (2 if spans.drift >= 0 else 0)]
    return outcome_rows(
        state, out.estimate[:, 0:2], out.gyro, out.pairs, out.encoder, out.command,
        drift, previous_action, rows[:, spans.imu_rate : spans.imu_rate + 3],
        rate_offset, rows[:, spans.motor_torque : spans.motor_torque + 2],
        rows[:, spans.joint_angle : spans.joint_angle + 2], truth.time,
        rows[:, spans.carrier_position : spans.carrier_position + carrier],
        rows[:, spans.carrier_velocity : spans.carrier_velocity + carrier],
        gyro_bias, tick.plant.diverged, clipped,
    )  # fmt: skip


class Outcome:
    """The observation, reward, termination and info of B gimbals' ticks, written by
    :func:`outcome_rows` into arrays allocated once (module docstring).

    Parameters
    ----------
    batch : int
        B.
    geometry : SensorGeometry
    low, high : ndarray of float32, shape (:data:`~gimbal_sim.env.observation.OBSERVATION_SIZE`,)
        The observation's bounds.
    scales : ndarray, shape (6,)
        The reward's scales: rate error (rad/s), pointing error (rad), torque (N·m), per axis.
    weights : ndarray, shape (3,)
        The reward's weights of the three terms, halved.
    dt : float
        Control period (s).
    stop_angle : float
        |elevation| (rad) at which an episode terminates.
    """

    def __init__(
        self,
        batch: int,
        geometry: SensorGeometry,
        low: np.ndarray,
        high: np.ndarray,
        scales: np.ndarray,
        weights: np.ndarray,
        dt: float,
        stop_angle: float,
    ) -> None:
        self._state = OutcomeState(
            offsets=OBSERVATION_OFFSETS,
            gyro_columns=np.array(GYRO_COLUMNS),
            geometry=np.array([*geometry.pair_distance, geometry.gravity], dtype=float),
            low=np.asarray(low, dtype=np.float32),
            high=np.asarray(high, dtype=np.float32),
            scales=np.asarray(scales, dtype=float),
            weights=np.asarray(weights, dtype=float),
            dt=float(dt),
            stop_angle=float(stop_angle),
            obs=np.zeros((batch, OBSERVATION_SIZE), dtype=np.float32),
            reward=np.zeros(batch),
            terminated=np.zeros(batch, dtype=bool),
            info=np.zeros((batch, INFO_WIDTH)),
            flags=np.zeros((batch, len(INFO_FLAGS)), dtype=bool),
            pointing_error=np.zeros((batch, 2)),
            clipped_steps=np.zeros(batch, dtype=np.int64),
        )
        self._no_drift = np.empty((0, 2))
        self._no_offset = np.zeros((batch, 2))
        self._stored: StoredState | None = None
        self._entry = None

    def kernel_state(self) -> OutcomeState:
        """The live arrays :func:`outcome_row` reads and writes (module docstring)."""
        return self._state

    @property
    def pointing_error(self) -> np.ndarray:
        """θ (B, 2) rad since each gimbal's reset (the live array)."""
        return self._state.pointing_error

    @property
    def clipped_steps(self) -> np.ndarray:
        """Steps with a clipped action (B,) since each gimbal's reset (the live array)."""
        return self._state.clipped_steps

    def reset(self, rows: np.ndarray | slice) -> None:
        """Zero the running sums of ``rows``."""
        self._state.pointing_error[rows] = 0.0
        self._state.clipped_steps[rows] = 0

    def step(
        self,
        tick: Tick,
        previous_action: np.ndarray,
        rate_offset: np.ndarray | None,
        diverged: np.ndarray,
        gyro_bias: np.ndarray,
        clipped: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, StepInfo]:
        """The outcome of ``tick``: observation (B, n) float32, reward (B,), terminated (B,)
        and the info, each a copy of the kernel's arrays (the caller's to keep).

        ``rate_offset`` (B, 2) rad/s is what the action added to the rate command (None:
        nothing, torque mode); ``gyro_bias`` (B, 3) rad/s the gyro's true bias (NaN: not
        stated); ``diverged`` and ``clipped`` (B,) bool.
        """
        m, est, truth, state = tick.measurement, tick.estimate, tick.truth, self._state
        outcome_rows(
            state,
            est.rate,
            m.gyro,
            m.accel_pairs,
            m.encoder,
            tick.command,
            self._no_drift if est.gyro_drift is None else est.gyro_drift,
            previous_action,
            truth.imu_rate,
            self._no_offset if rate_offset is None else rate_offset,
            truth.motor_torque,
            truth.joint_angle,
            truth.time,
            truth.carrier_position,
            truth.carrier_velocity,
            gyro_bias,
            diverged,
            clipped,
        )
        return self.result()

    def step_stored(
        self,
        tick: StoredState,
        spans: TickSpans,
        previous_action: np.ndarray,
        rate_offset: np.ndarray | None,
        gyro_bias: np.ndarray,
        clipped: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, StepInfo]:
        """:meth:`step` of the tick a fused engine left in its buffers (``tick``, its
        :attr:`~gimbal_sim.fused.FusedTick.stored` state after an ``advance`` that finished
        the tick; ``spans`` where its truths are): the same kernel on the same numbers,
        in one compiled call that reads the buffers where they are."""
        stored = self._stored
        if stored is None or stored.value[1] is not spans:  # the task's, per reset
            stored = self._stored = StoredState((self._state, spans))
            self._entry = None
        offset = self._no_offset if rate_offset is None else rate_offset
        arguments = (previous_action, offset, gyro_bias, clipped)
        if self._entry is None or self._entry[0] is not tick:
            self._entry = tick, entry_point(stored_outcome, tick, stored, *arguments)
        self._entry[1](tick.address, tick.witness, stored.address, stored.witness, *arguments)
        return self.result()

    def result(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, StepInfo]:
        """The outcome the kernel wrote last (by :meth:`step`, or a composed tick's
        :func:`outcome_row`): observation, reward, terminated and info, each one copy of
        the live arrays, the caller's to keep."""
        state = self._state
        info = StepInfo(state.info.copy(), state.flags.copy(), state.clipped_steps.copy())
        return state.obs.copy(), state.reward.copy(), state.terminated.copy(), info


__all__ = ["Outcome", "OutcomeState", "TickSpans", "outcome_row", "outcome_rows", "stored_outcome"]
