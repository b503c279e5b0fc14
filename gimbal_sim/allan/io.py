"""Static rate records for an Allan analysis: a user's log read from a file, or a preset simulated.

:func:`read_log` reads one column of a log:

=========  ==================================================================
CSV, TXT   a header row of names (comma- or whitespace-separated), then rows
           of numbers, every row as wide as the header; ``column`` is a header
           name or a 0-based index
NPY        a 1-D array, or a 2-D one (rows = samples) with an integer ``column``
NPZ        ``column`` is ``NAME`` (a 1-D array) or ``NAME:INDEX`` (a column of a
           2-D one); without ``column`` the archive's only array. A scalar
           ``fs_hz`` (:data:`RATE_KEY`) may store the sample rate (Hz).
=========  ==================================================================

Nothing about a log is assumed. Its unit is ``unit``, or the one its column's
name states as a suffix: ``gyro_deg_per_s``, ``gx_rad_per_s``, ``accel_g``,
``az_m_per_s2`` (the suffixes are the names in :data:`LOG_UNITS`); a column
that states no unit needs ``unit``, and a ``unit`` that contradicts the name is
refused. Its sample rate is ``rate``, or the ``fs_hz`` an NPZ stores; with
both, they must agree. :class:`RateLog` records where each came from.

The samples are returned in SI units (rad/s for a gyro, m/s² for an
accelerometer). A file is never unpickled (a pickle can run code), and a
constant column or a non-finite row is an error, never dropped silently.
Every error is a :class:`~gimbal_sim.validation.SpecError` naming the argument
(as :class:`ArgumentNames` spells it), the value and what is allowed.

:func:`simulate_preset` simulates a static record of a shipped sensor preset
with the preset's injected coefficients beside it, the reference an analysis
is compared against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gimbal_sim.allan.model import SENSORS
from gimbal_sim.sensors import load_preset, simulate_static, to_datasheet
from gimbal_sim.units import factor, parse_unit
from gimbal_sim.validation import SpecError, require_choice, require_positive

LOG_UNITS = {
    "gyro": ("rad_per_s", "deg_per_s", "dps", "deg_per_h"),
    "accelerometer": ("m_per_s2", "g", "mg"),
}
"""Units (names of :data:`gimbal_sim.units.UNITS`) a log may be in, per sensor kind; none is
assumed. :func:`gimbal_sim.units.parse_unit` also takes the slash spellings (``deg/s``)."""

RATE_KEY = "fs_hz"
"""The scalar an NPZ log may store its sample rate (Hz) under; ``rate`` is then optional."""

AXES = ("x", "y", "z")
"""Names of the three channels of a simulated preset record."""

FILTER_SETTLE = 40.0
"""Fit a part with a low-pass from τ = FILTER_SETTLE / bandwidth on (s·Hz)."""

DEFAULT_SIMULATION_RATE = 1000.0
"""Hz: the rate a preset without an output rate is simulated at."""


@dataclass(frozen=True)
class ArgumentNames:
    """How :func:`read_log` and :func:`simulate_preset` name their arguments in errors.

    A Python caller sees the parameter names (the defaults); the command line
    passes its flags (``--input``, ``--fs``, ...), so that an error names what
    its user typed.
    """

    path: str = "path"
    column: str = "column"
    unit: str = "unit"
    rate: str = "rate"
    sensor: str = "sensor"
    duration: str = "duration"


PYTHON_NAMES = ArgumentNames()
"""The errors of a Python call name the parameters."""


@dataclass(frozen=True)
class RateLog:
    """One column of a static log, in SI units (see :func:`read_log`).

    Attributes
    ----------
    samples : ndarray, shape (n,)
        The rate (rad/s for a gyro, m/s² for an accelerometer).
    rate : float
        Sample rate, Hz.
    path : Path
    column : str
        The column read: a CSV header name, an NPY column index (``"0"`` for a
        1-D array), an NPZ array name or ``NAME:INDEX``.
    sensor : str
        ``"gyro"`` or ``"accelerometer"``.
    unit : str
        The unit the file holds (a name of :data:`LOG_UNITS`).
    unit_from : str
        ``"column name"``, or the name of the ``unit`` argument when it was given.
    rate_from : str
        :data:`RATE_KEY` (the file), or the name of the ``rate`` argument.
    """

    samples: np.ndarray
    rate: float
    path: Path
    column: str
    sensor: str
    unit: str
    unit_from: str
    rate_from: str

    def source(self) -> dict:
        """Where the record came from, as allan.json's ``source`` holds it (JSON-ready)."""
        return {
            "input": str(self.path),
            "column": self.column,
            "units": self.unit,
            "units_from": self.unit_from,
            "sample_rate_hz": self.rate,
            "sample_rate_from": self.rate_from,
        }


def read_log(
    path: str | Path,
    *,
    column: str | int | None = None,
    rate: float | None = None,
    unit: str | None = None,
    sensor: str = "gyro",
    names: ArgumentNames = PYTHON_NAMES,
) -> RateLog:
    """One column of a static log (CSV, TXT, NPY or NPZ) in SI units.

    Parameters
    ----------
    path : str or Path
        The log; its suffix chooses the format (module docstring).
    column : str or int, optional
        Which column (module docstring); needed unless the file holds one.
    rate : float, optional
        Sample rate, Hz; needed unless an NPZ stores :data:`RATE_KEY`, and
        must agree with it when both are given.
    unit : str, optional
        The file's unit, one of :data:`LOG_UNITS` for ``sensor`` (or a slash
        spelling); needed unless the column's name states it, and must agree
        with it when both do.
    sensor : str
        ``"gyro"`` or ``"accelerometer"``: which units are allowed.
    names : ArgumentNames
        How the errors name the arguments.

    Raises
    ------
    SpecError
        A missing or unreadable file, a column that does not exist, a value
        that is not a real number, a constant column, a non-finite row, a
        unit or rate neither given nor stated, or one that contradicts the file.
    """
    require_choice(names.sensor, sensor, SENSORS)
    if rate is not None:
        require_positive(names.rate, rate)
    if unit is not None:
        parse_unit(unit, LOG_UNITS[sensor], key=f"{names.unit} (a {sensor} unit)")
    path = Path(path)
    column = None if column is None else str(column)
    if not path.is_file():
        raise SpecError(f"{names.path} {str(path)!r} does not exist")
    values, column, stored_rate = _read_column(path, column, names)
    finite = values[np.isfinite(values)]
    if finite.size and finite.min() == finite.max():
        raise SpecError(
            f"{path} column {column!r} is constant ({float(finite[0])!r} throughout): it holds no "
            "noise to analyse; is it the right column, and was the sensor logging?"
        )
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        shown = ", ".join(str(i) for i in bad[:10]) + (", ..." if bad.size > 10 else "")
        raise SpecError(
            f"{path} column {column!r} has {bad.size} non-finite row(s) of {values.size} "
            f"(data rows, 0-based: {shown}); clean or cut the log, nothing is dropped silently"
        )
    unit, unit_from = _log_unit(unit, sensor, column, str(path), names)
    rate, rate_from = _log_rate(rate, stored_rate, str(path), names)
    return RateLog(
        values * factor(unit), float(rate), path, column, sensor, unit, unit_from, rate_from
    )


def _read_column(
    path: Path, column: str | None, names: ArgumentNames
) -> tuple[np.ndarray, str, float | None]:
    """The column's values as read (float), its name and the rate the file stores (or None)."""
    suffix = path.suffix.lower()
    if suffix in (".csv", ".txt"):
        return (*_csv_column(path, column, names), None)
    if suffix not in (".npy", ".npz"):
        raise SpecError(f"{names.path} {str(path)!r}: unknown file type; use .csv, .npy or .npz")
    try:
        # never unpickle a user's file: a pickle can run code
        loaded = np.load(path, allow_pickle=False)
        if suffix == ".npy":
            return (*_npy_column(loaded, column, str(path), names), None)
        with loaded:
            values, picked = _npz_column(loaded, column, str(path), names)
            return values, picked, _npz_rate(loaded, str(path))
    except SpecError:
        raise
    except ValueError as err:
        raise SpecError(
            f"{names.path} {str(path)!r} is not a plain numeric {suffix} file ({err})"
        ) from None


def _stated_unit(column: str, sensor: str) -> str | None:
    """The unit a column's name states by its suffix (``gyro_deg_per_s:2`` → ``deg_per_s``).

    The suffix is one of :data:`LOG_UNITS` for the sensor kind, after an underscore
    (``accel_g``, ``gx_rad_per_s``); the longest match wins, so ``_mg`` is not read as
    ``_g``. None when the name states no unit.
    """
    name = column.partition(":")[0]
    stated = [u for u in LOG_UNITS[sensor] if name.endswith(f"_{u}")]
    return max(stated, key=len) if stated else None


def _log_unit(
    unit: str | None, sensor: str, column: str, where: str, names: ArgumentNames
) -> tuple[str, str]:
    """The log's unit and where it came from: ``unit``, the column's name, or both agreeing."""
    allowed = LOG_UNITS[sensor]
    stated = _stated_unit(column, sensor)
    if unit is None:
        other = [k for k in LOG_UNITS if k != sensor and _stated_unit(column, k)]
        if stated is None and other:
            raise SpecError(
                f"{where} column {column!r} states {_stated_unit(column, other[0])}, "
                f"an {other[0]} unit; add {names.sensor} {other[0]}"
            )
        if stated is None:
            raise SpecError(
                f"{names.unit} is required: {where} column {column!r} does not state its unit "
                f"(a name ending in _<unit>, e.g. gyro_deg_per_s); allowed: {', '.join(allowed)}"
            )
        return stated, "column name"
    given = parse_unit(unit, allowed, key=f"{names.unit} (a {sensor} unit)")
    if stated is not None and factor(stated) != factor(given):
        raise SpecError(
            f"{names.unit} {unit} contradicts {where}: its column {column!r} states {stated}; "
            f"drop {names.unit}, or give the unit the column is in"
        )
    return given, names.unit


def _npz_rate(archive, where: str) -> float | None:
    """The sample rate an NPZ stores as a scalar ``fs_hz`` (Hz), or None without one."""
    if RATE_KEY not in archive:
        return None
    stored = archive[RATE_KEY]
    if stored.ndim != 0 or stored.dtype.kind not in "iuf":
        raise SpecError(
            f"{where}[{RATE_KEY}] holds {stored.dtype} of shape {stored.shape}; a scalar "
            "sample rate (Hz) is required"
        )
    rate = float(stored)
    require_positive(f"{where}[{RATE_KEY}]", rate)
    return rate


def _log_rate(
    given: float | None, stored: float | None, where: str, names: ArgumentNames
) -> tuple[float, str]:
    """The log's sample rate (Hz) and where it came from: ``rate``, the file, or both agreeing."""
    if given is None:
        if stored is None:
            raise SpecError(
                f"{names.rate} (the log's sample rate, Hz) is required with {names.path}: "
                f"{where} stores no {RATE_KEY}"
            )
        return stored, RATE_KEY
    if stored is not None and not math.isclose(given, stored, rel_tol=1e-9):
        raise SpecError(
            f"{names.rate} {given:g} Hz contradicts {where}, which stores {RATE_KEY} = "
            f"{stored:g} Hz; drop {names.rate}, or fix the file"
        )
    return given, names.rate


def _npy_column(
    data: np.ndarray, column: str | None, where: str, names: ArgumentNames
) -> tuple[np.ndarray, str]:
    if data.dtype.kind not in "iuf":
        raise SpecError(
            f"{where} holds {data.dtype} values; real numbers (integer or float) are required"
        )
    if data.ndim == 1 and column in (None, "0"):
        return data.astype(float), "0"
    if data.ndim == 2:
        if column is None:
            raise SpecError(
                f"{where} has {data.shape[1]} columns; choose one with {names.column} INDEX"
            )
        if not column.lstrip("-").isdigit() or not 0 <= int(column) < data.shape[1]:
            raise SpecError(
                f"{names.column} {column!r} does not exist in {where}: columns 0 to "
                f"{data.shape[1] - 1}"
            )
        return data[:, int(column)].astype(float), column
    raise SpecError(f"{where} holds an array of shape {data.shape}; expected (n,) or (n, columns)")


def _npz_column(
    archive, column: str | None, where: str, names: ArgumentNames
) -> tuple[np.ndarray, str]:
    # a scalar (fs_hz, ...) describes the record; only arrays are columns
    arrays = [name for name in archive.keys() if archive[name].ndim > 0]
    listed = ", ".join(arrays)
    key, _, index = (column or "").partition(":")
    if column is None:
        if len(arrays) != 1:
            raise SpecError(
                f"{where} holds {len(arrays)} arrays; choose one with {names.column} NAME "
                f"(NAME:INDEX for a column of a 2-D one); arrays: {listed}"
            )
        key = arrays[0]
    if key not in arrays:
        raise SpecError(f"{names.column} {column!r} does not exist in {where}; arrays: {listed}")
    if archive[key].ndim == 2 and not index:
        raise SpecError(
            f"{where}[{key}] has {archive[key].shape[1]} columns; choose one with "
            f"{names.column} {key}:INDEX"
        )
    values, picked = _npy_column(archive[key], index or None, f"{where}[{key}]", names)
    return values, key if archive[key].ndim == 1 else f"{key}:{picked}"


def _csv_column(path: Path, column: str | None, names: ArgumentNames) -> tuple[np.ndarray, str]:
    with path.open() as fh:
        header = fh.readline()
    delimiter = "," if "," in header else None
    headers = [h.strip() for h in header.split(delimiter)]
    if column is None:
        raise SpecError(
            f"{path}: choose a column with {names.column}; header: {', '.join(headers)}"
        )
    if column in headers:
        index = headers.index(column)
    elif column.isdigit() and int(column) < len(headers):
        index = int(column)
    else:
        listed = ", ".join(headers)
        raise SpecError(f"{names.column} {column!r} does not exist in {path}; header: {listed}")
    try:
        # every row must have the header's width: a ragged row is an error, not a skip
        table = np.genfromtxt(path, delimiter=delimiter, skip_header=1, invalid_raise=True)
    except ValueError as err:
        raise SpecError(f"{path}: not a rectangular table of numbers: {err}") from None
    # one column reads as a 1-D array of rows, one row as a 1-D array of columns
    table = table.reshape(-1, len(headers)) if table.ndim == 1 and len(headers) == 1 else table
    table = np.atleast_2d(table)
    if table.shape[1] != len(headers):
        raise SpecError(
            f"{path}: rows have {table.shape[1]} values, the header names {len(headers)} columns"
        )
    return table[:, index].astype(float), headers[index]


@dataclass(frozen=True)
class PresetRecord:
    """A simulated static record of a sensor preset (see :func:`simulate_preset`).

    Attributes
    ----------
    samples : ndarray, shape (n, 3)
        The part's output on its three axes (:data:`AXES`), SI units.
    rate : float
        Their sample rate, Hz: the part's output rate, or the simulation rate
        when the part has none.
    source : dict
        Where they came from (preset, description, duration_s, input_rate_hz,
        sample_rate_hz), JSON-ready.
    injected : dict of str to float
        The preset's coefficients in datasheet units
        (:func:`gimbal_sim.sensors.to_datasheet`), what a fit should recover.
    fit_tau_min : float or None
        s: the shortest τ to fit, :data:`FILTER_SETTLE` / bandwidth for a part
        with a low-pass (None without one).
    """

    samples: np.ndarray
    rate: float
    source: dict
    injected: dict[str, float]
    fit_tau_min: float | None


def simulate_preset(
    preset: str,
    *,
    duration: float,
    rng: np.random.Generator,
    sensor: str = "gyro",
    rate: float | None = None,
    names: ArgumentNames = PYTHON_NAMES,
) -> PresetRecord:
    """Simulate ``duration`` s of a shipped preset's gyro (or accelerometer) at rest.

    ``rate`` (Hz) is the simulation (physics) rate, by default the part's
    output rate, else :data:`DEFAULT_SIMULATION_RATE`; the record is at the
    part's output rate. All randomness comes from ``rng``.
    """
    require_choice(names.sensor, sensor, SENSORS)
    suite = load_preset(preset)
    spec = suite.gyro if sensor == "gyro" else suite.accelerometer
    has_output_rate = 0 < spec.output_rate < math.inf
    if rate is None:
        rate = spec.output_rate if has_output_rate else DEFAULT_SIMULATION_RATE
    require_positive(names.rate, rate)
    require_positive(names.duration, duration)
    samples = simulate_static(spec, rate, duration, rng)
    out_rate = spec.output_rate if has_output_rate else rate
    source = {
        "preset": preset,
        "description": suite.description,
        "duration_s": duration,
        "input_rate_hz": rate,
        "sample_rate_hz": out_rate,
    }
    # The part's low-pass lowers the white-noise Allan variance by about
    # 0.15/(bandwidth·τ) (measured on the 2nd-order Butterworth): from
    # FILTER_SETTLE/bandwidth on, that bias stays below N's own interval.
    tau_min = FILTER_SETTLE / spec.bandwidth if 0 < spec.bandwidth < math.inf else None
    return PresetRecord(samples, out_rate, source, to_datasheet(spec), tau_min)
