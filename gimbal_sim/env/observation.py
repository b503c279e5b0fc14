"""The observation vector: only what a real controller could see, in SI, float32.

:data:`OBSERVATION_FIELDS` is the one definition of its layout: a tuple of
:class:`ObservationField` records (name, axes, unit, bound, description,
source), in the order of the vector, in the manner of Gymnasium's MuJoCo v5
``observation_structure`` and dm_control's named observations. Everything
else is derived from it: the element names (:data:`OBSERVATION_NAMES`), the
slice of each field (:data:`OBSERVATION_STRUCTURE`, an environment's
``observation_structure``), the size, the bounds
(:func:`observation_bounds`), the offsets the outcome kernel
(:func:`gimbal_sim.env.outcome.outcome_row`) writes each field at
(:data:`OBSERVATION_OFFSETS`) and the table of :class:`~gimbal_sim.env.GimbalEnv`'s docstring
(:func:`observation_table`, which a test holds the docstring to).

A part without a stated range (ideal presets, a user's sensor stage) gets
:data:`DEFAULT_RATE_RANGE` and :data:`DEFAULT_ACCEL_RANGE`. Values are
clipped into the bounds, and a non-finite value (a frozen, diverged gimbal)
reads 0, so the observation always lies in its space.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from gimbal_sim.signals import AXES, SensorGeometry
from gimbal_sim.units import DEG, STANDARD_GRAVITY

BOUNDS = {
    "rate": "gyro range",
    "pair_angle": "π/2",
    "pair_angular_acceleration": "accel. range / d",
    "encoder": "2π az (winds), el's stop",
    "action": "1",
}
"""What each kind of bound (±) of an :class:`ObservationField` is."""


@dataclass(frozen=True)
class ObservationField:
    """One field of the observation: one element per axis of ``axes``, side by side.

    Attributes
    ----------
    name : str
        The field's name; its elements are ``f"{name}_{axis}"``.
    axes : tuple of str
        The axes it has an element for, of :data:`gimbal_sim.signals.AXES`.
    unit : str
        SI unit of its elements ("1": dimensionless).
    bound : str
        The kind of its bound, a key of :data:`BOUNDS`.
    description : str
    source : str
        Where the values come from in a tick (:class:`gimbal_sim.loop.Tick`).
    """

    name: str
    axes: tuple[str, ...]
    unit: str
    bound: str
    description: str
    source: str

    def __post_init__(self) -> None:
        # a run of AXES, so that a field is a slice of its value's axis columns
        runs = [AXES[i:j] for i in range(len(AXES)) for j in range(i + 1, len(AXES) + 1)]
        if self.axes not in runs or self.bound not in BOUNDS:
            raise ValueError(f"{self!r}: axes must be a run of {AXES}, bound a key of BOUNDS")

    @property
    def width(self) -> int:
        """Number of elements."""
        return len(self.axes)

    @property
    def columns(self) -> slice:
        """Its axes' columns of a per-axis (B, 2) value."""
        first = AXES.index(self.axes[0])
        return slice(first, first + self.width)


OBSERVATION_FIELDS = (
    # name, axes, unit, bound, description, source (of a Tick)
    ObservationField(
        "estimated_rate", AXES, "rad/s", "rate",
        "the filter's rate estimate", "estimate.rate",
    ),
    ObservationField(
        "gyro_rate", AXES, "rad/s", "rate",
        "raw gyro rate: az IMU z, el IMU y", "measurement.axis_rates()",
    ),
    ObservationField(
        "pair_angle", AXES[1:], "rad", "pair_angle",
        "elevation accelerometer pair's angle",
        "asin(−(a₊ + a₋)/(2g)) of measurement.accel_pairs (pair_angle_and_acceleration)",
    ),
    ObservationField(
        "pair_angular_acceleration", AXES, "rad/s²", "pair_angular_acceleration",
        "accelerometer pair's α",
        "(a₊ − a₋)/(2d) of measurement.accel_pairs (pair_angle_and_acceleration)",
    ),
    ObservationField(
        "encoder", AXES, "rad", "encoder",
        "encoder angle", "measurement.encoder",
    ),
    ObservationField(
        "rate_command", AXES, "rad/s", "rate",
        "rate command", "command",
    ),
    ObservationField(
        "gyro_drift_estimate", AXES, "rad/s", "rate",
        "the filter's drift estimate, or 0", "estimate.gyro_drift (None: zeros)",
    ),
    ObservationField(
        "previous_action", AXES, "1", "action",
        "previous action", "the action the tick ran with (0 at a reset)",
    ),
)  # fmt: skip
"""The observation's fields in the order of the vector: the one definition of its layout."""


def _structure() -> dict[str, slice]:
    structure, start = {}, 0
    for field in OBSERVATION_FIELDS:
        structure[field.name] = slice(start, start + field.width)
        start += field.width
    return structure


OBSERVATION_STRUCTURE = _structure()
"""Field name → its slice of the observation vector (an environment's
``observation_structure``)."""

OBSERVATION_SIZE = sum(field.width for field in OBSERVATION_FIELDS)
"""Number of elements of the observation vector."""

OBSERVATION_NAMES = tuple(f"{f.name}_{axis}" for f in OBSERVATION_FIELDS for axis in f.axes)
"""The name of each element of the observation vector (an environment's ``observation_names``)."""

# built from the table so that its fields are the table's names, never written out twice
ObservationOffsets = namedtuple(
    "ObservationOffsets", [f.name for f in OBSERVATION_FIELDS], module=__name__
)
ObservationOffsets.__doc__ = "The index of each field's first element, by field name."

OBSERVATION_OFFSETS = ObservationOffsets(*(s.start for s in OBSERVATION_STRUCTURE.values()))
"""Each field's first index, a NamedTuple of ints: what a compiled kernel writes at
(:func:`gimbal_sim.env.outcome.outcome_row`), handed in as an argument, never literals."""

DEFAULT_RATE_RANGE = 2000.0 * DEG
"""rad/s: the bound of rate elements when the gyro states no range (a MEMS part's widest)."""

DEFAULT_ACCEL_RANGE = 16.0 * STANDARD_GRAVITY
"""m/s²: the bound used when the accelerometers state no range."""


def _range(value: float, default: float) -> float:
    return value if 0 < value < math.inf else default


def observation_bounds(
    gyro_range: float, accel_range: float, geometry: SensorGeometry, elevation_stop: float
) -> np.ndarray:
    """The upper bounds (:data:`OBSERVATION_SIZE`,) float32 of the fields' :data:`BOUNDS`
    (the lower ones are their negatives).

    Per axis: a rate field ±(the gyro's range, rad/s), the pair angle ±π/2 (rad), a pair
    angular acceleration ±(the accelerometers' range)/d (rad/s², d the pair's distance
    from its axis, m), the encoders ±2π and ±(the elevation's stop) (rad), the action ±1.
    """
    rate = _range(gyro_range, DEFAULT_RATE_RANGE)
    alpha = _range(accel_range, DEFAULT_ACCEL_RANGE) / np.asarray(geometry.pair_distance)
    per_axis = {
        "rate": (rate, rate),
        "pair_angle": (math.pi / 2, math.pi / 2),
        "pair_angular_acceleration": tuple(alpha),
        "encoder": (2 * math.pi, elevation_stop),
        "action": (1.0, 1.0),
    }
    return np.array(
        [per_axis[f.bound][AXES.index(axis)] for f in OBSERVATION_FIELDS for axis in f.axes],
        dtype=np.float32,
    )


def observation_space(high: np.ndarray) -> spaces.Box:
    """One gimbal's observation space, ``Box(-high, high)`` float32."""
    return spaces.Box(-high, high, dtype=np.float32)


def observation_table() -> str:
    """The layout as the Markdown table of :class:`~gimbal_sim.env.GimbalEnv`'s docstring."""
    lines = ["| idx | field | observation | unit | bound (±) |", "|---|---|---|---|---|"]
    for field in OBSERVATION_FIELDS:
        where = OBSERVATION_STRUCTURE[field.name]
        idx = f"{where.start}" if field.width == 1 else f"{where.start}–{where.stop - 1}"
        lines.append(
            f"| {idx} | ``{field.name}`` | {field.description} | {field.unit} "
            f"| {BOUNDS[field.bound]} |"
        )
    return "\n".join(lines)
