"""The filter stage's interface and the machinery every filter shares.

A filter turns the :class:`~gimbal_sim.signals.Measurement` of one control
tick into an :class:`~gimbal_sim.signals.Estimate`, for B gimbals at once:

>>> f.reset(batch, dt)                      # doctest: +SKIP
>>> estimate = f.step(measurement)          # once per tick   # doctest: +SKIP
>>> estimates = run_filter(f, record)       # a whole record  # doctest: +SKIP

The contract is :class:`gimbal_sim.stages.Filter`; :class:`FilterBase` is the
shared machinery of the shipped filters, not a base a user's filter needs.

Records
-------
:func:`run_filter` takes a *record*: a :class:`~gimbal_sim.signals.Measurement` whose
arrays carry a time axis right after the batch axis, ``time`` (B, T), ``gyro``
(B, T, 3), ``accel_pairs`` (B, T, 2, 2), ``encoder`` (B, T, 2). It returns an
:class:`~gimbal_sim.signals.Estimate` whose arrays are (B, T, 2) (``rejected``
(B, T)). It continues from the filter's current state, exactly as T calls
of ``step`` would (it *is* T calls of ``step``), so call ``reset`` first for
an offline study. :func:`stack_measurements` and :func:`stack_estimates` turn
per-tick lists into records.

Kernels
-------
A shipped filter's per-tick math is compiled (:mod:`gimbal_sim.kernels`):
``filter.kernel_state()`` is a NamedTuple of its live arrays, with
``skip`` (``on_nonfinite == "skip"``) and ``work`` (B, w), per-row scratch.
Its module defines two row kernels and registers them with
:func:`register_row_kernels` for its state class:

- ``measure(state, row, gyro, pairs) -> bool``: the measurements the filter
  uses, from row ``row`` of the gyro (B, 3) (rad/s) and accelerometer pairs
  (B, 2, 2) (m/s²), into ``state.work[row]``; True when they are all
  acceptable (finite, and within the filter's bounds);
- ``step(state, row, gyro, pairs, estimate, rejected) -> status``: one tick
  of gimbal ``row``: writes its estimate columns ``estimate[row]`` (of
  (B, 2F): the filter's :attr:`FilterBase.fields`, two columns each) and
  ``rejected[row]``; returns :data:`~gimbal_sim.kernels.NONFINITE_MEASUREMENT`,
  changing nothing, for an unacceptable measurement when ``state.skip`` is
  False.

Inputs and outputs are whole-batch arrays indexed by ``row``, as the state
is, and the kernels index them element by element: a view made per call
would cost two atomic reference counts per array and call. The row kernels
are ``@kernel(inline=True)``; a kernel composing them is compiled by
:func:`~gimbal_sim.kernels.kernel` too (NumPy's error model), or the inlined
code keeps the raising paths that make numba count references per row.

:func:`filter_measure` and :func:`filter_row` call the registered kernels of
whatever state they are given (resolved when compiled), and
:func:`filter_rows` steps a batch with them: what :meth:`FilterBase.step`
runs, and what a fused tick composes.

Non-finite measurements
-----------------------
A measurement a filter uses that holds NaN or ±inf is never absorbed into the
filter's state. With ``on_nonfinite = "skip"`` (the default) the filter only
predicts for that batch element, outputs its prediction and sets
``Estimate.rejected`` for it; with ``"raise"`` it raises
:class:`NonFiniteMeasurementError` before changing any state.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import fields
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numba.extending import overload

from gimbal_sim.kernels import NONFINITE_MEASUREMENT, OK, kernel
from gimbal_sim.signals import (
    GYRO_COMPONENT,
    NOMINAL_GEOMETRY,
    Estimate,
    Measurement,
    SensorGeometry,
)
from gimbal_sim.stages import Filter
from gimbal_sim.validation import (
    SpecError,
    as_float,
    require_batch,
    require_choice,
    require_reset_indices,
)

ON_NONFINITE = ("skip", "raise")
"""Allowed values of every filter spec's ``on_nonfinite``."""


class NonFiniteMeasurementError(ValueError):
    """A measurement held NaN or ±inf, and the spec said ``on_nonfinite = "raise"``."""


def check_on_nonfinite(value: str) -> None:
    """Spec check shared by every filter spec."""
    require_choice("on_nonfinite", value, ON_NONFINITE)


_ROW_KERNELS: dict[type, tuple[Callable[..., Any], Callable[..., Any]]] = {}
"""The (measure, step) row kernels of each filter state class (module docstring)."""


def register_row_kernels(
    state_class: type, measure: Callable[..., Any], step: Callable[..., Any]
) -> None:
    """Make ``measure`` and ``step`` the row kernels of filters whose kernel state is a
    ``state_class`` (a NamedTuple class), for :func:`filter_measure` and :func:`filter_row`."""
    _ROW_KERNELS[state_class] = (measure, step)


def filter_measure(state: NamedTuple, row: int, gyro: np.ndarray, pairs: np.ndarray) -> bool:
    """The registered ``measure`` row kernel of ``state``'s class; compiled code only."""
    raise TypeError("filter_measure is called from compiled kernels only")


def filter_row(
    state: NamedTuple,
    row: int,
    gyro: np.ndarray,
    pairs: np.ndarray,
    estimate: np.ndarray,
    rejected: np.ndarray,
) -> int:
    """The registered ``step`` row kernel of ``state``'s class; compiled code only."""
    raise TypeError("filter_row is called from compiled kernels only")


@overload(filter_measure, inline="always", jit_options={"cache": True})
def _filter_measure(state, row, gyro, pairs):
    measure = _ROW_KERNELS[state.instance_class][0]
    return lambda state, row, gyro, pairs: measure(state, row, gyro, pairs)


@overload(filter_row, inline="always", jit_options={"cache": True})
def _filter_row(state, row, gyro, pairs, estimate, rejected):
    step = _ROW_KERNELS[state.instance_class][1]
    return lambda state, row, gyro, pairs, estimate, rejected: step(
        state, row, gyro, pairs, estimate, rejected
    )


@kernel(allocates=False)
def filter_rows(state, gyro, pairs, estimate, rejected):
    """One tick of every gimbal: gyro (B, 3), pairs (B, 2, 2) → estimate (B, 2F), rejected (B,).

    With ``state.skip`` False, every row is measured first, and an
    unacceptable measurement in any row returns
    :data:`~gimbal_sim.kernels.NONFINITE_MEASUREMENT` with ``rejected``
    marking them and no state changed.
    """
    batch = gyro.shape[0]
    if not state.skip:
        refused = False
        for i in range(batch):
            rejected[i] = not filter_measure(state, i, gyro, pairs)
            refused |= rejected[i]
        if refused:
            return NONFINITE_MEASUREMENT
    for i in range(batch):
        status = filter_row(state, i, gyro, pairs, estimate, rejected)
        if status != OK:
            return status
    return OK


@kernel(inline=True)
def axis_rate(gyro, row, axis):
    """The gyro rate (rad/s) of gimbal axis ``axis`` (IMU z for azimuth, y for elevation)."""
    return gyro[row, GYRO_COMPONENT[axis]]


@kernel(inline=True)
def pair_angle(pairs, row, geometry, axis):
    """θ = asin(clip(−(a₊ + a₋)/(2g), ±1)) (rad) of a pair, NaN on the azimuth axis
    (:func:`~gimbal_sim.signals.pair_angle_and_acceleration`); ``geometry`` is
    :func:`geometry_array`'s."""
    if axis == 0:
        return math.nan
    sine = (pairs[row, axis, 0] + pairs[row, axis, 1]) * (-0.5 / geometry[2])
    return math.asin(min(max(sine, -1.0), 1.0))


@kernel(inline=True)
def pair_acceleration(pairs, row, geometry, axis):
    """α = (a₊ − a₋)/(2d) (rad/s²) of the pair of axis ``axis``."""
    return (pairs[row, axis, 0] - pairs[row, axis, 1]) / (2.0 * geometry[axis])


def geometry_array(geometry: SensorGeometry) -> np.ndarray:
    """(d_azimuth, d_elevation, g), m and m/s², as the kernels take a geometry."""
    return np.array([*np.asarray(geometry.pair_distance, dtype=float), geometry.gravity])


class FilterBase:
    """Batch bookkeeping, input screening and ``run`` for the concrete filters.

    Subclasses implement ``_reset_elements(indices)`` (``indices`` None = all)
    and either ``kernel_state`` (and register their row kernels, module
    docstring), which the default :meth:`step` runs, or ``step`` itself;
    ``reset`` validates its arguments and calls ``_setup`` on a full reset
    before ``_reset_elements``.
    """

    fields: ClassVar[tuple[str, ...]] = ("rate",)
    """The Estimate fields the row kernel writes, two estimate columns each, in order."""

    def __init__(self, on_nonfinite: str = "skip") -> None:
        check_on_nonfinite(on_nonfinite)
        self.on_nonfinite = on_nonfinite
        self.batch = 0
        self.dt = 0.0

    # -- reset ---------------------------------------------------------------------------
    def reset(self, batch: int, dt: float, indices: np.ndarray | None = None) -> None:
        if indices is None:
            batch = require_batch(batch)
            dt = as_float("dt", dt)
            if dt <= 0:
                raise SpecError(f"dt = {dt!r} s; a finite time step > 0 is required")
            self._setup(batch, dt)
            self.batch, self.dt = batch, dt
            self._reset_elements(None)
            return
        if self.batch == 0:
            raise SpecError("reset(..., indices) before any full reset; call reset(batch, dt)")
        if batch != self.batch or float(dt) != self.dt:
            raise SpecError(
                f"a partial reset keeps batch and dt; got batch={batch}, dt={dt}, "
                f"while the filter runs batch={self.batch}, dt={self.dt}"
            )
        self._reset_elements(require_reset_indices(indices, self.batch))

    def _setup(self, batch: int, dt: float) -> None:
        """Per-configuration work of a full reset (design, tables); nothing by default."""

    def _reset_elements(self, indices: np.ndarray | None) -> None:
        raise NotImplementedError

    # -- per tick ------------------------------------------------------------------------
    def _check(self, measurement: Measurement) -> None:
        """Refuse a step before reset and a measurement of the wrong shape (arrays expected)."""
        b = self.batch
        if measurement.gyro.shape != (b, 3) or measurement.accel_pairs.shape != (b, 2, 2):
            if self.batch == 0:
                raise SpecError(f"{type(self).__name__}.step before reset")
            raise SpecError(
                f"Measurement.gyro has shape {np.shape(measurement.gyro)} and accel_pairs "
                f"{np.shape(measurement.accel_pairs)}; expected ({b}, 3) and ({b}, 2, 2)"
            )

    def _screen(self, used: np.ndarray) -> np.ndarray:
        """Rejected flags (B,) of the values a filter uses, ``used`` (B, k); raise on demand."""
        if np.isfinite(used).all():
            return np.zeros(used.shape[0], dtype=bool)
        rejected = ~np.isfinite(used).all(axis=1)
        if self.on_nonfinite == "raise" and rejected.any():
            self._refuse(rejected)
        return rejected

    def _refuse(self, rejected: np.ndarray) -> None:
        which = np.flatnonzero(rejected)
        raise NonFiniteMeasurementError(
            f"{type(self).__name__}: non-finite measurement in batch element(s) "
            f"{which[:8].tolist()}{' ...' if which.size > 8 else ''}"
        )

    def kernel_state(self) -> NamedTuple | None:
        """The live arrays the row kernels step (module docstring); None: no kernel."""
        return None

    def _prepare(self) -> None:
        """Work of a tick before its kernels run (e.g. extending a gain table); none here."""

    def step(self, measurement: Measurement) -> Estimate:
        """One tick of every gimbal through :func:`filter_rows` and the row kernels."""
        self._check(measurement)
        self._prepare()
        estimate = np.empty((self.batch, 2 * len(self.fields)))
        rejected = np.empty(self.batch, dtype=bool)
        status = filter_rows(
            self.kernel_state(),
            np.ascontiguousarray(measurement.gyro, dtype=float),
            np.ascontiguousarray(measurement.accel_pairs, dtype=float),
            estimate,
            rejected,
        )
        if status == NONFINITE_MEASUREMENT:
            self._refuse(rejected)
        return Estimate(
            rejected=rejected,
            **{name: estimate[:, 2 * f : 2 * f + 2] for f, name in enumerate(self.fields)},
        )

    def run(self, record: Measurement) -> Estimate:
        """Filter a record from the current state: :func:`run_filter` on this filter."""
        return run_filter(self, record)


def run_filter(filter: Filter, record: Measurement) -> Estimate:
    """Run any filter over a record (arrays (B, T, ...)) from its current state.

    Exactly T calls of ``filter.step``, so it agrees with stepping by hand;
    call ``filter.reset`` first for an offline study. A loop
    :class:`~gimbal_sim.loop.Record` gives its record as ``record.measurement``.
    """
    ticks = _check_record(record, filter.batch if hasattr(filter, "batch") else None)
    return stack_estimates([filter.step(measurement_at(record, k)) for k in range(ticks)])


def measurement_at(record: Measurement, tick: int) -> Measurement:
    """Tick ``tick`` of a record (arrays (B, T, ...)) as a one-tick Measurement (views)."""
    return Measurement(
        time=record.time[:, tick],
        gyro=record.gyro[:, tick],
        accel_pairs=record.accel_pairs[:, tick],
        encoder=record.encoder[:, tick],
    )


def stack_measurements(ticks: Sequence[Measurement]) -> Measurement:
    """A record (arrays (B, T, ...)) from T one-tick measurements."""
    return Measurement(
        **{
            f.name: np.stack([getattr(m, f.name) for m in ticks], axis=1)
            for f in fields(Measurement)
        }
    )


def stack_estimates(ticks: Sequence[Estimate]) -> Estimate:
    """An estimate record (arrays (B, T, ...)) from T one-tick estimates; None stays None."""
    out = {}
    for f in fields(Estimate):
        values = [getattr(e, f.name) for e in ticks]
        out[f.name] = None if values[0] is None else np.stack(values, axis=1)
    return Estimate(**out)


def _check_record(record: Measurement, batch: int | None) -> int:
    time = np.asarray(record.time)
    if time.ndim != 2 or (batch is not None and time.shape[0] != batch):
        raise SpecError(f"record.time has shape {time.shape}; expected (B={batch}, T)")
    batch, ticks = time.shape
    for name, tail in (("gyro", (3,)), ("accel_pairs", (2, 2)), ("encoder", (2,))):
        got = np.shape(getattr(record, name))
        if got != (batch, ticks, *tail):
            raise SpecError(f"record.{name} has shape {got}; expected {(batch, ticks, *tail)}")
    return ticks


def check_geometry(geometry: SensorGeometry | None) -> SensorGeometry:
    """``geometry``, or the nominal model's when None; refused unless d > 0 and g > 0."""
    if geometry is None:
        return NOMINAL_GEOMETRY
    if not isinstance(geometry, SensorGeometry):
        raise SpecError(f"geometry = {geometry!r} is not a SensorGeometry")
    d = np.asarray(geometry.pair_distance, dtype=float)
    if d.shape != (2,) or not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise SpecError(
            f"geometry.pair_distance = {geometry.pair_distance!r}; two distances > 0 (m) "
            "are required (azimuth, elevation)"
        )
    if not np.isfinite(geometry.gravity) or geometry.gravity <= 0:
        raise SpecError(f"geometry.gravity = {geometry.gravity!r}; a value > 0 (m/s²) is required")
    return geometry
