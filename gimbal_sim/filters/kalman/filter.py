"""The paper's information-fusion Kalman filter (Guo & Hong, Sensors 2019), batch-first.

:class:`FusionKalmanFilter` runs the model of
:func:`~gimbal_sim.filters.kalman.model.fusion_model` for B gimbals at once
with the gains of a shared
:class:`~gimbal_sim.filters.kalman.schedule.GainSchedule`;
:class:`FusionLayout` reads its z from a Measurement and writes its x to an
Estimate.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from gimbal_sim.filters.base import (
    FilterBase,
    axis_rate,
    check_geometry,
    geometry_array,
    pair_acceleration,
    pair_angle,
    register_row_kernels,
)
from gimbal_sim.filters.kalman.model import CANDIDATE_ROW, FusionModel, fusion_model
from gimbal_sim.filters.kalman.noise import noise_levels
from gimbal_sim.filters.kalman.schedule import (
    SHARED_SCHEDULES,
    GainSchedule,
    GainTable,
    ScheduleCache,
    gain_entry,
    gain_knot,
)
from gimbal_sim.filters.kalman.spec import FusionKalmanSpec
from gimbal_sim.kernels import HAND_OVER, NONFINITE_MEASUREMENT, OK, kernel
from gimbal_sim.signals import Estimate, Measurement, SensorGeometry

_ESTIMATE_FIELDS = ("rate", "angle", "gyro_drift", "angular_acceleration", "accel_drift")


@kernel(inline=True)
def measurement_row(z_columns, geometry, gyro, pairs, row, z, offset):
    """z[row, offset + j] = candidate row ``z_columns[j]`` of [θ_acc, ω_gyro, α_acc]
    (each az, el; :data:`~gimbal_sim.filters.kalman.model.CANDIDATE_ROW`) of gimbal
    ``row``; True when all are finite."""
    finite = True
    for j in range(z_columns.size):
        kind, axis = z_columns[j] // 2, z_columns[j] % 2
        if kind == 0:
            value = pair_angle(pairs, row, geometry, axis)
        elif kind == 1:
            value = axis_rate(gyro, row, axis)
        else:
            value = pair_acceleration(pairs, row, geometry, axis)
        z[row, offset + j] = value
        finite &= math.isfinite(value)
    return finite


@kernel(inline=True)
def estimate_row(select, blank, x, row, out):
    """The estimate columns out[row] = x[row]·S + blank of gimbal ``row``."""
    for c in range(blank.size):
        total = 0.0
        for k in range(x.shape[1]):
            total += x[row, k] * select[k, c]
        out[row, c] = total + blank[c]


@kernel(allocates=False)
def measurement_rows(z_columns, geometry, gyro, pairs, z):
    """:func:`measurement_row` of every gimbal: gyro (B, 3), pairs (B, 2, 2) → z (B, m)."""
    for i in range(gyro.shape[0]):
        measurement_row(z_columns, geometry, gyro, pairs, i, z, 0)


@kernel(allocates=False)
def estimate_rows(select, blank, x, out):
    """:func:`estimate_row` of every gimbal: x (B, n) → out (B, 2F)."""
    for i in range(x.shape[0]):
        estimate_row(select, blank, x, i, out)


class FusionLayout:
    """How the fusion model's z is read from a Measurement and x written to an Estimate.

    Shared by :class:`FusionKalmanFilter` (through its kernels) and the default
    :class:`~gimbal_sim.filters.filterpy_adapter.FilterPyAdapter`.

    Attributes
    ----------
    z_columns : ndarray of int64, shape (m,)
        The candidate row of each measurement (:func:`measurement_row`).
    geometry_array : ndarray, shape (3,)
        (d_az, d_el, g) (:func:`~gimbal_sim.filters.base.geometry_array`).
    fields : list of str
        The Estimate fields, two columns each of x·select + blank.
    select, blank : ndarray, shapes (n, 2F), (2F,)
        A state one axis lacks is NaN there (blank), every other column is
        exactly one state.
    """

    def __init__(self, model: FusionModel, geometry: SensorGeometry) -> None:
        self.geometry = geometry
        self.geometry_array = geometry_array(geometry)
        self.z_columns = np.array([CANDIDATE_ROW[row] for row in model.measurements])
        n = model.A.shape[0]
        self.fields = [
            name
            for name in _ESTIMATE_FIELDS
            if name == "rate" or any((a, name) in model.states for a in range(2))
        ]
        self.select = np.zeros((n, 2 * len(self.fields)))
        self.blank = np.zeros(2 * len(self.fields))
        for f, name in enumerate(self.fields):
            for a in range(2):
                if (a, name) in model.states:
                    self.select[model.states.index((a, name)), 2 * f + a] = 1.0
                else:
                    self.blank[2 * f + a] = np.nan

    def measurement_vector(self, measurement: Measurement) -> np.ndarray:
        """z (B, m), the rows of ``model.measurements``, from one tick's measurement."""
        gyro = np.ascontiguousarray(measurement.gyro, dtype=float)
        z = np.empty((gyro.shape[0], self.z_columns.size))
        pairs = np.ascontiguousarray(measurement.accel_pairs, dtype=float)
        measurement_rows(self.z_columns, self.geometry_array, gyro, pairs, z)
        return z

    def estimate(self, x: np.ndarray, rejected: np.ndarray | None = None) -> Estimate:
        """The Estimate of states x (B, n)."""
        out = np.empty((x.shape[0], self.blank.size))
        estimate_rows(self.select, self.blank, np.ascontiguousarray(x, dtype=float), out)
        return Estimate(
            rejected=rejected,
            **{name: out[:, 2 * f : 2 * f + 2] for f, name in enumerate(self.fields)},
        )


class FusionKalmanState(NamedTuple):
    """:class:`FusionKalmanFilter`'s live arrays (:mod:`gimbal_sim.filters.base`)."""

    skip: bool
    z_columns: np.ndarray
    geometry: np.ndarray
    at: np.ndarray
    """(n, n) Aᵀ."""
    ct: np.ndarray
    """(n, m) Cᵀ."""
    select: np.ndarray
    blank: np.ndarray
    gains: GainTable
    """The shared schedule's table (replaced when the schedule grows)."""
    x: np.ndarray
    """(B, n) the state estimates, ordered as ``model.states``."""
    age: np.ndarray
    """(B,) int64 ticks since each gimbal's reset."""
    work: np.ndarray
    """(B, n + 2m) the row's prior x⁻, z and innovation ν."""


@kernel(inline=True)
def fusion_measure(state, row, gyro, pairs):
    """z of gimbal ``row`` (:func:`measurement_row`) into its ``work`` columns n … n+m."""
    n = state.x.shape[1]
    return measurement_row(state.z_columns, state.geometry, gyro, pairs, row, state.work, n)


@kernel(inline=True)
def fusion_step(state, row, gyro, pairs, estimate, rejected):
    """x⁻ = A x, ν = z − C x⁻ (0 for a rejected z), x ← x⁻ + K_age ν, age + 1; the
    estimate x·S + blank. :data:`~gimbal_sim.kernels.HAND_OVER`, changing nothing,
    where the gain of the row's age is not built yet (extend the schedule first)."""
    age = state.age[row]
    if age > state.gains.built_through:
        return HAND_OVER
    accepted = fusion_measure(state, row, gyro, pairs)
    if not accepted and not state.skip:
        return NONFINITE_MEASUREMENT
    # work[row] holds the prior x⁻ (0 … n), z (n … n+m) and the innovation ν (n+m …);
    # no local names for the state's arrays: each would be reference-counted per row
    n, m = state.x.shape[1], state.z_columns.size
    for j in range(n):
        total = 0.0
        for k in range(n):
            total += state.x[row, k] * state.at[k, j]
        state.work[row, j] = total
    for j in range(m):
        total = 0.0
        for k in range(n):
            total += state.work[row, k] * state.ct[k, j]
        state.work[row, n + m + j] = state.work[row, n + j] - total if accepted else 0.0
    knot = gain_knot(state.gains, age)
    for j in range(n):
        total = 0.0
        for k in range(m):
            total += gain_entry(state.gains, knot, age, j, k) * state.work[row, n + m + k]
        state.x[row, j] = state.work[row, j] + total
    state.age[row] = age + 1
    estimate_row(state.select, state.blank, state.x, row, estimate)
    rejected[row] = not accepted
    return OK


register_row_kernels(FusionKalmanState, fusion_measure, fusion_step)


class FusionKalmanFilter(FilterBase):
    """The paper's information-fusion Kalman filter on both axes, for B gimbals at once.

    Parameters
    ----------
    spec : FusionKalmanSpec, optional
    gyro, accelerometer : sensor specs, optional
        Anything with the attributes of :class:`gimbal_sim.sensors.GyroSpec`
        (``quantization``, ``angle_random_walk``, ``bias_instability``,
        ``rate_random_walk``, ``bias``, ``output_rate``; optionally ``lsb``,
        ``turn_on_bias``, ``bias_instability_band``) and of
        ``AccelerometerSpec`` (``velocity_random_walk``,
        ``acceleration_random_walk`` instead of the gyro's white and walk
        terms). Needed for every noise value the spec leaves None.
    geometry : SensorGeometry, optional
        The pair distances and gravity the filter assumes in θ_acc, α_acc and
        in Q and R: configuration, not truth (the nominal model's,
        :data:`~gimbal_sim.signals.NOMINAL_GEOMETRY`, by default).
    schedules : ScheduleCache, optional
        Where the filter gets the gain schedule of its model at each full
        reset; :data:`~gimbal_sim.filters.kalman.schedule.SHARED_SCHEDULES`
        by default, so that filters of one model share one schedule. Give a
        cache of your own to keep a filter's schedule apart (e.g. to time
        building it).

    Attributes
    ----------
    model : FusionModel or None
        The model built at the last full reset (None before the first).
    schedule : GainSchedule or None
        Its gain schedule, from ``schedules``.

    Notes
    -----
    Per tick and gimbal (:func:`fusion_step`; x is (n,)):

    .. math::

        x^- = A x,\\qquad x \\leftarrow x^- + K_{\\text{age}}\\,(z - C x^-),

    with z assembled from the gyro (IMU z for azimuth, y for elevation) and
    the pairs (:func:`measurement_row`), and K_age the shared
    :class:`GainSchedule`'s (K∞ from its freeze on). Each gimbal's row is
    computed alone, so its estimate is bit for bit the same in a batch of 1
    or of 256, whatever its neighbours' ages. A rejected element gets a zero
    innovation, x ← A·x. The estimate gives every state the model has; a
    state one axis lacks is NaN in that column, and a field no axis has is
    None. The model is built at the full reset (``dt`` and the pair
    distances enter Q and R), then checked (see :func:`fusion_model`); the
    schedule is shared by every filter of the same model and cache.

    Row kernels ``fusion_measure(state, row, gyro, pairs) -> bool`` and
    ``fusion_step(state, row, gyro, pairs, estimate, rejected) -> status`` on
    :class:`FusionKalmanState` (:mod:`gimbal_sim.filters.base`);
    ``fusion_step`` hands over where the schedule is not built to the row's
    age: :meth:`extend_schedule` first (a caller stepping many ticks in
    compiled code extends it to the last age it will reach).
    """

    def __init__(
        self,
        spec: FusionKalmanSpec | None = None,
        gyro: Any = None,
        accelerometer: Any = None,
        geometry: SensorGeometry | None = None,
        schedules: ScheduleCache | None = None,
    ) -> None:
        self.spec = spec or FusionKalmanSpec()
        super().__init__(self.spec.on_nonfinite)
        self.gyro, self.accelerometer = gyro, accelerometer
        self.geometry = check_geometry(geometry)
        self.schedules = SHARED_SCHEDULES if schedules is None else schedules
        # fail now, not at reset, on a missing sensor spec or attribute: a trial
        # derivation with a placeholder dt (the real one comes at reset)
        noise_levels(self.spec, 1e-3, self.geometry, gyro, accelerometer)
        self.model: FusionModel | None = None
        self.schedule: GainSchedule | None = None

    @property
    def state(self) -> np.ndarray:
        """Current state estimates (B, n), ordered as ``model.states``."""
        return self._state.x.copy()

    @property
    def ages(self) -> np.ndarray:
        """Ticks since each element's reset (B,), the index into the gain schedule."""
        return self._state.age.copy()

    def _setup(self, batch, dt) -> None:
        self.model = model = fusion_model(
            self.spec, dt, self.geometry, self.gyro, self.accelerometer
        )
        self.schedule = self.schedules.get(model, self.spec.gain_tolerance)
        self.layout = layout = FusionLayout(model, self.geometry)
        self.fields = tuple(layout.fields)
        n, m = model.A.shape[0], model.C.shape[0]
        self._state = FusionKalmanState(
            skip=self.spec.on_nonfinite == "skip",
            z_columns=layout.z_columns,
            geometry=layout.geometry_array,
            at=model.A.T.copy(),
            ct=model.C.T.copy(),
            select=layout.select,
            blank=layout.blank,
            gains=self.schedule.table(),
            x=np.zeros((batch, n)),
            age=np.zeros(batch, dtype=np.int64),
            work=np.zeros((batch, n + 2 * m)),
        )

    def _reset_elements(self, indices: np.ndarray | None) -> None:
        rows = slice(None) if indices is None else indices
        self._state.x[rows] = self.model.x0
        self._state.age[rows] = 0

    def extend_schedule(self, age: int) -> FusionKalmanState:
        """Build the gain schedule through ``age`` and return the kernel state, whose
        gain table is then current."""
        self.schedule.ensure(age)
        table = self.schedule.table()
        if table is not self._state.gains:
            self._state = self._state._replace(gains=table)
        return self._state

    def _prepare(self) -> None:
        self.extend_schedule(int(self._state.age.max()))

    def kernel_state(self) -> FusionKalmanState:
        return self._state
