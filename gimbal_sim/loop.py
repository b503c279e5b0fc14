"""The closed loop: carrier motion → physics → sensors → filter → controller → motors.

One control tick (:meth:`ClosedLoop.step`) runs ``physics_rate / control_rate``
physics steps with the motor commands held (zero-order hold), the sensors
sampling every physics step; then the filter sees the last measurement and the
controller computes the commands for the next tick. Data goes one way; truth
is returned beside the measurement, never inside it.

All randomness comes from the Generator given to :meth:`ClosedLoop.reset`.
It is split (``Generator.spawn``) into one independent stream per random
stage, so that changing, say, the carrier profile leaves the sensor noise
realisation unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

from gimbal_sim.kinematics import stabilizing_joint_rates
from gimbal_sim.plant import GimbalPlant, SimulationDiverged
from gimbal_sim.signals import Estimate, Measurement, PlantTruth
from gimbal_sim.stages import Controller, Filter, Profile, Sensors
from gimbal_sim.validation import (
    SpecError,
    require_batch,
    require_choice,
    require_finite_array,
    require_positive,
    require_reset_indices,
    require_shape,
)


@dataclass(frozen=True)
class Tick:
    """What one control tick produced (arrays batch-first)."""

    truth: PlantTruth
    measurement: Measurement
    estimate: Estimate
    command: np.ndarray
    """Rate command of each axis (rad/s), shape (B, 2)."""
    torque_command: np.ndarray
    """Torque commands (N·m) for the next tick, shape (B, 2)."""


@dataclass(frozen=True)
class LoopSpec:
    """Rates and failure policy of the closed loop.

    Attributes
    ----------
    control_rate : float
        Control ticks per second (Hz); must divide the physics rate.
    on_divergence : {"raise", "flag"}
        ``"raise"`` stops with :class:`~gimbal_sim.plant.SimulationDiverged`
        naming the gimbal; ``"flag"`` leaves it to the caller, who reads
        :attr:`ClosedLoop.diverged` (the environment terminates that episode).
    """

    control_rate: float = 1000.0
    on_divergence: str = "raise"

    def __post_init__(self) -> None:
        require_positive("control_rate", self.control_rate)
        require_choice("on_divergence", self.on_divergence, ("raise", "flag"))


class ClosedLoop:
    """B stabilized gimbals in closed loop.

    Parameters
    ----------
    plant : GimbalPlant
    sensors : Sensors
    filter : Filter
    controller : Controller
    carrier : Profile
        Carrier (base) motion, 6 channels.
    command : Profile, optional
        Rate command of the two axes (its "position" is the rate, rad/s); zero
        when omitted.
    spec : LoopSpec, optional
    """

    def __init__(
        self,
        plant: GimbalPlant,
        sensors: Sensors,
        filter: Filter,
        controller: Controller,
        carrier: Profile,
        command: Profile | None = None,
        spec: LoopSpec | None = None,
    ) -> None:
        self.spec = spec or LoopSpec()
        self.plant, self.sensors, self.filter = plant, sensors, filter
        self.controller, self.carrier, self.command = controller, carrier, command
        ratio = (1.0 / plant.timestep) / self.spec.control_rate
        self.substeps = round(ratio)
        if self.substeps < 1 or abs(ratio - self.substeps) > 1e-9 * ratio:
            raise SpecError(
                f"control_rate = {self.spec.control_rate} Hz does not divide the physics rate "
                f"{1.0 / plant.timestep:g} Hz; allowed: physics rate / n for a whole n ≥ 1"
            )
        self._torque = np.zeros((0, 2))
        self._batch = 0

    @property
    def dt(self) -> float:
        """Control period (s)."""
        return self.substeps * self.plant.timestep

    @property
    def batch(self) -> int:
        return self._batch

    @property
    def diverged(self) -> np.ndarray:
        """Gimbals whose simulation went unstable since their reset, shape (B,)."""
        return self.plant.diverged

    def reset(
        self,
        batch: int,
        rng: np.random.Generator,
        indices: np.ndarray | None = None,
        joint_angle: np.ndarray | None = None,
        joint_rate: np.ndarray | None = None,
    ) -> None:
        """Reset all gimbals, or only ``indices``, at time 0.

        The carrier starts on its profile (position and velocity at t = 0), so
        its servos start without a transient. ``joint_angle`` (shape (n, 2),
        rad) sets the initial gimbal angles of the n reset gimbals (zero by
        default); ``joint_rate`` (rad/s) their rates, by default those that
        cancel the carrier's rotation (:func:`~gimbal_sim.kinematics.stabilizing_joint_rates`),
        so that a run starts stabilized instead of with a lurch. Pass zeros to
        start locked to the carrier.
        """
        # every argument is checked before any stage changes: a refused reset leaves
        # the loop exactly as it was
        if not isinstance(rng, np.random.Generator):
            raise SpecError(f"rng = {rng!r}; a numpy.random.Generator is required")
        batch = require_batch(batch)
        if indices is not None and batch != self._batch:
            raise SpecError(
                f"a partial reset keeps the batch; got batch = {batch} for a loop of "
                f"{self._batch} gimbal(s); reset all first"
            )
        selected = require_reset_indices(indices, batch)
        idx = np.arange(batch) if selected is None else selected
        for key, value in (("joint_angle", joint_angle), ("joint_rate", joint_rate)):
            if value is not None:
                require_finite_array(key, require_shape(key, value, (idx.size, 2)))
        if indices is None:
            self._batch = batch
            self._torque = np.zeros((batch, 2))
        carrier_rng, command_rng, sensor_rng = rng.spawn(3)
        self.carrier.reset(batch, carrier_rng, indices)
        if self.command is not None:
            self.command.reset(batch, command_rng, indices)
        position, velocity, _ = self.carrier.evaluate(np.zeros(batch))
        angle = np.zeros((idx.size, 2)) if joint_angle is None else joint_angle
        if joint_rate is None:
            joint_rate = stabilizing_joint_rates(position[idx], velocity[idx], angle)
        self.plant.reset(
            batch,
            indices,
            carrier_position=position[idx],
            carrier_velocity=velocity[idx],
            joint_angle=angle,
            joint_rate=joint_rate,
        )
        self.sensors.reset(batch, sensor_rng, indices)
        self.filter.reset(batch, self.dt, indices)
        self.controller.reset(batch, self.dt, indices)
        self._torque[idx] = 0.0

    def step(self, torque: np.ndarray | None = None) -> Tick:
        """Advance one control tick.

        Parameters
        ----------
        torque : ndarray, shape (B, 2), optional
            Torque commands (N·m) to apply during this tick in place of the
            controller's (torque mode, for an agent). The controller still
            runs, so its output is in the returned tick.
        """
        if torque is not None:
            applied = np.asarray(torque, dtype=float)
            if applied.shape != (self._batch, 2):
                raise SpecError(f"torque has shape {applied.shape}; expected ({self._batch}, 2)")
            if not np.isfinite(applied).all():
                raise SpecError(f"torque = {applied.tolist()} is not finite")
        else:
            applied = self._torque
        for _ in range(self.substeps):
            truth = self.plant.step(applied, self.carrier.evaluate(self.plant.time))
            if self.spec.on_divergence == "raise" and self.plant.diverged.any():
                which = np.flatnonzero(self.plant.diverged).tolist()
                raise SimulationDiverged(
                    f"gimbal(s) {which} diverged at t = {truth.time[which]} s; the model or "
                    "the commands are unstable at this time step"
                )
            measurement = self.sensors.step(truth)
        estimate = self.filter.step(measurement)
        command = (
            np.zeros((self._batch, 2))
            if self.command is None
            else self.command.evaluate(truth.time)[0]
        )
        self._torque = self.controller.step(command, estimate, measurement)
        return Tick(truth, measurement, estimate, command, self._torque)

    def run(
        self,
        duration: float,
        batch: int,
        rng: np.random.Generator,
        progress: bool = False,
    ) -> Record:
        """Reset, run for ``duration`` seconds and return the recorded signals.

        ``progress`` shows a tqdm bar on stderr (only when stderr is a terminal).
        """
        require_positive("duration", duration)
        self.reset(batch, rng)
        ticks = round(duration / self.dt)
        record = Record(ticks)
        with tqdm(
            total=ticks,
            disable=not progress or None,
            unit="tick",
            unit_scale=self.dt,
            desc="simulating",
            leave=False,
        ) as bar:
            for k in range(ticks):
                record.store(k, self.step())
                bar.update()
        return record


_RECORDED = {
    "time": lambda t: t.truth.time,
    "command": lambda t: t.command,
    "torque_command": lambda t: t.torque_command,
    "motor_torque": lambda t: t.truth.motor_torque,
    "true_rate": lambda t: t.truth.imu_rate,
    "measured_rate": lambda t: t.measurement.gyro,
    "accel_pairs": lambda t: t.measurement.accel_pairs,
    "encoder": lambda t: t.measurement.encoder,
    "estimated_rate": lambda t: t.estimate.rate,
    "joint_angle": lambda t: t.truth.joint_angle,
    "los_angles": lambda t: t.truth.los_angles,
    "payload_rotation": lambda t: t.truth.payload_rotation,
    "carrier_position": lambda t: t.truth.carrier_position,
    "carrier_velocity": lambda t: t.truth.carrier_velocity,
}


class Record:
    """Signals of a run, batch-first as everywhere: each array is shaped (B, T, ...).

    ``arrays`` holds ``time`` (s), ``command`` (rad/s), ``torque_command`` and
    ``motor_torque`` (N·m), ``true_rate`` and ``measured_rate`` (IMU frame,
    rad/s), ``accel_pairs`` (m/s², [axis, member]) and ``encoder`` (rad) as
    measured, ``estimated_rate`` (per axis, rad/s), ``joint_angle`` and
    ``los_angles`` (rad), ``payload_rotation``, ``carrier_position`` and
    ``carrier_velocity`` (m, rad and rates). :attr:`measurement` gives the
    measured part as a record a filter can replay
    (:func:`gimbal_sim.filters.run_filter`).
    """

    def __init__(self, ticks: int) -> None:
        self.ticks = ticks
        self.arrays: dict[str, np.ndarray] = {}

    def store(self, k: int, tick: Tick) -> None:
        """Keep tick number ``k``; the arrays are allocated at the first tick."""
        for name, get in _RECORDED.items():
            value = get(tick)
            if name not in self.arrays:
                self.arrays[name] = np.empty((value.shape[0], self.ticks, *value.shape[1:]))
            self.arrays[name][:, k] = value

    @property
    def measurement(self) -> Measurement:
        """What the sensors reported, as a record (arrays (B, T, ...))."""
        a = self.arrays
        return Measurement(
            time=a["time"],
            gyro=a["measured_rate"],
            accel_pairs=a["accel_pairs"],
            encoder=a["encoder"],
        )

    def save(self, path: str) -> None:
        """Write the arrays to an ``.npz`` file."""
        np.savez_compressed(path, **self.arrays)
