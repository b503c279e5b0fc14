"""The paper's information-fusion Kalman filter (Guo & Hong, Sensors 2019), batch-first.

:class:`FusionKalmanFilter` runs the model of
:func:`~gimbal_sim.filters.kalman.model.fusion_model` for B gimbals at once
with the gains of a shared
:class:`~gimbal_sim.filters.kalman.schedule.GainSchedule`;
:class:`FusionLayout` reads its z from a Measurement and writes its x to an
Estimate.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gimbal_sim.filters.base import FilterBase, check_geometry
from gimbal_sim.filters.kalman.model import CANDIDATE_ROW, FusionModel, fusion_model
from gimbal_sim.filters.kalman.noise import noise_levels
from gimbal_sim.filters.kalman.schedule import SHARED_SCHEDULES, GainSchedule, ScheduleCache
from gimbal_sim.filters.kalman.spec import FusionKalmanSpec
from gimbal_sim.signals import (
    Estimate,
    Measurement,
    SensorGeometry,
    pair_angle_and_acceleration,
)

_ESTIMATE_FIELDS = ("rate", "angle", "gyro_drift", "angular_acceleration", "accel_drift")


class FusionLayout:
    """How the fusion model's z is read from a Measurement and x written to an Estimate.

    Shared by :class:`FusionKalmanFilter` and the default
    :class:`~gimbal_sim.filters.filterpy_adapter.FilterPyAdapter`.
    """

    def __init__(self, model: FusionModel, geometry: SensorGeometry) -> None:
        self.geometry = geometry
        cols = [CANDIDATE_ROW[row] for row in model.measurements]
        contiguous = cols == list(range(cols[0], cols[0] + len(cols)))
        self._z_cols = slice(cols[0], cols[-1] + 1) if contiguous else np.array(cols)
        # the estimate fields side by side, as x @ select + blank: a state one axis
        # lacks is NaN there (blank), every other column is exactly one state
        n = model.A.shape[0]
        self.fields = [
            name
            for name in _ESTIMATE_FIELDS
            if name == "rate" or any((a, name) in model.states for a in range(2))
        ]
        self._select = np.zeros((n, 2 * len(self.fields)))
        self._blank = np.zeros(2 * len(self.fields))
        for f, name in enumerate(self.fields):
            for a in range(2):
                if (a, name) in model.states:
                    self._select[model.states.index((a, name)), 2 * f + a] = 1.0
                else:
                    self._blank[2 * f + a] = np.nan

    def measurement_vector(self, measurement: Measurement) -> np.ndarray:
        """z (B, m), the rows of ``model.measurements``, from one tick's measurement."""
        angle, alpha = pair_angle_and_acceleration(measurement.accel_pairs, self.geometry)
        rates = measurement.axis_rates()
        return np.concatenate((angle, rates, alpha), axis=1)[:, self._z_cols]

    def estimate(self, x: np.ndarray, rejected: np.ndarray | None = None) -> Estimate:
        """The Estimate of states x (B, n)."""
        out = rowwise(x, self._select) + self._blank
        return Estimate(
            rejected=rejected,
            **{name: out[:, 2 * f : 2 * f + 2] for f, name in enumerate(self.fields)},
        )


def rowwise(x: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """x @ matrix for a batch of rows x (B, n), each row's result independent of B.

    A 2-D BLAS product (and einsum) picks its kernel by the shapes and
    strides, so one gimbal's row can differ in the last bit between B = 1
    and B = 256. A stacked product, (B, 1, n) @ (n, m), makes B separate
    vector-matrix products of one shape: every row runs the same kernel,
    whatever B, which is what lets a vector environment equal single ones
    (``gimbal_sim.testing.check_filter`` holds every filter to it).
    """
    return np.matmul(x[:, None, :], matrix)[:, 0]


def apply_gains(gains: np.ndarray, innovation: np.ndarray) -> np.ndarray:
    """K·ν per row: gains (B, n, m), innovation (B, m) → (B, n), as :func:`rowwise`.

    The gains are made contiguous first: a broadcast (stride-0) stack and a
    gathered one would otherwise take different matmul loops.
    """
    return np.matmul(np.ascontiguousarray(gains), innovation[:, :, None])[..., 0]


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
    Per tick, for all batch elements at once (x is (B, n)):

    .. math::

        x^- = A x,\\qquad x \\leftarrow x^- + K_{\\text{age}}\\,(z - C x^-),

    with z assembled from the gyro (IMU z for azimuth, y for elevation) and
    :func:`~gimbal_sim.signals.pair_angle_and_acceleration`, and K_age from the
    shared :class:`GainSchedule`. Once every element's age is past the freeze
    K_∞ is used without a look-up. Every path evaluates the same row-by-row
    products (:func:`rowwise`, :func:`apply_gains`), so a gimbal's
    estimate is bit for bit the same in a batch of 1 or of 256, whatever its
    neighbours' ages. A rejected element gets a zero innovation, x ← A·x.
    The estimate gives every state the model has; a state one axis lacks is
    NaN in that column, and a field no axis has is None. The model is built at
    the full reset (``dt`` and the pair distances enter Q and R), then checked
    (see :func:`fusion_model`); the schedule is shared by every filter of the same model and cache.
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
        return self._x.copy()

    @property
    def ages(self) -> np.ndarray:
        """Ticks since each element's reset (B,), the index into the gain schedule."""
        return self._age.copy()

    def _setup(self, batch, dt) -> None:
        self.model = model = fusion_model(
            self.spec, dt, self.geometry, self.gyro, self.accelerometer
        )
        self.schedule = self.schedules.get(model, self.spec.gain_tolerance)
        self.layout = FusionLayout(model, self.geometry)
        self._at, self._ct = model.A.T.copy(), model.C.T.copy()
        self._x = np.zeros((batch, model.A.shape[0]))
        self._age = np.zeros(batch, dtype=np.int64)
        self._frozen = False
        self._frozen_stack: tuple[np.ndarray | None, np.ndarray] = (None, np.zeros((0, 0, 0)))

    def _frozen_gains(self, batch: int) -> np.ndarray:
        """K∞ for every row, (B, n, m), contiguous as :func:`apply_gains` makes it: built
        once per schedule and batch, not every tick."""
        gain = self.schedule.frozen_gain
        source, stack = self._frozen_stack
        if source is not gain or len(stack) != batch:
            stack = np.ascontiguousarray(np.broadcast_to(gain, (batch, *gain.shape)))
            self._frozen_stack = (gain, stack)
        return stack

    def _reset_elements(self, indices: np.ndarray | None) -> None:
        rows = slice(None) if indices is None else indices
        self._x[rows] = self.model.x0
        self._age[rows] = 0
        self._frozen = self.schedule.frozen_age == 0

    def step(self, measurement: Measurement) -> Estimate:
        self._check(measurement)
        z = self.layout.measurement_vector(measurement)
        rejected = self._screen(z)
        x = rowwise(self._x, self._at)
        innovation = z - rowwise(x, self._ct)
        if rejected.any():
            innovation[rejected] = 0.0  # predict only
        batch = len(x)
        schedule = self.schedule
        if self._frozen:
            gains = self._frozen_gains(batch)
        else:
            youngest, oldest = int(self._age.min()), int(self._age.max())
            schedule.ensure(oldest)
            if youngest == oldest:  # e.g. a batch reset together: one gain for all
                gain = schedule.gain(oldest)
                gains = np.broadcast_to(gain, (batch, *gain.shape))
            else:
                gains = schedule.gains(self._age)
                if schedule.frozen_age is not None:  # K∞ itself, as a frozen filter uses
                    gains[self._age >= schedule.frozen_age] = schedule.frozen_gain
            if schedule.frozen_age is not None and youngest + 1 >= schedule.frozen_age:
                self._frozen = True
        # one formula on every path, so that a gimbal's estimate does not depend
        # on the batch it is in nor on its neighbours' ages
        x += apply_gains(gains, innovation)
        self._age += 1
        self._x = x
        return self.layout.estimate(x, rejected)
