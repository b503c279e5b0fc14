"""The batch-first core both environments share: B gimbals, their observations, rewards
and truths, one control tick per call.

:class:`~gimbal_sim.env.GimbalEnv` is this at B = 1, :class:`~gimbal_sim.env.GimbalVectorEnv`
at B = N; one implementation serves both, and every quantity is computed row by
row, so gimbal i of a batch is bit for bit the gimbal of a single environment
with the same random stream.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from gimbal_sim.analysis.metrics import EXPOSURE, URAD, jitter_and_smear
from gimbal_sim.env.info import INFO_KEYS as INFO_KEYS  # re-exported: the env's info keys
from gimbal_sim.env.info import SCALAR_INFO_KEYS as SCALAR_INFO_KEYS
from gimbal_sim.env.info import StepInfo
from gimbal_sim.env.observation import (
    OBSERVATION_NAMES,
    OBSERVATION_STRUCTURE,
    observation_bounds,
    observation_space,
)
from gimbal_sim.env.outcome import Outcome, TickSpans
from gimbal_sim.fused import FusedTick
from gimbal_sim.kernels import kernel
from gimbal_sim.limits import MAX_BATCH, MAX_SEED, MAX_STEPS
from gimbal_sim.loop import ClosedLoop, Tick
from gimbal_sim.plant.gimbal_plant import PlantVariation
from gimbal_sim.plant.model import MOTORS
from gimbal_sim.scenario.arguments import make_task
from gimbal_sim.scenario.loader import Scenario
from gimbal_sim.scenario.task_spec import TaskSpec
from gimbal_sim.tunable import TunableStage, check_values
from gimbal_sim.validation import SpecError, require_int

RESET_OPTIONS = ("controller_parameters",)
"""Keys ``reset(options=...)`` accepts: ``controller_parameters``, values of the controller's
``tunable_parameters()`` (a number for every gimbal, or one per gimbal), set after the
stages' reset and before the reset's own tick."""

STOP_MARGIN = np.deg2rad(1.0)
"""rad: an episode ends when the elevation comes this close to its mechanical stop."""

INFO_METRIC_KEYS = {"jitter": "los_jitter_urad"}
"""The info key each ``info_metrics`` name of :class:`~gimbal_sim.scenario.task_spec.TaskSpec` adds
(only on request: the default step computes none of them)."""


class JitterWindow:
    """The line-of-sight jitter (µrad) of each gimbal's last complete exposure window.

    The pointing error θ (B, 2) (rad) of every tick fills a window of
    n = round(:data:`~gimbal_sim.analysis.metrics.EXPOSURE`/T) ticks per gimbal; when a
    gimbal's window is full, its jitter √mean((θ − θ̄_w)²) over the window
    (:func:`~gimbal_sim.analysis.metrics.jitter_and_smear`) replaces the one reported, and the
    next window starts. NaN until a gimbal's first window since its reset is complete.
    Each gimbal's window is its own (it restarts at that gimbal's reset), so a gimbal of
    a batch reports what a single one would.
    """

    def __init__(self, batch: int, dt: float) -> None:
        self.dt = dt
        self.size = max(2, round(EXPOSURE / dt))
        self.window = np.zeros((batch, 2, self.size))
        self.filled = np.zeros(batch, dtype=np.int64)
        self.jitter = np.full((batch, 2), np.nan)

    def reset(self, rows: np.ndarray | slice) -> None:
        self.filled[rows] = 0
        self.jitter[rows] = np.nan

    def step(self, pointing_error: np.ndarray) -> np.ndarray:
        """Add the tick's θ (B, 2) rad; the reported jitter (B, 2) µrad, a new array."""
        rows = np.arange(len(self.filled))
        self.window[rows, :, self.filled] = pointing_error
        self.filled += 1
        full = np.flatnonzero(self.filled == self.size)
        if full.size:
            jitter, _ = jitter_and_smear(self.window[full], self.dt, self.size * self.dt)
            self.jitter[full] = jitter[..., 0] * URAD
            self.filled[full] = 0
        return self.jitter.copy()


class GimbalTask:
    """B gimbals of one scenario as a reinforcement-learning task (batch-first).

    Parameters
    ----------
    scenario : Scenario
    task : TaskSpec
    batch : int
    """

    def __init__(self, scenario: Scenario, task: TaskSpec, batch: int) -> None:
        self.scenario, self.task, self.batch = scenario, task, batch
        self.loop: ClosedLoop = scenario.build(on_divergence="flag")
        plant = self.loop.plant
        self.geometry = plant.geometry
        model = plant.model
        elevation = model.joint("elevation")
        self.elevation_stop = (
            float(np.min(np.abs(elevation.range))) if elevation.limited[0] else np.pi / 2
        )
        limits = model.actuator_ctrlrange[[model.actuator(n).id for n in MOTORS]]
        self.torque_limit = np.abs(limits).min(axis=1)
        sensors = scenario.sensors
        gyro_range = getattr(getattr(sensors, "gyro", None), "range", 0.0)
        accel_range = getattr(getattr(sensors, "accelerometer", None), "range", 0.0)
        self.high = observation_bounds(gyro_range, accel_range, self.geometry, self.elevation_stop)
        self.low = -self.high
        self._stop_angle = self.elevation_stop - STOP_MARGIN
        # the reward's normalised terms side by side: rate error, pointing error, effort
        self._reward_scales = np.array(
            [task.rate_scale] * 2 + [task.angle_scale] * 2 + list(self.torque_limit)
        )
        # halved: each term is the mean over the two axes (exact, a power of two)
        self._reward_weights = 0.5 * np.array(
            [task.rate_weight, task.angle_weight, task.effort_weight]
        )
        self._gyro = getattr(self.loop.sensors, "gyro", None)
        self._no_bias = np.full((batch, 3), np.nan)
        self._gyro_bias = self._no_bias
        self.dt = self.loop.dt
        self._outcome = Outcome(
            batch,
            self.geometry,
            self.low,
            self.high,
            self._reward_scales,
            self._reward_weights,
            self.dt,
            self._stop_angle,
        )
        self.previous_action = np.zeros((batch, 2))
        # rad/s (B, 2): what the last tick's action added to the rate command (None: torque mode)
        self._rate_offset: np.ndarray | None = None
        self.step_period = self.dt * task.action_repeat
        """s: simulated time per environment step (``action_repeat`` control ticks)."""
        self._last_tick: Tick | int | None = None
        # a fused engine's ticks are read from its buffers where they are (TickSpans, of
        # the filter's fields as a reset makes them)
        self._fused = isinstance(self.loop.engine, FusedTick)
        self._spans: TickSpans | None = None
        self._jitter = JitterWindow(batch, self.dt) if "jitter" in task.info_metrics else None

    def reset(
        self,
        rngs: Sequence[np.random.Generator],
        indices: np.ndarray | None = None,
        parameters: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        """Restart all gimbals (``indices`` None) or some, each from its own Generator.

        ``parameters`` (from :meth:`reset_parameters`) go to the controller after
        the stages' reset.
        """
        rngs = list(rngs)
        rows_reset = np.arange(self.batch) if indices is None else np.asarray(indices)
        if self.task.randomize.active:
            # drawn from each gimbal's own generator before its reset, so that a
            # gimbal of a batch varies exactly as a single one would
            if indices is None:
                self.loop.plant.reset(self.batch)
            for i, rng in zip(rows_reset, rngs, strict=True):
                self.loop.plant.vary(int(i), PlantVariation(**self.task.randomize.draw(rng)))
        self.loop.reset(self.batch, rngs, indices)
        if self._fused:
            self._spans = TickSpans.of(self.loop.plant.columns, self.loop.filter.fields)
        # the gyro's true bias changes only here (its turn-on draw): read once per reset
        bias = getattr(self._gyro, "true_bias", None)
        self._gyro_bias = self._no_bias if bias is None else bias
        if parameters:
            self.loop.controller.set_parameters(parameters)
        rows = slice(None) if indices is None else indices
        self._outcome.reset(rows)
        self.previous_action[rows] = 0.0
        if self._jitter is not None:
            self._jitter.reset(rows)

    def reset_parameters(self, options: Mapping[str, Any] | None) -> dict[str, np.ndarray]:
        """The checked ``controller_parameters`` of reset ``options`` (arrays (B,)); an
        environment calls it before its reset changes anything."""
        if options is None:
            return {}
        if not isinstance(options, Mapping):
            raise SpecError(
                f"options = {options!r} is not a dict; allowed keys: {', '.join(RESET_OPTIONS)}"
            )
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise SpecError(
                f"options key(s) {', '.join(map(repr, unknown))} unknown; allowed: "
                f"{', '.join(RESET_OPTIONS)}"
            )
        values = options.get("controller_parameters")
        if values is None:
            return {}
        controller = self.loop.controller
        if not isinstance(controller, TunableStage):
            raise SpecError(
                f"options['controller_parameters'] given, but the controller "
                f"{type(controller).__name__} has no tunable parameters "
                "(gimbal_sim.tunable.TunableStage)"
            )
        if not isinstance(values, Mapping):
            raise SpecError(
                f"options['controller_parameters'] = {values!r} is not a dict of parameter "
                f"values; tunable: {', '.join(controller.tunable_parameters())}"
            )
        return check_values(values, controller.tunable_parameters(), self.batch)

    def check_action(
        self, action: Any, ignore: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The action (B, 2) clipped to [−1, 1], and which rows were clipped; refuses NaN.

        Rows in ``ignore`` (gimbals being reset) are not checked: they act with zero.
        """
        arr = action_array("action", action, self.batch)
        if ignore is not None and ignore.any():
            arr[ignore] = 0.0
        if within_unit_box(arr):
            return arr, np.zeros(self.batch, dtype=bool)
        if not np.isfinite(arr).all():
            raise SpecError(f"action = {arr.tolist()} is not finite; allowed: [-1, 1]")
        clipped = np.minimum(np.maximum(arr, -1.0), 1.0)  # finite here: np.clip's result
        return clipped, (clipped != arr).any(axis=1)

    def tick(self, action: np.ndarray) -> Tick:
        """One control tick with ``action`` (B, 2) in [−1, 1] (from :meth:`check_action`,
        whose ``ignore`` rows are zero: a gimbal's reset tick acts with zero)."""
        self._advance(action)
        return self.last_tick

    def _advance(self, action: np.ndarray) -> Tick | None:
        """:meth:`tick`, but None where a fused engine left the tick in its buffers
        (:meth:`~gimbal_sim.fused.FusedTick.advance`), for :meth:`outcome` to read there."""
        if self.task.action_mode == "torque":
            torque, offset = action * self.torque_limit, None
        else:
            buffer = self.loop.engine.offset_buffer() if self._fused else None
            if buffer is None:
                offset = action * self.task.max_rate
            else:  # written where the fused tick reads it
                offset = np.multiply(action, self.task.max_rate, out=buffer)
            self._rate_offset = offset
            torque = None
        if not self._fused:
            tick = self.loop.step(torque=torque, rate_offset=offset)
        else:  # the loop's checks hold: a finite action in [-1, 1] times finite limits
            tick = self.loop.engine.advance(torque, offset)
        self.previous_action = action
        self._last_tick = self.loop.engine.serial if tick is None else tick
        return tick

    @property
    def last_tick(self) -> Tick | None:
        """The tick just run (truth beside measurement), for metrics over a whole run;
        from a fused engine, made from its buffers when first asked for."""
        if isinstance(self._last_tick, int):  # the serial of the fused engine's tick
            self._last_tick = self.loop.engine.buffered_tick(self._last_tick)
        return self._last_tick

    def step(
        self, action: np.ndarray, clipped: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """One environment step: ``action_repeat`` control ticks with ``action`` (from
        :meth:`check_action`, which said which rows were ``clipped``), then
        :meth:`outcome`'s arrays, the last tick's, but with the reward the mean of the
        ticks' rewards and terminated if any tick ended the episode.

        ``clipped`` counts once per step (given to the last tick's outcome).
        """
        repeat = self.task.action_repeat
        if repeat == 1:  # the common case, without the accumulation
            return self.outcome(self._advance(action), clipped)
        total, ended = 0.0, np.zeros(self.batch, dtype=bool)
        unclipped = np.zeros(self.batch, dtype=bool)
        for k in range(repeat):
            obs, reward, terminated, info = self.outcome(
                self._advance(action), clipped if k == repeat - 1 else unclipped
            )
            total, ended = total + reward, ended | terminated
        return obs, total / repeat, ended, info

    @property
    def pointing_error(self) -> np.ndarray:
        """θ (B, 2) rad: the integral of the line-of-sight rate error since each reset."""
        return self._outcome.pointing_error

    @property
    def clipped_steps(self) -> np.ndarray:
        """Steps (B,) with a clipped action since each gimbal's reset."""
        return self._outcome.clipped_steps

    def outcome(
        self, tick: Tick | None, clipped: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, StepInfo]:
        """Observation (B, :data:`~gimbal_sim.env.observation.OBSERVATION_SIZE`) float32,
        reward (B,), terminated (B,) and info (a :class:`~gimbal_sim.env.info.StepInfo`
        of arrays (B, ...)) of the tick just run (``tick``; None: the one in the fused
        engine's buffers), by the one compiled kernel of :mod:`gimbal_sim.env.outcome`
        on either path; every array is the caller's to keep,
        shared with nothing the task changes.

        The reward of :class:`~gimbal_sim.scenario.task_spec.TaskSpec` (0 once diverged),

        .. math::

            r = -\\tfrac{1}{2} \\Big[ w_\\omega \\sum_a \\big(\\tfrac{e_a}{s_\\omega}\\big)^2
                + w_\\theta \\sum_a \\big(\\tfrac{\\theta_a}{s_\\theta}\\big)^2
                + w_u \\sum_a \\big(\\tfrac{\\tau_a}{\\tau_{\\max,a}}\\big)^2 \\Big],

        from the rate error e (B, 2) (rad/s), the pointing error θ (rad) and the delivered
        torque τ (B, 2) (N·m), each term summed over the axes, weighted (the weights
        halved: the ½), and added in that order, left to right.
        """
        if tick is None:  # the fused engine's buffers hold the tick (_advance)
            obs, reward, terminated, info = self._outcome.step_stored(
                self.loop.engine.stored,
                self._spans,
                self.previous_action,
                self._rate_offset,
                self._gyro_bias,
                clipped,
            )
        else:
            obs, reward, terminated, info = self._outcome.step(
                tick,
                self.previous_action,
                self._rate_offset,
                self.loop.diverged,
                self._gyro_bias,
                clipped,
            )
        if self._jitter is not None:
            jitter = self._jitter.step(self.pointing_error)
            info = info.with_entries({INFO_METRIC_KEYS["jitter"]: jitter})
        return obs, reward, terminated, info


@kernel
def within_unit_box(values: np.ndarray) -> bool:
    """True if every element of ``values`` (B, 2) lies in [−1, 1] (NaN does not): the
    happy path of :meth:`GimbalTask.check_action` in one compiled pass."""
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            if not -1.0 <= values[i, j] <= 1.0:
                return False
    return True


def action_array(key: str, action: Any, batch: int) -> np.ndarray:
    """``action`` as a new float array (``batch``, 2), or a :class:`SpecError` naming ``key``
    (the values are checked by :meth:`GimbalTask.check_action`)."""
    try:
        return np.array(action, dtype=float).reshape(batch, 2)
    except (TypeError, ValueError):
        raise SpecError(
            f"{key} = {action!r}; {batch}×2 finite numbers in [-1, 1] are required"
        ) from None


def gimbal_seeds(seed: Any, batch: int) -> list[int | None]:
    """One seed (or None) per gimbal of a vector environment, checked: ``seed + i`` for
    gimbal i from an int (as Gymnasium seeds the i-th environment of a ``SyncVectorEnv``
    and Stable-Baselines3 the i-th of a ``DummyVecEnv``), ``batch`` Nones from None, else
    the list of ``batch`` seeds (or Nones) itself."""
    if seed is None:
        return [None] * batch
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        # gimbal i gets seed + i, which must stay a seed too
        first = require_int("seed", seed, 0, MAX_SEED - (batch - 1))
        return [first + i for i in range(batch)]
    if isinstance(seed, str) or not isinstance(seed, Sequence | np.ndarray):
        raise SpecError(f"seed = {seed!r}; allowed: an int, None, or a list of {batch} (one each)")
    if len(seed) != batch:
        raise SpecError(
            f"seed has {len(seed)} entries; one per environment ({batch}) "
            "or a single int is required"
        )
    return [
        None if s is None else require_int(f"seed[{i}]", s, 0, MAX_SEED)
        for i, s in enumerate(seed)
    ]


@dataclass(frozen=True)
class EnvironmentSetup:
    """What an environment of N gimbals is built from (:func:`build_environment`): the
    one construction :class:`~gimbal_sim.env.GimbalEnv`,
    :class:`~gimbal_sim.env.GimbalVectorEnv` and the same-step batch of
    :class:`~gimbal_sim.env.sb3.GimbalVecEnv` share.

    Attributes
    ----------
    scenario : Scenario
    spec : TaskSpec
        The task settings (the scenario's ``[env]`` table over the arguments).
    task : GimbalTask
        The batch of all N gimbals.
    max_episode_steps : int
        Steps before truncation.
    single_observation_space, single_action_space : gymnasium.spaces.Box
        One gimbal's spaces.
    """

    scenario: Scenario
    spec: TaskSpec
    task: GimbalTask
    max_episode_steps: int
    single_observation_space: spaces.Box
    single_action_space: spaces.Box

    @property
    def num_envs(self) -> int:
        return self.task.batch

    observation_names = OBSERVATION_NAMES
    """The name of each observation element."""

    @property
    def observation_structure(self) -> dict[str, slice]:
        """Observation field name → its slice (a new dict, as Gymnasium v5's, for the
        environment to keep)."""
        return dict(OBSERVATION_STRUCTURE)


def build_environment(
    num_envs: int, max_episode_steps: int | None, arguments: Mapping[str, Any]
) -> EnvironmentSetup:
    """Build N gimbals of a scenario as an environment, every argument checked before
    anything is built (each error names its argument).

    Parameters
    ----------
    num_envs : int
        N, in [1, :data:`~gimbal_sim.limits.MAX_BATCH`].
    max_episode_steps : int or None
        Steps before truncation, in [1, :data:`~gimbal_sim.limits.MAX_STEPS`]; None: the
        scenario's ``duration`` / (control period × ``action_repeat``), rounded, at least 1.
    arguments : mapping
        The keyword arguments of :class:`~gimbal_sim.env.GimbalEnv` (scenario, stages,
        task settings; :func:`~gimbal_sim.scenario.arguments.make_task`), rendering
        aside; anything else is refused, ``max_episode_steps`` among them.
    """
    num_envs = require_int("num_envs", num_envs, 1, MAX_BATCH)
    if max_episode_steps is not None:
        max_episode_steps = require_int("max_episode_steps", max_episode_steps, 1, MAX_STEPS)
    scenario, spec = make_task(**arguments)
    task = GimbalTask(scenario, spec, num_envs)
    if max_episode_steps is None:
        # at least one: a duration shorter than a step (a long action_repeat) is one step
        max_episode_steps = max(1, round(scenario.duration / task.step_period))
    return EnvironmentSetup(
        scenario=scenario,
        spec=spec,
        task=task,
        max_episode_steps=max_episode_steps,
        single_observation_space=observation_space(task.high),
        single_action_space=spaces.Box(-1.0, 1.0, (2,), dtype=np.float32),
    )
