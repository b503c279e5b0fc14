"""One control tick of the shipped stages through compiled kernels (:mod:`gimbal_sim.fused`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from gimbal_sim.engine import GeneralTick
from gimbal_sim.filters.kalman.filter import FusionKalmanFilter
from gimbal_sim.fused.composed import after_physics, before_physics, sense
from gimbal_sim.kernels import NONFINITE_CONTROLLER_INPUT, NONFINITE_MEASUREMENT, OK, UNSTABLE
from gimbal_sim.loop import ClosedLoop, Tick
from gimbal_sim.plant.gimbal_plant import GimbalPlant
from gimbal_sim.plant.kernels import PlantKernelState
from gimbal_sim.plant.truth import TruthRows, sensor_spans
from gimbal_sim.profiles import make_profile
from gimbal_sim.profiles.base import Profile
from gimbal_sim.sensors.suite import SensorSuite
from gimbal_sim.signals import AXES, Estimate, Measurement, PlantTruth
from gimbal_sim.validation import SpecError

_STAGE_NAMES = ("plant", "sensors", "filter", "controller", "carrier", "command")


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
        self._stages = tuple(getattr(loop, name) for name in _STAGE_NAMES)
        self._columns = sensor_spans(loop.plant.columns)
        # no command profile: a profile of no components, exactly 0 (the general path's)
        self._zero_command = make_profile([], AXES).kernel_state()
        self._no_offset = np.empty((0, 2))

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

    # -- the tick ----------------------------------------------------------------------

    def step(self, torque: np.ndarray | None, rate_offset: np.ndarray | None) -> Tick:
        """One tick (:meth:`ClosedLoop.step`): the kernels around each physics step, or the
        general engine from where they hand over."""
        loop = self.loop
        if any(getattr(loop, n) is not s for n, s in zip(_STAGE_NAMES, self._stages, strict=True)):
            self._refuse_replaced()
        filter_state, controller_state = self._decision_states()
        plant, substeps = loop.plant, loop.substeps
        state = plant.kernel_state()
        applied = self.torque_command if torque is None else torque
        last = None
        for step in range(substeps):
            held = applied if step == substeps - 1 else self.held
            loop.sensors.ensure(1)
            reference = np.empty((3, loop.batch, state.servo_columns.size))
            if before_physics(state, loop.carrier.kernel_state(), held, reference) != OK:
                return self._general_from(step, applied, rate_offset, last)
            plant.step_gimbals()
            if step == substeps - 1:
                break
            outputs = plant.outputs()
            truth, out = self._rows(state, outputs[0])
            sensors = self._columns, loop.sensors.kernel_state()
            if sense(state, *outputs, truth, *sensors, out) != OK:
                return self._general_from(step + 1, applied, rate_offset, self._unstable())
            last = self._measured(truth, out)
        if substeps > 1:
            self.held = applied.copy()
        return self._after_physics(state, filter_state, controller_state, rate_offset)

    def _decision_states(self) -> tuple[NamedTuple, NamedTuple]:
        """The filter's and the controller's kernel states for this tick (the Kalman
        filter's gain schedule built through its oldest gimbal's age first)."""
        loop = self.loop
        states = []
        for name in ("filter", "controller"):
            stage = getattr(loop, name)
            state = stage.kernel_state()
            if state is None:
                raise FusedRefusal(f"{name} {type(stage).__name__} (it wraps one without kernels)")
            if isinstance(stage, FusionKalmanFilter):
                state = stage.extend_schedule(int(state.age.max()))
            states.append(state)
        return tuple(states)

    def _rows(self, state: PlantKernelState, sensordata: np.ndarray) -> tuple[TruthRows, _Outputs]:
        """Fresh arrays for a physics step's truth (``sensordata`` (B, n) its outputs) and
        the tick's outputs."""
        batch, width = sensordata.shape
        truth = TruthRows.empty(batch, width, state.acc_dofs.size)
        return truth, _Outputs.empty(batch, 2 * len(self.loop.filter.fields))

    def _measured(self, truth: TruthRows, out: _Outputs) -> tuple[PlantTruth, Measurement]:
        """The truth and the measurement the kernels wrote, as the stages return them."""
        measurement = Measurement(
            time=truth.time.copy(), gyro=out.gyro, accel_pairs=out.pairs, encoder=out.encoder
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

    def _after_physics(
        self,
        state: PlantKernelState,
        filter_state: NamedTuple,
        controller_state: NamedTuple,
        offset: np.ndarray | None,
    ) -> Tick:
        """The kernels after the last physics step
        (:func:`~gimbal_sim.fused.composed.after_physics`) and the tick they give, or the
        general engine's end of it."""
        loop = self.loop
        plant, filt = loop.plant, loop.filter
        outputs = plant.outputs()
        truth, out = self._rows(state, outputs[0])
        command = self._zero_command if loop.command is None else loop.command.kernel_state()
        status = after_physics(
            state,
            *outputs,
            truth,
            self._columns,
            loop.sensors.kernel_state(),
            filter_state,
            command,
            self._no_offset if offset is None else offset,
            controller_state,
            out,
        )
        if status == UNSTABLE:
            truth, measurement = self._unstable()
            return self.finish(truth, measurement, filt.step(measurement), offset)
        plant_truth, measurement = self._measured(truth, out)
        if status == NONFINITE_MEASUREMENT:
            return self.finish(plant_truth, measurement, filt.step(measurement), offset)
        estimate = Estimate(
            rejected=out.rejected,
            **{name: out.estimate[:, 2 * f : 2 * f + 2] for f, name in enumerate(filt.fields)},
        )
        if status == NONFINITE_CONTROLLER_INPUT:
            return self.finish(plant_truth, measurement, estimate, offset)
        self.torque_command = out.torque
        return Tick(plant_truth, measurement, estimate, out.command, out.torque)

    def _refuse_replaced(self) -> None:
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
