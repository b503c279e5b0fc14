"""Sensor specs: the error terms of a MEMS gyroscope and accelerometer, in SI units.

Every term defaults to 0, meaning absent, so ``GyroSpec()`` is an ideal gyro.
The five IEEE Std 952 Allan terms of a rate signal are

.. math::

    \\sigma^2(\\tau) = \\frac{3Q^2}{\\tau^2} + \\frac{N^2}{\\tau}
        + \\frac{2\\ln 2}{\\pi}B^2 + \\frac{K^2\\tau}{3} + \\frac{R^2\\tau^2}{2},

with Q the angle (velocity) quantization, N the angle (velocity) random walk,
B the bias instability (its flat floor is 0.664·B over ``bias_instability_band``),
K the rate (acceleration) random walk and R the rate (acceleration) ramp.

TOML files give the values in datasheet units, the unit in the key name
(``arw_deg_per_sqrt_h``, ``noise_density_ug_per_sqrt_hz``, ...); see
:data:`DATASHEET_KEYS`. A noise density ``n`` (amplitude of the one-sided power
spectral density) is the random walk ``N = n/√2``: with a one-sided PSD S₁ a
white rate of per-sample variance σ² at rate f has S₁ = 2σ²/f and σ²(τ) =
σ²/(fτ) = S₁/(2τ). The ADIS16470 data sheet, which gives both, agrees
(0.008 °/s/√Hz → 0.34 °/√h).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gimbal_sim.validation import (
    SpecError,
    require_finite,
    require_nonnegative,
    require_positive,
    spec_from_mapping,
)

SQRT2 = math.sqrt(2.0)

ALLAN_TERMS = ("Q", "N", "B", "K", "R")
"""IEEE Std 952 symbols of the five Allan terms, in the order used everywhere."""

PRESET_PACKAGE = "gimbal_sim.sensors.presets"


def float_array_or_none(value: Any) -> np.ndarray | None:
    """``value`` as a float array, or None when it is not numeric (a string, a table, ...)."""
    if isinstance(value, str | Mapping):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None


def _vector_or_scalar(key: str, value: Any, *, nonnegative: bool = False) -> float | tuple:
    """A finite scalar, or a 3-vector returned as a tuple (TOML arrays arrive as lists)."""
    arr = float_array_or_none(value)
    if arr is None or arr.shape not in ((), (3,)):
        raise SpecError(f"{key} = {value!r} must be a number or a list of 3 numbers (x, y, z)")
    (require_nonnegative if nonnegative else require_finite)(key, value)
    return float(arr) if arr.ndim == 0 else tuple(float(v) for v in arr)


def _matrix_like(key: str, value: Any, *, vector_meaning: str) -> float | tuple:
    """A scalar, a 3-vector or a 3×3 matrix (stored as nested tuples)."""
    arr = float_array_or_none(value)
    if arr is None or arr.shape not in ((), (3,), (3, 3)):
        raise SpecError(
            f"{key} = {value!r} must be a number, a list of 3 numbers ({vector_meaning}) "
            "or a 3×3 matrix"
        )
    require_finite(key, arr)
    if arr.ndim == 0:
        return float(arr)
    if arr.ndim == 1:
        return tuple(float(v) for v in arr)
    return tuple(tuple(float(v) for v in row) for row in arr)


def _optional_limit(key: str, value: Any) -> float:
    """A limit where 0 and +inf both mean "none"; negative and NaN are refused."""
    out = float(value) if not isinstance(value, str) else math.nan
    if math.isnan(out) or out < 0:
        raise SpecError(f"{key} = {value!r} must be ≥ 0 (0 or inf = none)")
    return out


def _limit_active(value: float) -> bool:
    return 0.0 < value < math.inf


def per_axis_amplitude(key: str, value: Any) -> float | tuple:
    """A term's size: ≥ 0, one number for every axis or [x, y, z]."""
    return _vector_or_scalar(key, value, nonnegative=True)


@dataclass(frozen=True)
class GaussMarkovTerm:
    """A first-order Gauss–Markov rate noise: autocovariance σ²·exp(−|t|/T).

    Attributes
    ----------
    sigma : float or 3 floats
        Stationary standard deviation σ (rad/s for a gyro, m/s² for an
        accelerometer), one for every axis or per axis.
    correlation_time : float
        T, s (> 0).

    Its Allan variance is σ²(T/τ)²(2τ/T − 3 + 4e^(−τ/T) − e^(−2τ/T)): a bump
    that peaks near τ ≈ 1.9·T at 0.62·σ (deviation), falling as √(2T/τ)·σ beyond.
    """

    sigma: float | tuple[float, float, float]
    correlation_time: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", per_axis_amplitude("gauss_markov sigma", self.sigma))
        require_positive("gauss_markov correlation_time", self.correlation_time)
        object.__setattr__(self, "correlation_time", float(self.correlation_time))


@dataclass(frozen=True)
class SinusoidTerm:
    """A sinusoidal rate error Ω₀·sin(2πf₀t + φ), φ uniform on [0, 2π) at each reset.

    Attributes
    ----------
    amplitude : float or 3 floats
        Ω₀ (rad/s for a gyro, m/s² for an accelerometer), one for every axis or per axis.
    frequency : float
        f₀, Hz (> 0; below the input Nyquist frequency, checked by the model).

    Its Allan variance is Ω₀² sin⁴(πf₀τ)/(πf₀τ)².
    """

    amplitude: float | tuple[float, float, float]
    frequency: float

    def __post_init__(self) -> None:
        amplitude = per_axis_amplitude("sinusoid amplitude", self.amplitude)
        object.__setattr__(self, "amplitude", amplitude)
        require_positive("sinusoid frequency", self.frequency)
        object.__setattr__(self, "frequency", float(self.frequency))


def _term_list(key: str, value: Any, cls: type) -> tuple:
    """A tuple of ``cls`` terms from terms, mappings of their fields or (size, time) pairs."""
    if isinstance(value, str | Mapping) or not isinstance(value, list | tuple):
        raise SpecError(f"{key} = {value!r} must be a list of {cls.__name__} terms")
    out = []
    names = [f.name for f in dataclasses.fields(cls)]
    for index, item in enumerate(value):
        where = f"{key}[{index}]"
        try:
            if isinstance(item, cls):
                out.append(item)
            elif isinstance(item, Mapping):
                out.append(spec_from_mapping(cls, item))
            elif isinstance(item, list | tuple) and len(item) == 2:
                out.append(cls(*item))
            else:
                raise SpecError(
                    f"{item!r} must be a {cls.__name__}, a table of {', '.join(names)} "
                    "or a pair of them"
                )
        except SpecError as err:
            raise SpecError(f"{where}: {err}") from None
    return tuple(out)


@dataclass(frozen=True)
class InertialSensorSpec:
    """Fields and checks shared by :class:`GyroSpec` and :class:`AccelerometerSpec`.

    A subclass names its own N, K and R fields in the class attributes
    ``white_noise_field``, ``random_walk_field`` and ``ramp_field`` (for a gyro
    ``angle_random_walk``, ``rate_random_walk``, ``rate_ramp``), which
    :attr:`allan_coefficients` and the datasheet conversion read.
    """

    quantization: float = 0.0
    bias_instability: float = 0.0
    bias_instability_band: tuple[float, float] = (0.0, 0.0)
    bias: float | tuple[float, float, float] = 0.0
    turn_on_bias: float | tuple[float, float, float] = 0.0
    scale_factor_error: float | tuple[float, float, float] = 0.0
    misalignment: float | tuple = 0.0
    range: float = 0.0
    lsb: float = 0.0
    bandwidth: float = 0.0
    output_rate: float = 0.0
    delay: float = 0.0
    gauss_markov: tuple[GaussMarkovTerm, ...] = ()
    sinusoids: tuple[SinusoidTerm, ...] = ()

    white_noise_field = ""
    random_walk_field = ""
    ramp_field = ""

    def __post_init__(self) -> None:
        terms = (
            "quantization",
            self.white_noise_field,
            "bias_instability",
            self.random_walk_field,
        )
        for name in (*terms, self.ramp_field, "delay"):
            require_nonnegative(name, getattr(self, name))
        set_ = object.__setattr__
        band = self.bias_instability_band
        arr = float_array_or_none(band)
        if arr is None or arr.shape != (2,):
            raise SpecError(
                f"bias_instability_band = {band!r} must be [tau_min, tau_max] in seconds"
            )
        require_nonnegative("bias_instability_band", arr)
        set_(self, "bias_instability_band", (float(arr[0]), float(arr[1])))
        if self.bias_instability > 0 and not 0 < arr[0] < arr[1]:
            raise SpecError(
                f"bias_instability_band = {list(band)} is empty; with bias_instability > 0 "
                "give the τ band (s) of the flat Allan floor, 0 < tau_min < tau_max, "
                "e.g. [1, 1000]"
            )
        set_(self, "bias", _vector_or_scalar("bias", self.bias))
        turn_on = _vector_or_scalar("turn_on_bias", self.turn_on_bias, nonnegative=True)
        set_(self, "turn_on_bias", turn_on)
        sfe = _vector_or_scalar("scale_factor_error", self.scale_factor_error)
        if np.any(np.asarray(sfe) <= -1.0):
            raise SpecError(f"scale_factor_error = {sfe!r} must be > -1 (a gain 1 + error > 0)")
        set_(self, "scale_factor_error", sfe)
        mis = _matrix_like(
            "misalignment", self.misalignment, vector_meaning="small rotation angles, rad"
        )
        mis_arr = np.asarray(mis)
        if mis_arr.ndim == 0 and mis_arr != 0:
            raise SpecError(
                f"misalignment = {mis!r}: a nonzero scalar has no meaning; give a rotation "
                "vector [rx, ry, rz] (rad) or a 3×3 cross-axis matrix with zero diagonal"
            )
        if mis_arr.ndim == 2 and np.any(np.diag(mis_arr) != 0):
            raise SpecError(
                f"misalignment = {mis!r}: the diagonal must be 0 (gain errors belong in "
                "scale_factor_error)"
            )
        if np.any(np.abs(mis_arr) > 0.1):
            raise SpecError(
                f"misalignment = {mis!r} is outside the small-angle model's range [-0.1, 0.1] rad"
            )
        set_(self, "misalignment", mis)
        for name in ("range", "lsb", "bandwidth", "output_rate"):
            set_(self, name, _optional_limit(name, getattr(self, name)))
        if _limit_active(self.range) and _limit_active(self.lsb) and self.lsb >= self.range:
            raise SpecError(f"lsb = {self.lsb!r} must be smaller than range = {self.range!r}")
        set_(self, "gauss_markov", _term_list("gauss_markov", self.gauss_markov, GaussMarkovTerm))
        set_(self, "sinusoids", _term_list("sinusoids", self.sinusoids, SinusoidTerm))

    @property
    def allan_coefficients(self) -> tuple[float, float, float, float, float]:
        """(Q, N, B, K, R) in SI units, whatever this sensor calls them."""
        return (
            self.quantization,
            getattr(self, self.white_noise_field),
            self.bias_instability,
            getattr(self, self.random_walk_field),
            getattr(self, self.ramp_field),
        )

    def white_noise_only(self):
        """A copy with only the white rate noise (N) kept and every other term absent."""
        return type(self)(**{self.white_noise_field: getattr(self, self.white_noise_field)})


@dataclass(frozen=True)
class GyroSpec(InertialSensorSpec):
    """Error model of a 3-axis MEMS gyroscope (SI units; every term 0 = absent).

    Attributes
    ----------
    quantization : float
        Angle quantization Q (rad): σ² = 3Q²/τ².
    angle_random_walk : float
        N (rad/√s): white rate noise, σ² = N²/τ.
    bias_instability : float
        B (rad/s): flicker (1/f) rate noise with Allan floor 0.664·B over
        ``bias_instability_band``.
    bias_instability_band : (float, float)
        (tau_min, tau_max), s: the τ band of the flat floor; required when B > 0.
    rate_random_walk : float
        K (rad/s/√s): random walk of the rate, σ² = K²τ/3.
    rate_ramp : float
        R (rad/s²): a drift R·t of random sign per axis, σ² = R²τ²/2.
    bias : float or 3 floats
        Constant bias (rad/s).
    turn_on_bias : float or 3 floats
        Standard deviation of the bias drawn at each reset (rad/s).
    scale_factor_error : float or 3 floats
        Gain error s: the output is (1 + s)·input.
    misalignment : 0, 3 floats or 3×3
        Rotation vector φ (rad) of the sensor triad, output (I − [φ]×)·input;
        or a cross-axis matrix M with zero diagonal, output (I + M)·input.
    g_sensitivity : float, 3 floats or 3×3
        Rate error per specific force (rad/s per m/s²): diagonal, or full matrix.
    range : float
        Saturation (rad/s); 0 or inf = none.
    lsb : float
        Output resolution (rad/s); rounding adds white noise of variance LSB²/12.
    bandwidth : float
        −3 dB frequency (Hz) of the part's digital low-pass (2nd-order
        Butterworth at the input rate); 0 or inf = none.
    output_rate : float
        Output data rate (Hz); 0 or inf = the input (physics) rate.
    delay : float
        Fixed output delay (s), a whole number of input ticks.
    gauss_markov : tuple of GaussMarkovTerm
        First-order Gauss–Markov rate noises (σ in rad/s, T in s).
    sinusoids : tuple of SinusoidTerm
        Sinusoidal rate errors (Ω₀ in rad/s, f₀ in Hz), each of random phase.
    """

    angle_random_walk: float = 0.0
    rate_random_walk: float = 0.0
    rate_ramp: float = 0.0
    g_sensitivity: float | tuple = 0.0

    white_noise_field = "angle_random_walk"
    random_walk_field = "rate_random_walk"
    ramp_field = "rate_ramp"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(
            self,
            "g_sensitivity",
            _matrix_like("g_sensitivity", self.g_sensitivity, vector_meaning="per axis"),
        )


@dataclass(frozen=True)
class AccelerometerSpec(InertialSensorSpec):
    """Error model of a 3-axis MEMS accelerometer (SI units; every term 0 = absent).

    The fields are those of :class:`GyroSpec` for a specific force instead of a
    rate: ``quantization`` Q (m/s), ``velocity_random_walk`` N (m/s/√s),
    ``bias_instability`` B (m/s²), ``acceleration_random_walk`` K (m/s²/√s),
    ``acceleration_ramp`` R (m/s³), ``bias`` and ``turn_on_bias`` (m/s²),
    ``range`` and ``lsb`` (m/s²), ``gauss_markov`` σ and ``sinusoids`` Ω₀
    (m/s²), and no g-sensitivity.
    """

    velocity_random_walk: float = 0.0
    acceleration_random_walk: float = 0.0
    acceleration_ramp: float = 0.0

    white_noise_field = "velocity_random_walk"
    random_walk_field = "acceleration_random_walk"
    ramp_field = "acceleration_ramp"
