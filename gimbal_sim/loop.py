"""The closed loop: carrier motion → physics → sensors → filter → controller → motors.

One control tick (:meth:`ClosedLoop.step`) runs n = ``physics_rate /
control_rate`` physics steps (h each, T = n·h), the sensors sampling every
physics step; then the filter sees the last measurement and the controller
computes the commands. Data goes one way; truth is returned beside the
measurement, never inside it.

**Timing.** The torque computed at tick k switches in at the last physics step
of tick k + 1 (its first n − 1 steps keep the previous torque) and is held for
T. MuJoCo computes the sensors at the start of ``mj_step``, so tick k's
measurement is the state at t_m = (k + 1)·T − h and its torque acts over
[t_m + T, t_m + 2T): exactly one control period from sample to actuation and a
T-long zero-order hold, whatever n — the sampled-data loop of
:mod:`gimbal_sim.analysis.linear` (delay z⁻¹, no sample offset). At n = 1 that is the
plain "apply over the next tick". Switching at the start of tick k + 1 instead
would make the delay h, not T: raising the physics rate (for a structural
mode) would then shorten the control delay and flatter the loop. A sensor
whose output rate is below the physics rate takes its output sample at the
last physics step of each of its periods (:mod:`gimbal_sim.sensors.models`),
so at an output rate equal to the control rate the loop reads a fresh sample,
not one held from the tick's first step.

**Engines.** What runs a tick is the loop's :class:`TickEngine`: the
general one (:class:`gimbal_sim.engine.GeneralTick`, the stages' own ``step`` one
after another) or one the scenario injects, such as the compiled
:class:`gimbal_sim.fused.FusedTick`; both build on this module.

All randomness comes from the Generator given to :meth:`ClosedLoop.reset`.
It is split (``Generator.spawn``) into one independent stream per random
stage, so that changing, say, the carrier profile leaves the sensor noise
realisation unchanged.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from tqdm.auto import tqdm

from gimbal_sim.limits import run_ticks
from gimbal_sim.plant.gimbal_plant import GimbalPlant
from gimbal_sim.plant.kinematics import stabilizing_joint_rates
from gimbal_sim.plugins import load_object
from gimbal_sim.signals import Estimate, Measurement, PlantTruth
from gimbal_sim.stages import Controller, Filter, Profile, Sensors, protocol_methods
from gimbal_sim.validation import (
    SpecError,
    require_batch,
    require_bool,
    require_choice,
    require_finite_array,
    require_positive,
    require_reset_indices,
    require_shape,
)


def _streams(
    rng: np.random.Generator | Sequence[np.random.Generator], count: int
) -> list[np.random.Generator] | None:
    """None for one Generator; the per-gimbal Generators, checked, otherwise."""
    if isinstance(rng, np.random.Generator):
        return None
    if isinstance(rng, str | bytes) or not isinstance(rng, Sequence):
        raise SpecError(
            f"rng = {rng!r}; a numpy.random.Generator, or one per reset gimbal, is required"
        )
    streams = list(rng)
    if len(streams) != count or not all(isinstance(g, np.random.Generator) for g in streams):
        raise SpecError(
            f"rng holds {len(streams)} item(s); one numpy.random.Generator per reset gimbal "
            f"({count}) is required"
        )
    return streams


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
        ``"raise"`` stops with :class:`~gimbal_sim.plant.gimbal_plant.SimulationDiverged`
        naming the gimbal; ``"flag"`` freezes that gimbal (see
        :meth:`ClosedLoop.step`) and leaves it to the caller, who reads
        :attr:`ClosedLoop.diverged` (the environment terminates that episode).
    on_rejected : {"warn", "raise", "ignore"}
        What :meth:`ClosedLoop.run` does when the filter rejects measurements
        (non-finite samples it only predicted over): ``"warn"`` (a
        :class:`RejectedMeasurementsWarning` at the end of the run, with the
        count per gimbal), ``"raise"`` (:class:`RejectedMeasurementsError` at
        the first), or ``"ignore"``. Every rejection is recorded either way
        (``Record.arrays["rejected"]``) and counted in the metrics.
    fused : bool
        Run each tick through the fused engine (:mod:`gimbal_sim.fused`,
        compiled kernels composed into one tick) instead of the stages' own
        ``step`` one after another (:class:`gimbal_sim.engine.GeneralTick`): the same tick to
        rounding (bit for bit: both run the stages' kernels), faster at small
        batches. Only stages with kernels are accepted (every shipped one);
        building a loop with anything else refuses and names it
        (:meth:`~gimbal_sim.fused.FusedTick.refusal`), so a user's own stage
        runs on the general path (``fused = False``, the default).
    """

    control_rate: float = 1000.0
    on_divergence: str = "raise"
    on_rejected: str = "warn"
    fused: bool = False

    def __post_init__(self) -> None:
        require_positive("control_rate", self.control_rate)
        require_bool("fused", self.fused)
        require_choice("on_divergence", self.on_divergence, ("raise", "flag"))
        require_choice("on_rejected", self.on_rejected, ("warn", "raise", "ignore"))


class TickEngine(Protocol):
    """What advances a :class:`ClosedLoop` by one control tick; built by the loop, with the
    loop, through the ``engine`` callable it is given (``engine(loop)``).

    ``reset(batch, indices)`` runs at the end of every :meth:`ClosedLoop.reset`
    (after the stages'), ``indices`` None for all gimbals; ``step(torque,
    rate_offset)`` runs one tick with the loop's inputs already checked (each
    None or a finite (B, 2) array; :meth:`ClosedLoop.step`) and returns its
    :class:`Tick`. An engine keeps whatever it carries from tick to tick (the
    torque command that acts from the next tick on) and leaves the stages as
    their own ``step`` would, so that engines can be compared tick for tick.
    """

    def reset(self, batch: int, indices: np.ndarray | None) -> None: ...

    def step(self, torque: np.ndarray | None, rate_offset: np.ndarray | None) -> Tick: ...


EngineFactory = Callable[["ClosedLoop"], TickEngine]
"""Builds a loop's :class:`TickEngine` from the loop (an engine class)."""

GENERAL_ENGINE = "gimbal_sim.engine:GeneralTick"
"""The engine a loop runs when it is given none and ``spec.fused`` is off
(:class:`gimbal_sim.engine.GeneralTick`, the stages' own ``step`` one after another):
loaded by its dotted path, as :data:`FUSED_ENGINE` is, because an engine builds on this
module."""

FUSED_ENGINE = "gimbal_sim.fused:FusedTick"
"""The engine ``LoopSpec(fused=True)`` runs when the loop is given none: loaded by its
dotted path, as a plug-in stage is (:func:`gimbal_sim.plugins.load_object`), because
:mod:`gimbal_sim.fused` builds on this module, not the other way round. A scenario
injects the engine itself (:meth:`gimbal_sim.scenario.loader.Scenario.build`)."""


class RejectedMeasurementsWarning(RuntimeWarning):
    """The filter rejected (predicted over) non-finite measurements during a run."""


class RejectedMeasurementsError(RuntimeError):
    """The filter rejected a measurement and the loop's policy is ``on_rejected="raise"``."""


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
    engine : callable, optional
        What builds the :class:`TickEngine` that runs each tick, called with
        the loop (a class such as :class:`~gimbal_sim.engine.GeneralTick` or
        :class:`gimbal_sim.fused.FusedTick`); the scenario injects it. By
        default :class:`~gimbal_sim.engine.GeneralTick`, or with ``spec.fused`` the engine
        :data:`FUSED_ENGINE` names.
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
        engine: EngineFactory | None = None,
    ) -> None:
        self.spec = spec or LoopSpec()
        for name, stage, protocol in (
            ("sensors", sensors, Sensors),
            ("filter", filter, Filter),
            ("controller", controller, Controller),
            ("carrier", carrier, Profile),
            ("command", command, Profile),
        ):
            if stage is None and name == "command":
                continue
            if not isinstance(stage, protocol):
                raise SpecError(
                    f"{name} = {stage!r} is not a {name} stage; it needs the methods "
                    f"{', '.join(protocol_methods(protocol))} "
                    f"(gimbal_sim.stages.{protocol.__name__})"
                )
        self.plant, self.sensors, self.filter = plant, sensors, filter
        self.controller, self.carrier, self.command = controller, carrier, command
        ratio = (1.0 / plant.timestep) / self.spec.control_rate
        self.substeps = round(ratio)
        if self.substeps < 1 or abs(ratio - self.substeps) > 1e-9 * ratio:
            raise SpecError(
                f"control_rate = {self.spec.control_rate} Hz does not divide the physics rate "
                f"{1.0 / plant.timestep:g} Hz; allowed: physics rate / n for a whole n ≥ 1"
            )
        self._batch = 0
        if engine is None:
            engine = load_object(FUSED_ENGINE if self.spec.fused else GENERAL_ENGINE, "fused")
        self.engine: TickEngine = engine(self)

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
        rng: np.random.Generator | Sequence[np.random.Generator],
        indices: np.ndarray | None = None,
        joint_angle: np.ndarray | None = None,
        joint_rate: np.ndarray | None = None,
    ) -> None:
        """Reset all gimbals, or only ``indices``, at time 0.

        The carrier starts on its profile (position and velocity at t = 0), so
        its servos start without a transient. ``joint_angle`` (shape (n, 2),
        rad) sets the initial gimbal angles of the n reset gimbals (zero by
        default); ``joint_rate`` (rad/s) their rates, by default those that
        cancel the carrier's rotation
        (:func:`~gimbal_sim.plant.kinematics.stabilizing_joint_rates`),
        so that a run starts stabilized instead of with a lurch. Pass zeros to
        start locked to the carrier.

        ``rng`` is one Generator, split into one stream per random stage
        (``Generator.spawn``), or one Generator per reset gimbal: then gimbal i
        draws only from its own, so it runs exactly as a batch-1 loop reset
        with that Generator would, whatever the batch (what a vector
        environment needs to equal one environment per gimbal).
        """
        # every argument is checked before any stage changes: a refused reset leaves
        # the loop exactly as it was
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
        if joint_angle is not None:
            self.plant.check_joint_angle(require_shape("joint_angle", joint_angle, (idx.size, 2)))
        streams = _streams(rng, idx.size)
        if indices is None:
            self._batch = batch
        # the three random stages, each with its own stream (a missing command's unused)
        random_stages = (self.carrier, self.command, self.sensors)
        if streams is None:
            for stage, stream in zip(random_stages, rng.spawn(3), strict=True):
                if stage is not None:
                    stage.reset(batch, stream, indices)
        else:
            if indices is None:
                # shape the stages for the batch; every gimbal then redraws from its own
                for stage in random_stages:
                    if stage is not None:
                        stage.reset(batch, np.random.default_rng(0))
            for i, gimbal_rng in zip(idx, streams, strict=True):
                for stage, stream in zip(random_stages, gimbal_rng.spawn(3), strict=True):
                    if stage is not None:
                        stage.reset(batch, stream, np.array([i]))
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
        self.filter.reset(batch, self.dt, indices)
        self.controller.reset(batch, self.dt, indices)
        self.engine.reset(batch, indices)

    def step(
        self, torque: np.ndarray | None = None, rate_offset: np.ndarray | None = None
    ) -> Tick:
        """Advance one control tick.

        Parameters
        ----------
        torque : ndarray, shape (B, 2), optional
            Torque commands (N·m) to apply from this tick in place of the
            controller's (torque mode, for an agent): like the controller's,
            they switch in at the tick's last physics step (module docstring,
            Timing). The controller still runs, so its output is in the
            returned tick.
        rate_offset : ndarray, shape (B, 2), optional
            Rate (rad/s) added to the command profile's this tick, before the
            controller sees it (an outer loop's or an agent's correction).

        With ``on_divergence="flag"`` a diverged gimbal is frozen: its truth,
        measurement and estimate are NaN from then on, its controller gets
        zeros and its torque is zero, and the others run on unaffected.
        """
        applied = None if torque is None else self._checked("torque", torque)
        offset = None if rate_offset is None else self._checked("rate_offset", rate_offset)
        return self.engine.step(applied, offset)

    def _checked(self, key: str, value: np.ndarray) -> np.ndarray:
        try:
            arr = None if isinstance(value, str) else np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.shape != (self._batch, 2):
            raise SpecError(
                f"{key} = {value!r}; an array of shape ({self._batch}, 2) (N·m or rad/s per "
                "gimbal and axis) is required"
            )
        if not np.isfinite(arr).all():
            raise SpecError(f"{key} = {arr.tolist()} is not finite")
        return arr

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
        ticks = run_ticks(duration, self.dt, require_batch(batch))
        self.reset(batch, rng)
        record = Record(ticks)
        with tqdm(
            total=ticks,
            disable=not progress or None,
            # counted in simulated seconds: "2.00/5.00 s simulated [..., 1.7 sim-s/s]"
            unit=" sim-s",
            unit_scale=self.dt,
            bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s simulated "
            "[{elapsed}<{remaining}, {rate_fmt}]",
            desc="simulating",
            leave=False,
        ) as bar:
            for k in range(ticks):
                tick = self.step()
                record.store(k, tick)
                if self.spec.on_rejected == "raise" and tick.estimate.rejected is not None:
                    if tick.estimate.rejected.any():
                        which = np.flatnonzero(tick.estimate.rejected).tolist()
                        raise RejectedMeasurementsError(
                            f"the filter rejected a non-finite measurement of gimbal(s) {which} "
                            f"at t = {tick.truth.time[which]} s (on_rejected = 'raise')"
                        )
                bar.update()
        counts = record.arrays["rejected"].sum(axis=1)
        if self.spec.on_rejected == "warn" and counts.any():
            warnings.warn(
                f"the filter rejected {int(counts.sum())} non-finite measurement(s) of "
                f"{ticks} tick(s) (per gimbal: {counts.tolist()}); its estimate only "
                "predicted over them",
                RejectedMeasurementsWarning,
                stacklevel=2,
            )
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
    "rejected": lambda t: (
        np.zeros(t.estimate.rate.shape[0], dtype=bool)
        if t.estimate.rejected is None
        else t.estimate.rejected
    ),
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
    measured, ``estimated_rate`` (per axis, rad/s), ``rejected`` (bool: the
    filter refused that tick's measurement and only predicted), ``joint_angle`` and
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
            value = np.asarray(get(tick))
            if name not in self.arrays:
                self.arrays[name] = np.empty(
                    (value.shape[0], self.ticks, *value.shape[1:]), dtype=value.dtype
                )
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
