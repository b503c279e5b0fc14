"""The shipped stages' arrays and constants as the fused kernels take them, for the stages
whose modules do not yet give their own ``kernel_state()`` (:mod:`gimbal_sim.kernels`):
the sensor models and noise streams, the fusion Kalman filter, the rate controller
and the sine-sum profiles.

Everything the fast path reads or writes of those stages' private state is here,
in one place, until each stage's module owns its kernel and its state tuple: the
NamedTuples below are that state's shape (live arrays, updated in place by the
kernels of :mod:`gimbal_sim.fused.composed`), and the functions after them the
bookkeeping the general path's ``step`` does around its arithmetic (a noise
block drawn, a stream's sample taken, a filter's gain frozen).
"""

from __future__ import annotations

import math
import operator
from typing import NamedTuple

import numpy as np
from scipy.signal import lfilter_zi

from gimbal_sim.control.rate import RateController
from gimbal_sim.filters.kalman.filter import FusionKalmanFilter
from gimbal_sim.filters.kalman.model import CANDIDATE_ROW
from gimbal_sim.profiles.base import Profile
from gimbal_sim.profiles.periodic import _FixedSines
from gimbal_sim.profiles.random_vibration import _RandomVibration
from gimbal_sim.sensors.models import _InertialSensorModel
from gimbal_sim.sensors.noise import NoiseStream
from gimbal_sim.sensors.suite import SensorSuite

SINE_COMPONENTS = (_FixedSines, _RandomVibration)
"""Profile components that are sums of sines (``sine_sum``): the ones the kernels evaluate."""

ProfileArrays = tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]
"""A profile as the kernels take it: per component, its sine weights, ωₖ (rad/s) and
profile channel indices."""


def other_component(profile: Profile) -> str | None:
    """The class name of ``profile``'s first component that is not a sine sum (None if all
    are: :data:`SINE_COMPONENTS`)."""
    for component, _ in profile._components:
        if type(component) not in SINE_COMPONENTS:
            return type(component).__name__
    return None


def sine_profile_arrays(profile: Profile) -> ProfileArrays:
    """Each component's sine weights, ωₖ (rad/s) and profile channel indices.

    The weights are the components' own arrays (a partial reset writes into
    them in place); a full reset of a random vibration replaces them, which
    :class:`LiveProfileArrays` watches for.
    """
    if not profile._components:
        return zero_profile_arrays(len(profile.channels))
    return tuple(
        (
            component._weights,
            component._omega if isinstance(component, _FixedSines) else component.omega,
            np.arange(len(profile.channels))[index],
        )
        for component, index in profile._components
    )


class LiveProfileArrays:
    """:func:`sine_profile_arrays` of a profile, rebuilt only when a component's weights
    were replaced (fixed sines never replace theirs, so a Sway tick checks nothing)."""

    def __init__(self, profile: Profile) -> None:
        self.profile = profile
        self._random = [c for c, _ in profile._components if isinstance(c, _RandomVibration)]
        self._seen: list[np.ndarray] = []
        self.arrays: tuple | None = None

    def _refresh(self) -> None:
        self.arrays = sine_profile_arrays(self.profile)
        self._seen = [c._weights for c in self._random]

    def get(self) -> ProfileArrays:
        if self.arrays is None or (
            self._random
            and any(c._weights is not w for c, w in zip(self._random, self._seen, strict=True))
        ):
            self._refresh()
        return self.arrays


def zero_profile_arrays(width: int) -> ProfileArrays:
    """A one-tone sine sum with zero weights on ``width`` channels: exactly 0.0 everywhere,
    what the loop commands without a command profile, and what a profile without
    components gives (numba cannot iterate over an empty tuple)."""
    return ((np.zeros((1, 2, 3 * width)), np.zeros(1), np.arange(width)),)


class SensorArrays(NamedTuple):
    """One 3-axis sensor model's state and constants (``_sensor_row`` of
    :mod:`gimbal_sim.fused.composed`); rows are gimbals (gyro) or pair members (4 per
    gimbal, accelerometers)."""

    matrix: np.ndarray
    g_sensitivity: np.ndarray
    offset: np.ndarray
    bias: np.ndarray
    turn_on_bias: np.ndarray
    ramp: float
    tick: np.ndarray
    ramp_sign: np.ndarray
    b: np.ndarray
    a: np.ndarray
    zi: np.ndarray
    fresh: np.ndarray
    zi_unit: np.ndarray
    limits: np.ndarray
    noise: np.ndarray
    """The noise stream's buffer (rows, samples, 3), or zeros (rows, 1, 3) without one."""
    position: int
    """This tick's sample in ``noise``."""


class SuiteArrays(NamedTuple):
    """Where a :class:`SensorSuite` reads the truth rows, and its encoder resolution."""

    gyro_columns: np.ndarray
    """(2,) the first columns of the IMU rate and specific force."""
    pair_start: int
    encoder_start: int
    encoder_resolution: float


class KalmanArrays(NamedTuple):
    """A :class:`FusionKalmanFilter`'s state (``x``, ``age``) and constants."""

    geometry: np.ndarray
    z_columns: np.ndarray
    x: np.ndarray
    age: np.ndarray
    at: np.ndarray
    ct: np.ndarray
    knot_ages: np.ndarray
    knots: np.ndarray
    knot_count: int
    frozen: bool
    frozen_age: int
    frozen_gain: np.ndarray
    select: np.ndarray
    blank: np.ndarray


class RateArrays(NamedTuple):
    """A :class:`RateController`'s gains (2-D: one row, or one per gimbal) and state."""

    kp: np.ndarray
    ki: np.ndarray
    kt: np.ndarray
    decay: np.ndarray
    derivative_gain: np.ndarray
    limit: np.ndarray
    anti_windup: int
    derivative_on_error: bool
    secant_limit: float
    dt: float
    integral: np.ndarray
    derivative: np.ndarray
    previous: np.ndarray


ANTI_WINDUP_CODES = {"back_calculation": 0, "conditional": 1, "none": 2}
"""The rate controller's anti-windup modes as ``_rate_row`` branches on them."""


def _sensor_fields(model: _InertialSensorModel, g_sensitivity, offset) -> tuple:
    """The :class:`SensorArrays` fields of a model but its noise (fixed until one of
    :func:`_sensor_live` is replaced)."""
    spec = model.spec
    full_scale, lsb = spec.range, spec.lsb
    code = math.floor(full_scale / lsb) if 0 < full_scale < math.inf and lsb > 0 else math.inf
    b, a = model._filter if model._filter is not None else (np.empty(0), np.empty(0))
    return (
        np.empty((0, 0)) if model._matrix is None else model._matrix,
        np.empty((0, 0)) if g_sensitivity is None else g_sensitivity,
        np.empty((0, 3)) if offset is None else offset,
        model._bias,
        model.turn_on_bias,
        model._ramp / model.fs if model._ramp > 0 else 0.0,
        model.tick,
        model.ramp_sign,
        b,
        a,
        model._zi,
        model._fresh,
        lfilter_zi(b, a) if b.size else np.empty(0),
        np.array([full_scale, lsb, code], dtype=float),
    )


def _sensor_live(model: _InertialSensorModel) -> tuple:
    """The arrays of a model that a full reset (or a general-path step) may replace."""
    return (model._zi, model.tick, model._fresh, model.turn_on_bias, model.ramp_sign)


class Reused:
    """The last value built from some arrays, built again only when one of them was
    replaced (compared by identity: the arrays are live, changed in place)."""

    def __init__(self, build) -> None:
        self._build = build
        self._key: tuple = ()
        self._value = None

    def get(self, *arrays):
        """``build(*arrays)``, or the last one if the same arrays built it."""
        key = self._key
        # map(is_): the per-tick check in C, not a Python generator
        if len(key) != len(arrays) or not all(map(operator.is_, arrays, key)):
            self._key, self._value = arrays, self._build(*arrays)
        return self._value


class SuiteBridge:
    """A :class:`SensorSuite`'s arrays for the kernels, its constants refreshed when a full
    reset replaced its models' filter states, and the suite's per-tick bookkeeping."""

    def __init__(self, suite: SensorSuite, columns: dict) -> None:
        self.suite = suite
        self.layout = SuiteArrays(
            np.array([columns["imu_gyro"].start, columns["imu_accelerometer"].start]),
            columns["pairs"].start,
            columns["joint_angle"].start,
            float(suite.spec.encoder_resolution),
        )
        self._gyro = Reused(lambda *_: _sensor_fields(suite.gyro, suite.gyro._g_matrix, None))
        self._accel = Reused(
            lambda *_: _sensor_fields(suite.accelerometers, None, suite._pair_offset)
        )

    def draw(self) -> None:
        """Draw the next noise block of a stream whose sample of this tick is not ready,
        as its ``take`` would, in the general path's order: the gyro's, then the
        accelerometers'."""
        for stream in self._streams():
            if stream._position >= stream._ready:
                stream._refill(stream._position + 1)

    def arrays(self) -> tuple[SensorArrays, SensorArrays]:
        """The gyro's and the accelerometers' :class:`SensorArrays` for this tick."""
        gyro, accel = self.suite.gyro, self.suite.accelerometers
        return (
            SensorArrays(*self._gyro.get(*_sensor_live(gyro)), *self._noise(gyro)),
            SensorArrays(*self._accel.get(*_sensor_live(accel)), *self._noise(accel)),
        )

    @staticmethod
    def _noise(model: _InertialSensorModel) -> tuple[np.ndarray, int]:
        """A model's noise buffer and this tick's sample in it (zeros without a stream)."""
        stream = model._rate_noise
        if stream is None:
            return np.zeros((len(model.tick), 1, 3)), 0
        return stream._buffer, stream._position

    def ticked(self) -> None:
        """The suite's bookkeeping after the kernels ran its models: no row is fresh, each
        stream's sample of this tick is taken."""
        self.suite.gyro._any_fresh = self.suite.accelerometers._any_fresh = False
        for stream in self._streams():
            stream._position += 1

    def _streams(self) -> list[NoiseStream]:
        models = (self.suite.gyro, self.suite.accelerometers)
        return [m._rate_noise for m in models if m._rate_noise is not None]


def kalman_ages(filt: FusionKalmanFilter) -> np.ndarray:
    """Each gimbal's count of filter updates since its reset, (B,) int64 (live)."""
    return filt._age


def _kalman_constants(layout, model) -> tuple[np.ndarray, np.ndarray]:
    """The pair geometry (d_az, d_el, g) and the measurement vector's candidate columns."""
    return (
        np.array([*layout.geometry.pair_distance, layout.geometry.gravity]),
        np.array([CANDIDATE_ROW[row] for row in model.measurements], dtype=np.int64),
    )


_KALMAN_CONSTANTS = Reused(_kalman_constants)


def kalman_arrays(filt: FusionKalmanFilter, oldest: int, frozen_gain: np.ndarray) -> KalmanArrays:
    """A Kalman filter's :class:`KalmanArrays` for a tick whose oldest gimbal has
    ``oldest`` updates (its gain schedule built that far first); ``frozen_gain`` K∞
    C-ordered, or (0, 0)."""
    schedule = filt.schedule
    if not filt._frozen and schedule.built_through < oldest:
        schedule.ensure(oldest)
    layout = filt.layout
    return KalmanArrays(
        *_KALMAN_CONSTANTS.get(layout, filt.model),
        filt._x,
        filt._age,
        filt._at,
        filt._ct,
        schedule._ages,
        schedule._knots,
        schedule._count,
        filt._frozen,
        -1 if schedule.frozen_age is None else schedule.frozen_age,
        frozen_gain,
        layout._select,
        layout._blank,
    )


def kalman_ticked(filt: FusionKalmanFilter, youngest: int) -> None:
    """The filter's bookkeeping after a kernel update whose youngest gimbal had
    ``youngest`` updates: frozen from then on once every gimbal reached K∞'s age."""
    frozen_age = filt.schedule.frozen_age
    if not filt._frozen and frozen_age is not None and youngest + 1 >= frozen_age:
        filt._frozen = True


_GAINS_2D = Reused(lambda *gains: tuple(np.atleast_2d(g) for g in gains))


def rate_arrays(controller: RateController) -> RateArrays:
    """A rate controller's :class:`RateArrays` (its state arrays live)."""
    spec = controller.spec
    kp, ki, kt, gain = _GAINS_2D.get(
        controller._kp, controller._ki, controller._kt, controller._derivative_gain
    )
    return RateArrays(
        kp,
        ki,
        kt,
        controller._decay,
        gain,
        controller._limit,
        ANTI_WINDUP_CODES[spec.anti_windup],
        spec.derivative_on == "error",
        spec.secant_elevation_limit if spec.secant_compensation else 0.0,
        controller._dt,
        controller._integral,
        controller._derivative,
        controller._previous,
    )
