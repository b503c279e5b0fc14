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
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gimbal_sim.resources import shipped_file
from gimbal_sim.units import DEG, UNITS, factor
from gimbal_sim.validation import (
    SpecError,
    as_float,
    require_finite,
    require_nonnegative,
    require_positive,
    spec_from_mapping,
)

SQRT2 = math.sqrt(2.0)

ALLAN_TERMS = ("Q", "N", "B", "K", "R")
"""IEEE Std 952 symbols of the five Allan terms, in the order used everywhere."""

PRESET_PACKAGE = "gimbal_sim.sensors.presets"


def _float_array(value: Any) -> np.ndarray | None:
    """``value`` as a float array, or None when it is not numeric (a string, a table, ...)."""
    if isinstance(value, str | Mapping):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None


def _vector_or_scalar(key: str, value: Any, *, nonnegative: bool = False) -> float | tuple:
    """A finite scalar, or a 3-vector returned as a tuple (TOML arrays arrive as lists)."""
    arr = _float_array(value)
    if arr is None or arr.shape not in ((), (3,)):
        raise SpecError(f"{key} = {value!r} must be a number or a list of 3 numbers (x, y, z)")
    (require_nonnegative if nonnegative else require_finite)(key, value)
    return float(arr) if arr.ndim == 0 else tuple(float(v) for v in arr)


def _matrix_like(key: str, value: Any, *, vector_meaning: str) -> float | tuple:
    """A scalar, a 3-vector or a 3×3 matrix (stored as nested tuples)."""
    arr = _float_array(value)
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


def _per_axis_amplitude(key: str, value: Any) -> float | tuple:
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
        object.__setattr__(self, "sigma", _per_axis_amplitude("gauss_markov sigma", self.sigma))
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
        amplitude = _per_axis_amplitude("sinusoid amplitude", self.amplitude)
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
class _InertialSensorSpec:
    """Fields and checks shared by :class:`GyroSpec` and :class:`AccelerometerSpec`."""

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

    _white_name = ""
    _walk_name = ""
    _ramp_name = ""

    def __post_init__(self) -> None:
        terms = ("quantization", self._white_name, "bias_instability", self._walk_name)
        for name in (*terms, self._ramp_name, "delay"):
            require_nonnegative(name, getattr(self, name))
        set_ = object.__setattr__
        band = self.bias_instability_band
        arr = _float_array(band)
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
            getattr(self, self._white_name),
            self.bias_instability,
            getattr(self, self._walk_name),
            getattr(self, self._ramp_name),
        )

    def white_noise_only(self):
        """A copy with only the white rate noise (N) kept and every other term absent."""
        return type(self)(**{self._white_name: getattr(self, self._white_name)})

    @classmethod
    def from_datasheet(cls, mapping: Mapping[str, Any], context: str = ""):
        """Build the spec from datasheet-unit keys (see :data:`DATASHEET_KEYS`)."""
        try:
            return spec_from_mapping(cls, _convert_datasheet(cls, mapping, context), context)
        except SpecError as err:
            # a check of an SI field names the datasheet key the user typed as well
            typed = [
                key
                for key, (name, _) in DATASHEET_KEYS[cls].items()
                if key in mapping and f" {name} = " in f" {err}"
            ]
            if not typed:
                raise
            raise SpecError(
                f"{err} (converted to SI from {typed[0]} = {mapping[typed[0]]!r})"
            ) from None


@dataclass(frozen=True)
class GyroSpec(_InertialSensorSpec):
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

    _white_name = "angle_random_walk"
    _walk_name = "rate_random_walk"
    _ramp_name = "rate_ramp"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(
            self,
            "g_sensitivity",
            _matrix_like("g_sensitivity", self.g_sensitivity, vector_meaning="per axis"),
        )


@dataclass(frozen=True)
class AccelerometerSpec(_InertialSensorSpec):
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

    _white_name = "velocity_random_walk"
    _walk_name = "acceleration_random_walk"
    _ramp_name = "acceleration_ramp"


# Datasheet keys: key -> (SI field, factor to SI), the factor that of the unit
# the key ends in (gimbal_sim.units). Special keys are handled in _convert_datasheet:
# sensitivity_* (reciprocal) and white_noise_variance_* (needs a rate).
_COMMON_KEYS = {
    "bias_instability_band_s": ("bias_instability_band", factor("s")),
    "scale_factor_error_percent": ("scale_factor_error", factor("percent")),
    "scale_factor_error_ppm": ("scale_factor_error", factor("ppm")),
    "misalignment_deg": ("misalignment", factor("deg")),
    "bandwidth_hz": ("bandwidth", factor("hz")),
    "output_rate_hz": ("output_rate", factor("hz")),
    "delay_s": ("delay", factor("s")),
    "delay_ms": ("delay", factor("ms")),
}

# A noise density n (one-sided PSD amplitude) is the random walk N = n/√2 (module docstring).
DATASHEET_KEYS: dict[type, dict[str, tuple[str, float]]] = {
    GyroSpec: {
        "quantization_deg": ("quantization", factor("deg")),
        "arw_deg_per_sqrt_h": ("angle_random_walk", factor("deg_per_sqrt_h")),
        "noise_density_dps_per_sqrt_hz": (
            "angle_random_walk",
            factor("dps_per_sqrt_hz") / SQRT2,
        ),
        "bias_instability_deg_per_h": ("bias_instability", factor("deg_per_h")),
        "bias_instability_dps": ("bias_instability", factor("dps")),
        "rrw_deg_per_h_per_sqrt_h": ("rate_random_walk", factor("deg_per_h_per_sqrt_h")),
        "rate_ramp_deg_per_h2": ("rate_ramp", factor("deg_per_h2")),
        "bias_dps": ("bias", factor("dps")),
        "bias_deg_per_h": ("bias", factor("deg_per_h")),
        "turn_on_bias_dps": ("turn_on_bias", factor("dps")),
        "turn_on_bias_deg_per_h": ("turn_on_bias", factor("deg_per_h")),
        "g_sensitivity_dps_per_g": ("g_sensitivity", factor("dps_per_g")),
        "range_dps": ("range", factor("dps")),
        "lsb_dps": ("lsb", factor("dps")),
        **_COMMON_KEYS,
    },
    AccelerometerSpec: {
        "quantization_m_per_s": ("quantization", factor("m_per_s")),
        "vrw_m_per_s_per_sqrt_h": ("velocity_random_walk", factor("m_per_s_per_sqrt_h")),
        "noise_density_ug_per_sqrt_hz": (
            "velocity_random_walk",
            factor("ug_per_sqrt_hz") / SQRT2,
        ),
        "bias_instability_ug": ("bias_instability", factor("ug")),
        "bias_instability_m_per_s2": ("bias_instability", factor("m_per_s2")),
        "acceleration_random_walk_m_per_s_per_h_per_sqrt_h": (
            "acceleration_random_walk",
            factor("m_per_s_per_h_per_sqrt_h"),
        ),
        "acceleration_ramp_m_per_s_per_h2": ("acceleration_ramp", factor("m_per_s_per_h2")),
        "bias_mg": ("bias", factor("mg")),
        "bias_m_per_s2": ("bias", factor("m_per_s2")),
        "turn_on_bias_mg": ("turn_on_bias", factor("mg")),
        "range_g": ("range", factor("g")),
        "lsb_mg": ("lsb", factor("mg")),
        "lsb_m_per_s2": ("lsb", factor("m_per_s2")),
        **_COMMON_KEYS,
    },
}
"""For each spec class, the datasheet keys a TOML table may use: key → (SI field, factor)."""

# Reciprocal keys (an LSB given as a sensitivity) and the unit of the reciprocal.
_SENSITIVITY_KEYS = {
    GyroSpec: ("sensitivity_lsb_per_dps", factor("dps")),
    AccelerometerSpec: ("sensitivity_lsb_per_g", factor("g")),
}
# White noise given as a variance per sample at a stated rate: key -> SI unit of the std.
_VARIANCE_KEYS = {
    GyroSpec: ("white_noise_variance_dps2", factor("dps")),
    AccelerometerSpec: ("white_noise_variance_m2_per_s4", factor("m_per_s2")),
}
_VARIANCE_RATE_KEY = "white_noise_sample_rate_hz"

# Lists of terms ([[gyro.gauss_markov]] tables): key -> (the term's size field,
# its time or frequency field and that field's key). The size key is the size field
# and a unit of TERM_SIZE_UNITS (sigma_deg_per_h, amplitude_dps, ...).
_TERM_LIST_KEYS = {
    "gauss_markov": ("sigma", "correlation_time", "correlation_time_s"),
    "sinusoids": ("amplitude", "frequency", "frequency_hz"),
}
TERM_SIZE_UNITS = {
    GyroSpec: ("deg_per_h", "dps", "rad_per_s"),
    AccelerometerSpec: ("ug", "mg", "m_per_s2"),
}
"""The units a Gauss–Markov σ or a sinusoid amplitude may be given in; the first is written."""

DATASHEET_OUTPUT_KEYS: dict[type, tuple[str, ...]] = {
    GyroSpec: (
        "quantization_deg",
        "arw_deg_per_sqrt_h",
        "bias_instability_deg_per_h",
        "rrw_deg_per_h_per_sqrt_h",
        "rate_ramp_deg_per_h2",
    ),
    AccelerometerSpec: (
        "quantization_m_per_s",
        "vrw_m_per_s_per_sqrt_h",
        "bias_instability_ug",
        "acceleration_random_walk_m_per_s_per_h_per_sqrt_h",
        "acceleration_ramp_m_per_s_per_h2",
    ),
}
"""The datasheet key in which each of Q, N, B, K, R is reported and written."""

NOISE_DENSITY_KEY = {
    GyroSpec: "noise_density_dps_per_sqrt_hz",
    AccelerometerSpec: "noise_density_ug_per_sqrt_hz",
}
"""The datasheet key of the noise density (N·√2) of each sensor class."""


def key_unit(key: str) -> str:
    """The unit name (of :data:`gimbal_sim.units.UNITS`) a datasheet key ends in.

    The longest ``_``-separated tail of ``key`` that is a unit name:
    ``"arw_deg_per_sqrt_h"`` → ``"deg_per_sqrt_h"``.
    """
    parts = key.split("_")
    for start in range(len(parts)):
        tail = "_".join(parts[start:])
        if tail in UNITS:
            return tail
    raise SpecError(f"key {key!r} ends in no known unit; allowed: {', '.join(sorted(UNITS))}")


def _scaled(key: str, value: Any, factor: float) -> Any:
    arr = _float_array(value)
    if arr is None:
        raise SpecError(f"{key} = {value!r} is not a number or a list of numbers")
    arr = arr * factor
    return float(arr) if arr.ndim == 0 else arr.tolist()


def _convert_datasheet(cls: type, mapping: Mapping[str, Any], context: str) -> dict[str, Any]:
    """Translate datasheet keys into SI keyword arguments of ``cls``, refusing ambiguity."""
    where = f"{context}: " if context else ""
    table = DATASHEET_KEYS[cls]
    sens_key, sens_unit = _SENSITIVITY_KEYS[cls]
    var_key, var_unit = _VARIANCE_KEYS[cls]
    allowed = sorted([*table, sens_key, var_key, _VARIANCE_RATE_KEY, *_TERM_LIST_KEYS])
    out: dict[str, Any] = {}
    origin: dict[str, str] = {}

    def put(field_name: str, value: Any, key: str) -> None:
        if field_name in out:
            raise SpecError(
                f"{where}{origin[field_name]} and {key} both set {cls.__name__}.{field_name}; "
                "give only one"
            )
        out[field_name] = value
        origin[field_name] = key

    for key, value in mapping.items():
        if key in (var_key, _VARIANCE_RATE_KEY):
            continue
        if key == sens_key:
            put("lsb", sens_unit / _positive(f"{where}{key}", value), key)
        elif key in _TERM_LIST_KEYS:
            put(key, _datasheet_terms(cls, key, value, f"{where}{key}"), key)
        elif key in table:
            name, factor = table[key]
            put(name, _scaled(f"{where}{key}", value, factor), key)
        else:
            raise SpecError(
                f"{where}unknown key {key!r} for {cls.__name__}; allowed: {', '.join(allowed)}"
            )
    if (var_key in mapping) != (_VARIANCE_RATE_KEY in mapping):
        raise SpecError(f"{where}{var_key} and {_VARIANCE_RATE_KEY} must be given together")
    if var_key in mapping:
        variance = as_float(f"{where}{var_key}", mapping[var_key])
        require_nonnegative(f"{where}{var_key}", variance)
        rate = _positive(f"{where}{_VARIANCE_RATE_KEY}", mapping[_VARIANCE_RATE_KEY])
        put(cls._white_name, math.sqrt(variance) * var_unit / math.sqrt(rate), var_key)
    return out


def _datasheet_terms(cls: type, key: str, value: Any, where: str) -> list[dict[str, Any]]:
    """A list of term tables in datasheet units → the SI keyword arguments of each term."""
    size, time, time_key = _TERM_LIST_KEYS[key]
    size_keys = {f"{size}_{unit}": unit for unit in TERM_SIZE_UNITS[cls]}
    allowed = ", ".join([*size_keys, time_key])
    if not isinstance(value, list):
        raise SpecError(f"{where} = {value!r} must be a list of tables ({allowed})")
    out = []
    for index, entry in enumerate(value):
        here = f"{where}[{index}]"
        if not isinstance(entry, Mapping):
            raise SpecError(f"{here} = {entry!r} must be a table with keys {allowed}")
        unknown = sorted(set(entry) - {*size_keys, time_key})
        given = [k for k in size_keys if k in entry]
        if unknown or len(given) != 1 or time_key not in entry:
            raise SpecError(
                f"{here} = {dict(entry)!r}: give exactly one of {', '.join(size_keys)} "
                f"and {time_key}" + (f" (unknown: {', '.join(unknown)})" if unknown else "")
            )
        size_key = f"{here}.{given[0]}"
        _per_axis_amplitude(size_key, entry[given[0]])
        scaled = _scaled(size_key, entry[given[0]], factor(size_keys[given[0]]))
        out.append({size: scaled, time: _positive(f"{here}.{time_key}", entry[time_key])})
    return out


def _positive(key: str, value: Any) -> float:
    out = as_float(key, value)
    require_positive(key, out)
    return out


@dataclass(frozen=True)
class SensorSuiteSpec:
    """The sensors of one gimbal: a gyro, four pair accelerometers and two encoders.

    Attributes
    ----------
    gyro : GyroSpec
        The IMU gyro on the payload.
    accelerometer : AccelerometerSpec
        The model of each of the four pair accelerometers (each with its own
        independent noise; only its x axis, the sensitive one, is reported).
    encoder_resolution : float
        Joint encoder step (rad); 0 = ideal.
    pair_bias : float or (float, float)
        Antisymmetric bias of the pair members (m/s²) per axis (azimuth,
        elevation): +value on the plus member, −value on the minus one, so the
        pair's angular acceleration (a₊ − a₋)/(2d) carries a bias value/d.
    description : str
        Free text (the preset's title).
    pair_distance : float or None
        The pair distance d (m) that the preset's ``[pairs]`` values assume
        (they are converted to per-member noise and bias with it); None when
        the preset gives none. The plant's geometry is the one owner of d: a
        scenario refuses a preset whose d differs from its plant's.
    """

    gyro: GyroSpec = field(default_factory=GyroSpec)
    accelerometer: AccelerometerSpec = field(default_factory=AccelerometerSpec)
    encoder_resolution: float = 0.0
    pair_bias: float | tuple[float, float] = 0.0
    description: str = ""
    pair_distance: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.gyro, GyroSpec):
            raise SpecError(f"gyro = {self.gyro!r} is not a GyroSpec")
        if not isinstance(self.accelerometer, AccelerometerSpec):
            raise SpecError(f"accelerometer = {self.accelerometer!r} is not an AccelerometerSpec")
        require_nonnegative("encoder_resolution", self.encoder_resolution)
        bias = self.pair_bias
        arr = _float_array(bias)
        if arr is None or arr.shape not in ((), (2,)):
            raise SpecError(
                f"pair_bias = {self.pair_bias!r} must be a number or [azimuth, elevation] (m/s²)"
            )
        require_finite("pair_bias", arr)
        if self.pair_distance is not None:
            require_positive("pair_distance", self.pair_distance)
        object.__setattr__(
            self, "pair_bias", float(arr) if arr.ndim == 0 else (float(arr[0]), float(arr[1]))
        )

    def white_noise_only(self) -> SensorSuiteSpec:
        """The same white rate and specific-force noise, every other error removed."""
        return SensorSuiteSpec(
            gyro=self.gyro.white_noise_only(),
            accelerometer=self.accelerometer.white_noise_only(),
            description=f"{self.description} (white noise only)".strip(),
            pair_distance=self.pair_distance,
        )

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], context: str = "") -> SensorSuiteSpec:
        """Build from a TOML-like mapping in datasheet units.

        Top-level keys: ``description``, ``encoder_resolution_deg``, the tables
        ``[gyro]`` and ``[accelerometer]`` (keys of :data:`DATASHEET_KEYS`), and
        an optional ``[pairs]`` table giving the pair accelerometers' noise and
        bias as they appear in the combined angular acceleration
        α = (a₊ − a₋)/(2d): ``distance_m`` (d), ``angular_acceleration_noise_variance_deg2_per_s4``
        with ``angular_acceleration_noise_sample_rate_hz`` (each member then
        gets white noise of per-sample variance 2d²·var), and
        ``angular_acceleration_bias_deg_per_s2`` (members get ±d·value).
        """
        where = f"{context}: " if context else ""
        allowed = {"description", "encoder_resolution_deg", "gyro", "accelerometer", "pairs"}
        unknown = sorted(set(mapping) - allowed)
        if unknown:
            raise SpecError(
                f"{where}unknown key(s) {', '.join(unknown)} for a sensor preset; "
                f"allowed: {', '.join(sorted(allowed))}"
            )
        accel_table = dict(_table(mapping, "accelerometer", where))
        pairs = _table(mapping, "pairs", where)
        pair_bias, pair_distance = 0.0, None
        if pairs:
            pair_bias = _pairs_into_accelerometer(pairs, accel_table, f"{where}[pairs]")
            pair_distance = _positive(f"{where}[pairs] distance_m", pairs["distance_m"])
        description = mapping.get("description", "")
        if not isinstance(description, str):
            raise SpecError(f"{where}description = {description!r} is not a string")
        resolution = as_float(
            f"{where}encoder_resolution_deg", mapping.get("encoder_resolution_deg", 0.0)
        )
        gyro = GyroSpec.from_datasheet(_table(mapping, "gyro", where), f"{where}[gyro]")
        accelerometer = AccelerometerSpec.from_datasheet(accel_table, f"{where}[accelerometer]")
        try:
            return cls(
                gyro, accelerometer, resolution * DEG, pair_bias, description, pair_distance
            )
        except SpecError as err:
            raise SpecError(f"{where}{err}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> SensorSuiteSpec:
        """Read a sensor preset file (datasheet units, see :meth:`from_mapping`)."""
        path = Path(path)
        try:
            with path.open("rb") as fh:
                data = tomllib.load(fh)
        except FileNotFoundError:
            raise SpecError(f"sensor preset file {str(path)!r} does not exist") from None
        except tomllib.TOMLDecodeError as err:
            raise SpecError(f"{path}: not valid TOML: {err}") from None
        return cls.from_mapping(data, context=str(path))

    @classmethod
    def preset(cls, name: str) -> SensorSuiteSpec:
        """A shipped preset by name (see :func:`available_presets`)."""
        return load_preset(name)


def _table(mapping: Mapping[str, Any], name: str, where: str) -> Mapping[str, Any]:
    table = mapping.get(name, {})
    if not isinstance(table, Mapping):
        raise SpecError(f"{where}{name} must be a table, got {table!r}")
    return table


def _pairs_into_accelerometer(
    pairs: Mapping[str, Any], accel_table: dict[str, Any], where: str
) -> float:
    """Fold the pair-combined noise into ``accel_table``; return the member bias (m/s²)."""
    var_key = "angular_acceleration_noise_variance_deg2_per_s4"
    rate_key = "angular_acceleration_noise_sample_rate_hz"
    bias_key = "angular_acceleration_bias_deg_per_s2"
    allowed = {"distance_m", var_key, rate_key, bias_key}
    unknown = sorted(set(pairs) - allowed)
    if unknown:
        raise SpecError(
            f"{where}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(allowed))}"
        )
    if "distance_m" not in pairs:
        raise SpecError(f"{where}: distance_m (the pair distance d the values assume) is required")
    d = _positive(f"{where} distance_m", pairs["distance_m"])
    if (var_key in pairs) != (rate_key in pairs):
        raise SpecError(f"{where}: {var_key} and {rate_key} must be given together")
    if var_key in pairs:
        accel_var_key = _VARIANCE_KEYS[AccelerometerSpec][0]
        white_keys = {accel_var_key, _VARIANCE_RATE_KEY} | {
            k
            for k, (name, _) in DATASHEET_KEYS[AccelerometerSpec].items()
            if name == "velocity_random_walk"
        }
        clashes = sorted(white_keys & set(accel_table))
        if clashes:
            raise SpecError(
                f"{where}: {var_key} and [accelerometer] {clashes[0]} both set the "
                "accelerometer white noise; give only one"
            )
        variance = as_float(f"{where} {var_key}", pairs[var_key])
        require_nonnegative(f"{where} {var_key}", variance)
        accel_table[accel_var_key] = 2.0 * d**2 * variance * DEG**2
        accel_table[_VARIANCE_RATE_KEY] = pairs[rate_key]
    return d * as_float(f"{where} {bias_key}", pairs.get(bias_key, 0.0)) * DEG


def available_presets() -> list[str]:
    """Names of the shipped sensor presets."""
    root = resources.files(PRESET_PACKAGE)
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_preset(name: str) -> SensorSuiteSpec:
    """The shipped sensor preset ``name`` (e.g. ``"mpu6050"``, ``"paper-sim"``, ``"ideal"``)."""
    if name not in available_presets():
        raise SpecError(
            f"unknown sensor preset {name!r}; available: {', '.join(available_presets())}"
        )
    return SensorSuiteSpec.from_toml(shipped_file(PRESET_PACKAGE, f"{name}.toml", "sensor preset"))


def to_datasheet(spec: _InertialSensorSpec) -> dict[str, float]:
    """The five Allan terms of ``spec`` under their keys in :data:`DATASHEET_OUTPUT_KEYS`."""
    return datasheet_values(type(spec), spec.allan_coefficients)


def datasheet_values(cls: type, coefficients) -> dict[str, float]:
    """(Q, N, B, K, R) in SI for sensor class ``cls`` → {datasheet key: value}."""
    keys = DATASHEET_OUTPUT_KEYS[cls]
    table = DATASHEET_KEYS[cls]
    return {key: float(c) / table[key][1] for key, c in zip(keys, coefficients, strict=True)}
