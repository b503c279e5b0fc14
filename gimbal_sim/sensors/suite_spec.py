"""The sensor suite of one gimbal (gyro, pair accelerometers, encoders) and its shipped presets."""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from gimbal_sim.resources import shipped_file
from gimbal_sim.sensors.datasheet import (
    DATASHEET_KEYS,
    WHITE_NOISE_RATE_KEY,
    WHITE_NOISE_VARIANCE_KEYS,
    spec_from_datasheet,
)
from gimbal_sim.sensors.spec import (
    PRESET_PACKAGE,
    AccelerometerSpec,
    GyroSpec,
    float_array_or_none,
)
from gimbal_sim.units import DEG
from gimbal_sim.validation import (
    SpecError,
    as_float,
    as_positive_float,
    require_finite,
    require_nonnegative,
    require_positive,
    require_table,
)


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
        arr = float_array_or_none(bias)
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
        accel_table = dict(require_table(mapping, "accelerometer", where))
        pairs = require_table(mapping, "pairs", where)
        pair_bias, pair_distance = 0.0, None
        if pairs:
            pair_bias = _pairs_into_accelerometer(pairs, accel_table, f"{where}[pairs]")
            pair_distance = as_positive_float(f"{where}[pairs] distance_m", pairs["distance_m"])
        description = mapping.get("description", "")
        if not isinstance(description, str):
            raise SpecError(f"{where}description = {description!r} is not a string")
        resolution = as_float(
            f"{where}encoder_resolution_deg", mapping.get("encoder_resolution_deg", 0.0)
        )
        gyro = spec_from_datasheet(
            GyroSpec, require_table(mapping, "gyro", where), f"{where}[gyro]"
        )
        accelerometer = spec_from_datasheet(
            AccelerometerSpec, accel_table, f"{where}[accelerometer]"
        )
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
    d = as_positive_float(f"{where} distance_m", pairs["distance_m"])
    if (var_key in pairs) != (rate_key in pairs):
        raise SpecError(f"{where}: {var_key} and {rate_key} must be given together")
    if var_key in pairs:
        accel_var_key = WHITE_NOISE_VARIANCE_KEYS[AccelerometerSpec][0]
        white_keys = {accel_var_key, WHITE_NOISE_RATE_KEY} | {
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
        accel_table[WHITE_NOISE_RATE_KEY] = pairs[rate_key]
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
