"""One control tick of the shipped stages through compiled kernels (:mod:`gimbal_sim.fused`)."""

from __future__ import annotations

import operator
from typing import NamedTuple

import numpy as np

from gimbal_sim.engine import GeneralTick
from gimbal_sim.filters.kalman.filter import FusionKalmanFilter
from gimbal_sim.filters.kalman.schedule import NEVER
from gimbal_sim.fused.composed import AFTER, BEFORE, READY, SENSE, FusedState, stored_step
from gimbal_sim.fused.stored import StoredState, entry_point
from gimbal_sim.kernels import NONFINITE_MEASUREMENT, OK, UNSTABLE
from gimbal_sim.loop import ClosedLoop, Tick
from gimbal_sim.plant.gimbal_plant import GimbalPlant
from gimbal_sim.plant.truth import TruthRows, sensor_spans
from gimbal_sim.profiles import make_profile
from gimbal_sim.profiles.base import Profile
from gimbal_sim.sensors.suite import SensorSuite
from gimbal_sim.signals import AXES, Estimate, Measurement, PlantTruth
from gimbal_sim.validation import SpecError

_STAGE_NAMES = ("plant", "sensors", "filter", "controller", "carrier", "command")
_stages_of = operator.attrgetter(*_STAGE_NAMES)
"""The loop's stages, a tuple in :data:`_STAGE_NAMES` order (one C call: it runs every
tick)."""


class FusedRefusal(SpecError):
    """``fused = True`` with a stage that has no kernels; ``reason`` says which.

    :meth:`naming` rewords it with the stage names the user wrote (a scenario
    knows them; the loop has only the built classes).
    """

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(
            f"fused = True is refused: {reason}. The fused tick takes only stages with "
            "kernels of their own, every shipped one (gimbal_sim.fused.FusedTick.supports); "
            "allowed: fused = false, the general path, for anything else"
        )

    def naming(self, names: dict[str, str]) -> FusedRefusal:
        """The same refusal naming the stage as given: ``controller 'pi_dob' (class ...)``."""
        kind, _, built = self.reason.partition(" ")
        if kind not in names or not built:
            return self
        return FusedRefusal(f"{kind} {names[kind]!r} (class {built})")


class FusedTick(GeneralTick):
    """The tick engine (:class:`~gimbal_sim.loop.TickEngine`) of compiled kernels.

    A loop built with ``LoopSpec(fused=True)`` makes one and steps through
    it. It returns the same :class:`~gimbal_sim.loop.Tick` and leaves every
    stage as the general engine (:class:`~gimbal_sim.engine.GeneralTick`), which
    it hands back to for what its kernels do not handle, would: bit for bit, both
    running the stages' own kernels (``tests/test_fused.py``).

    Parameters
    ----------
    loop : ClosedLoop
        Its stages must pass :meth:`supports`.
    """

    def __init__(self, loop: ClosedLoop) -> None:
        reason = self.refusal(loop)
        if reason is not None:
            raise FusedRefusal(reason)
        super().__init__(loop)
        self._stages = _stages_of(loop)
        self._columns = sensor_spans(loop.plant.columns)
        # no command profile: a profile of no components, exactly 0 (the general path's)
        self._zero_command = make_profile([], AXES).kernel_state()
        self._no_offset = np.empty((0, 2))
        self._stored: StoredState | None = None
        self._ticks = self._horizon = 0
        self._tables: list[tuple] = []
        self._buffered = False
        """The last tick finished in the kernels: its outputs are in the stored buffers, and
        its torque in ``applied`` (stored_step, AFTER)."""
        self.serial = 0
        """Ticks begun (:meth:`advance`): which one the buffers hold."""

    # -- what the kernels implement ---------------------------------------------------

    @staticmethod
    def refusal(loop: ClosedLoop) -> str | None:
        """Why :meth:`supports` refuses ``loop`` (None when it accepts it)."""
        if type(loop.plant) is not GimbalPlant:
            return f"plant {type(loop.plant).__name__}"
        if sensor_spans(loop.plant.columns) is None:
            return "sensordata columns of the sensed truths not contiguous"
        for name, profile in (("carrier", loop.carrier), ("command", loop.command)):
            if profile is not None and not isinstance(profile, Profile):
                return f"{name} {type(profile).__name__} (a gimbal_sim Profile needed)"
        if type(loop.sensors) is not SensorSuite:
            return f"sensors {type(loop.sensors).__name__}"
        for name in ("filter", "controller"):
            if not callable(getattr(getattr(loop, name), "kernel_state", None)):
                return f"{name} {type(getattr(loop, name)).__name__}"
        if loop.filter.fields[0] != "rate":
            return f"filter {type(loop.filter).__name__} (its first estimate is not the rate)"
        return None

    @classmethod
    def supports(cls, loop: ClosedLoop) -> bool:
        """True if every stage of ``loop`` has row kernels (:mod:`gimbal_sim.kernels`).

        The :class:`GimbalPlant` (any drive, friction, structural modes and
        physics steps per tick), a :class:`SensorSuite` (every sensor option),
        :class:`Profile` carriers and commands (every component), and a filter
        and a controller whose ``kernel_state()`` is not None: every shipped
        filter and controller, a shipped wrapper (pointing loop, zero-rate
        calibration, torque shaping) around a shipped controller. A controller
        or filter without kernels is refused here by class, or, a shipped
        wrapper around one, at the loop's first tick. Everything else runs on
        the general path.
        """
        return cls.refusal(loop) is None

    # -- the stored state ----------------------------------------------------------------

    def reset(self, batch: int, indices: np.ndarray | None) -> None:
        """The general engine's reset; the stored state is built again at the next tick
        (the stages may change theirs until then)."""
        super().reset(batch, indices)
        self._drop()

    def _drop(self) -> None:
        self._buffered = False  # its buffers, and the tick in them, go with it
        if self._stored is not None:
            self._stored.close()
            self._stored = None

    def _current(self) -> StoredState:
        """The stored state (:class:`FusedState`), stored again where it went stale: after a
        reset, a refill of the sensors' noise buffers, where the Kalman gain table the
        stored one holds does not reach the ages this tick needs, or where the schedule
        has a newer one."""
        self._ticks += 1
        # the schedule is the process's, shared by every filter of the model: another
        # may have grown it, and the newest table is the one the general engine reads
        if self._stored is not None:
            stale = self._ticks > self._horizon
            for schedule, table in self._tables:  # a loop: this runs every tick
                stale = stale or schedule.table() is not table
            if stale:
                self._drop()
        if self._stored is None:
            self._store()
        return self._stored

    def _store(self) -> None:
        loop = self.loop
        filter_state, controller_state = self._decision_states()
        plant = loop.plant.kernel_state()
        model = loop.plant.model
        batch, width = loop.batch, model.nsensordata
        command = self._zero_command if loop.command is None else loop.command.kernel_state()
        self._stored = stored = StoredState(
            FusedState(
                plant=plant,
                carrier=loop.carrier.kernel_state(),
                columns=self._columns,
                sensors=loop.sensors.kernel_state(),
                filter=filter_state,
                command=command,
                controller=controller_state,
                applied=np.zeros((batch, 2)),
                held=np.zeros((batch, 2)),
                offset=np.zeros((batch, 2)),
                no_offset=self._no_offset,
                reference=np.empty((3, batch, plant.servo_columns.size)),
                sensordata=np.empty((batch, width)),
                qacc=np.empty((batch, model.nv)),
                warnings=np.empty((batch, plant.warnings.shape[1]), dtype=np.int32),
                truth=TruthRows.empty(batch, width, plant.acc_dofs.size),
                out=_Outputs.empty(batch, 2 * len(loop.filter.fields)),
            )
        )
        self._step = entry_point(stored_step, stored, READY, 1)
        self._ticks = 0

    def _decision_states(self) -> tuple[NamedTuple, NamedTuple]:
        """The filter's and the controller's kernel states (the Kalman filter's gain schedule
        built through its oldest gimbal's age first), and for how many ticks they hold."""
        loop = self.loop
        states = []
        self._horizon, self._tables = NEVER, []
        for name in ("filter", "controller"):
            stage = getattr(loop, name)
            state = stage.kernel_state()
            if state is None:
                raise FusedRefusal(f"{name} {type(stage).__name__} (it wraps one without kernels)")
            if isinstance(stage, FusionKalmanFilter):
                oldest = int(state.age.max())
                state = stage.extend_schedule(oldest)
                # ages grow by one a tick at most: a tick early, to stay clear of the edge
                self._horizon = min(self._horizon, state.gains.built_through - oldest - 1)
                self._tables.append((stage.schedule, state.gains))
            states.append(state)
        return tuple(states)

    # -- the tick ----------------------------------------------------------------------

    def step(self, torque: np.ndarray | None, rate_offset: np.ndarray | None) -> Tick:
        """One tick (:meth:`ClosedLoop.step`): the kernels around each physics step, or the
        general engine from where they hand over."""
        handed = self.advance(torque, rate_offset)
        return self.buffered_tick() if handed is None else handed

    def advance(self, torque: np.ndarray | None, rate_offset: np.ndarray | None) -> Tick | None:
        """:meth:`step` leaving the tick in the stored buffers: None where the kernels ran
        it whole (:meth:`buffered_tick` makes its :class:`~gimbal_sim.loop.Tick`, and
        :attr:`stored` holds it for other kernels, until the next tick), else the tick of
        the general engine that took over. ``torque`` and ``rate_offset`` as
        :meth:`ClosedLoop.step` checks them."""
        loop = self.loop
        self.serial += 1
        if _stages_of(loop) != self._stages:
            self._refuse_replaced()
        plant, substeps = loop.plant, loop.substeps
        stored = self._current()
        ready = self._step(stored.address, stored.witness, READY, substeps) == OK
        if not ready and loop.sensors.ensure(substeps):  # a refill replaced a noise buffer
            self._drop()
            self._store()
            stored = self._stored
        value, address, witness = stored.value, stored.address, stored.witness
        applied = self.torque_command if torque is None else torque
        # a tick the kernels finished left its torque there (stored_step, AFTER)
        if torque is not None or not self._buffered:
            np.copyto(value.applied, applied)
        self._buffered = False
        if substeps > 1:
            np.copyto(value.held, self.held)
        last = None
        for step in range(substeps):
            final = step == substeps - 1
            if self._step(address, witness, BEFORE, final) != OK:
                return self._general_from(step, applied, rate_offset, last)
            plant.step_gimbals()
            if final:
                break
            if self._step(address, witness, SENSE, 0) != OK:
                return self._general_from(step + 1, applied, rate_offset, self._unstable())
            last = self._measured(value)
        if substeps > 1:
            self.held = applied.copy()
        return self._after_physics(value, rate_offset)

    def offset_buffer(self) -> np.ndarray | None:
        """The stored buffer (B, 2) the next tick reads its rate offset from: a caller that
        writes the offset there and passes it to :meth:`advance` saves a copy (any other
        array is copied in). None before the first tick after a reset."""
        return None if self._stored is None else self._stored.value.offset

    @property
    def stored(self) -> StoredState:
        """The stored state (:class:`~gimbal_sim.fused.composed.FusedState`) the kernels
        ran the last tick on, its buffers holding that tick after an :meth:`advance` that
        returned None."""
        return self._stored

    def buffered_tick(self, serial: int | None = None) -> Tick:
        """The :class:`~gimbal_sim.loop.Tick` an :meth:`advance` that returned None left in
        the buffers (copies, the caller's to keep): that of tick :attr:`serial` ``serial``
        (the last if None), refused once a later tick ran."""
        if not self._buffered or serial not in (None, self.serial):
            raise SpecError(
                f"buffered_tick({serial!r}) after a tick the kernels did not finish, or "
                f"after the next one (tick {self.serial} ran last): the buffers hold only "
                "the last tick advance() ran whole"
            )
        value = self._stored.value
        truth, measurement = self._measured(value)
        command = value.out.command.copy()
        return Tick(truth, measurement, self._estimate(value), command, self.torque_command)

    def _estimate(self, value: FusedState) -> Estimate:
        """A copy of the estimate the filter's kernel wrote."""
        out = value.out
        estimated = out.estimate.copy()
        return Estimate(
            rejected=out.rejected.copy(),
            **{
                name: estimated[:, 2 * f : 2 * f + 2]
                for f, name in enumerate(self.loop.filter.fields)
            },
        )

    def _measured(self, value: FusedState) -> tuple[PlantTruth, Measurement]:
        """Copies of the truth and the measurement the kernels wrote, as the stages return
        them (the buffers are the next step's)."""
        truth = TruthRows(*(a.copy() for a in value.truth))
        out = value.out
        measurement = Measurement(
            time=truth.time.copy(),
            gyro=out.gyro.copy(),
            accel_pairs=out.pairs.copy(),
            encoder=out.encoder.copy(),
        )
        return truth.truth(self.loop.plant.columns), measurement

    def _unstable(self) -> tuple[PlantTruth, Measurement]:
        """A physics step the kernels found unstable, ended by the stages' own code: the
        plant marks the divergence, the sensors measure."""
        loop = self.loop
        truth = loop.plant.finish_step(loop.plant.time)
        self.check_divergence(truth)
        return truth, loop.sensors.step(truth)

    def _general_from(
        self,
        step: int,
        applied: np.ndarray,
        offset: np.ndarray | None,
        last: tuple[PlantTruth, Measurement] | None,
    ) -> Tick:
        """The rest of the tick from physics step ``step`` through the general engine."""
        truth, measurement = self.physics(applied, step, last)
        return self.finish(truth, measurement, self.loop.filter.step(measurement), offset)

    def _after_physics(self, value: FusedState, offset: np.ndarray | None) -> Tick | None:
        """The kernels after the last physics step
        (:func:`~gimbal_sim.fused.composed.after_physics`): None, the tick in the buffers,
        or the tick of the general engine's end of it."""
        loop = self.loop
        stored = self._stored
        if offset is not None and offset is not value.offset:
            np.copyto(value.offset, offset)
        status = self._step(stored.address, stored.witness, AFTER, offset is not None)
        if status == OK:
            self.torque_command = value.out.torque.copy()
            self._buffered = True
            return None
        filt = loop.filter
        if status == UNSTABLE:
            truth, measurement = self._unstable()
            return self.finish(truth, measurement, filt.step(measurement), offset)
        truth, measurement = self._measured(value)
        if status == NONFINITE_MEASUREMENT:
            return self.finish(truth, measurement, filt.step(measurement), offset)
        # NONFINITE_CONTROLLER_INPUT: the filter's kernel ran, the controller is the
        # general engine's
        return self.finish(truth, measurement, self._estimate(value), offset)

    def _refuse_replaced(self) -> None:
        self._buffered = False
        name = next(
            n
            for n, stage in zip(_STAGE_NAMES, self._stages, strict=True)
            if getattr(self.loop, n) is not stage
        )
        raise SpecError(
            f"the loop's {name} was replaced after the fused loop was built, and the kernels "
            "run the stages checked then; build a new ClosedLoop with the new stage (it "
            "checks them again), or one with fused = False"
        )


class _Outputs(NamedTuple):
    """What :func:`~gimbal_sim.fused.composed.after_physics` writes, (B, ...) each."""

    gyro: np.ndarray
    pairs: np.ndarray
    encoder: np.ndarray
    estimate: np.ndarray
    rejected: np.ndarray
    command: np.ndarray
    torque: np.ndarray
    profile: np.ndarray
    """Scratch: the command profile's p, v, a (3, B, 2)."""
    reading: np.ndarray
    """Scratch: one sensor reading (3,)."""

    @classmethod
    def empty(cls, batch: int, estimate: int) -> _Outputs:
        """Uninitialised outputs for ``batch`` gimbals and ``estimate`` estimate columns (the
        kernels allocate nothing, so they compile without numba's reference counting)."""
        return cls(
            np.empty((batch, 3)),
            np.empty((batch, 2, 2)),
            np.empty((batch, 2)),
            np.empty((batch, estimate)),
            np.empty(batch, dtype=bool),
            np.empty((batch, 2)),
            np.empty((batch, 2)),
            np.empty((3, batch, 2)),
            np.empty(3),
        )
