"""Datasheet units of the sensor specs: the TOML key tables and the conversion to and from SI."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from gimbal_sim.sensors.spec import (
    SQRT2,
    AccelerometerSpec,
    GyroSpec,
    InertialSensorSpec,
    float_array_or_none,
    per_axis_amplitude,
)
from gimbal_sim.units import UNITS, factor
from gimbal_sim.validation import (
    SpecError,
    as_float,
    as_positive_float,
    require_nonnegative,
    spec_from_mapping,
)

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
WHITE_NOISE_VARIANCE_KEYS = {
    GyroSpec: ("white_noise_variance_dps2", factor("dps")),
    AccelerometerSpec: ("white_noise_variance_m2_per_s4", factor("m_per_s2")),
}
"""White noise given as a variance σ² per sample at a stated rate f (the N of it is
σ/√f): for each spec class, (key, factor to SI of the standard deviation σ)."""
WHITE_NOISE_RATE_KEY = "white_noise_sample_rate_hz"
"""The key of the sample rate f (Hz) a white-noise variance is stated at."""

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
    arr = float_array_or_none(value)
    if arr is None:
        raise SpecError(f"{key} = {value!r} is not a number or a list of numbers")
    arr = arr * factor
    return float(arr) if arr.ndim == 0 else arr.tolist()


def _convert_datasheet(cls: type, mapping: Mapping[str, Any], context: str) -> dict[str, Any]:
    """Translate datasheet keys into SI keyword arguments of ``cls``, refusing ambiguity."""
    where = f"{context}: " if context else ""
    table = DATASHEET_KEYS[cls]
    sens_key, sens_unit = _SENSITIVITY_KEYS[cls]
    var_key, var_unit = WHITE_NOISE_VARIANCE_KEYS[cls]
    allowed = sorted([*table, sens_key, var_key, WHITE_NOISE_RATE_KEY, *_TERM_LIST_KEYS])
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
        if key in (var_key, WHITE_NOISE_RATE_KEY):
            continue
        if key == sens_key:
            put("lsb", sens_unit / as_positive_float(f"{where}{key}", value), key)
        elif key in _TERM_LIST_KEYS:
            put(key, _datasheet_terms(cls, key, value, f"{where}{key}"), key)
        elif key in table:
            name, factor = table[key]
            put(name, _scaled(f"{where}{key}", value, factor), key)
        else:
            raise SpecError(
                f"{where}unknown key {key!r} for {cls.__name__}; allowed: {', '.join(allowed)}"
            )
    if (var_key in mapping) != (WHITE_NOISE_RATE_KEY in mapping):
        raise SpecError(f"{where}{var_key} and {WHITE_NOISE_RATE_KEY} must be given together")
    if var_key in mapping:
        variance = as_float(f"{where}{var_key}", mapping[var_key])
        require_nonnegative(f"{where}{var_key}", variance)
        rate = as_positive_float(f"{where}{WHITE_NOISE_RATE_KEY}", mapping[WHITE_NOISE_RATE_KEY])
        put(cls.white_noise_field, math.sqrt(variance) * var_unit / math.sqrt(rate), var_key)
    return out


def spec_from_datasheet(
    cls: type[InertialSensorSpec], mapping: Mapping[str, Any], context: str = ""
) -> InertialSensorSpec:
    """A ``cls`` (:class:`GyroSpec` or :class:`AccelerometerSpec`) from datasheet-unit keys.

    The keys are those of :data:`DATASHEET_KEYS` ``[cls]``, plus a sensitivity
    (LSB per unit), a white-noise variance with its sample rate and lists of
    Gauss–Markov and sinusoid terms; ``context`` (a file and table) prefixes
    every error.
    """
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
        per_axis_amplitude(size_key, entry[given[0]])
        scaled = _scaled(size_key, entry[given[0]], factor(size_keys[given[0]]))
        out.append({size: scaled, time: as_positive_float(f"{here}.{time_key}", entry[time_key])})
    return out


def to_datasheet(spec: InertialSensorSpec) -> dict[str, float]:
    """The five Allan terms of ``spec`` under their keys in :data:`DATASHEET_OUTPUT_KEYS`."""
    return datasheet_values(type(spec), spec.allan_coefficients)


def datasheet_values(cls: type, coefficients) -> dict[str, float]:
    """(Q, N, B, K, R) in SI for sensor class ``cls`` → {datasheet key: value}."""
    keys = DATASHEET_OUTPUT_KEYS[cls]
    table = DATASHEET_KEYS[cls]
    return {key: float(c) / table[key][1] for key, c in zip(keys, coefficients, strict=True)}
