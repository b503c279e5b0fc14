"""Replay of a recorded carrier motion from a CSV file, through a cubic spline."""

from __future__ import annotations

import csv
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np
from scipy.interpolate import CubicSpline

from gimbal_sim import units
from gimbal_sim.profiles.base import CHANNEL_KINDS, Component, ComponentSpec
from gimbal_sim.profiles.kernels import SPLINE
from gimbal_sim.validation import SpecError, spec_from_mapping

_CSV_UNITS: dict[str, tuple[str, ...]] = {
    # column → the units (gimbal_sim.units names) its header may name; a bare
    # name means the first, SI. Rate channels are commands, never recorded.
    "time": ("s", "ms"),
    "length": ("m", "mm"),
    "angle": ("rad", "deg"),
}
_CSV_COLUMN = re.compile(r"([a-z]+)(?:_([a-z]+)|\s*\(\s*([a-z]+)\s*\))?")


def _spellings(column: str) -> str:
    names = ["time"] if column == "time" else [c for c, k in CHANNEL_KINDS.items() if k == column]
    allowed = _CSV_UNITS[column]
    return f"{', '.join(names)} with no unit ({allowed[0]}) or " + ", ".join(
        f"_{unit}" for unit in allowed
    )


_CSV_ALLOWED = (
    "; ".join(map(_spellings, _CSV_UNITS))
    + "; a unit may also be written in parentheses, e.g. 'roll (deg)'"
)


def _csv_column(path: Path, name: str) -> tuple[str, float]:
    """(channel or "time", factor to SI) of a CSV header cell."""
    match = _CSV_COLUMN.fullmatch(name.strip())
    if match is not None:
        base, unit = match.group(1), match.group(2) or match.group(3) or ""
        allowed = _CSV_UNITS.get("time" if base == "time" else CHANNEL_KINDS.get(base, ""), ())
        if allowed and (not unit or unit in allowed):
            return base, units.factor(unit or allowed[0])
    raise SpecError(f"{path}: column {name!r} is not recognised; allowed: {_CSV_ALLOWED}")


@dataclass(frozen=True)
class CsvReplaySpec(ComponentSpec):
    """Replay of a recorded carrier motion from a CSV file.

    The file has a header row and one row per sample. The first column is
    the time (``time`` or ``time_s`` in s, ``time_ms`` in ms), strictly
    increasing; the others are any of x, y, z, roll, pitch, yaw, each with
    its unit in the name (``roll_deg``, ``roll_rad`` or ``roll`` = rad;
    ``x_mm``, ``x_m`` or ``x`` = m; or ``roll (deg)``). Unknown or repeated
    columns, rows with missing or non-finite values (reported with their
    count and line numbers) and non-increasing time are refused; nothing is
    dropped. The file is read and checked when the spec is built.

    The file's first time is the profile's time 0. Between samples the
    position is the not-a-knot cubic spline through them
    (:class:`scipy.interpolate.CubicSpline`), velocity and acceleration its
    analytic derivatives, so the samples are reproduced exactly at their
    times. Outside the recording the first or last sample is held, with
    v = a = 0.

    Attributes
    ----------
    path : str or Path
        The CSV file; a relative path is relative to the working directory
        (or, through :func:`~gimbal_sim.profiles.make_profile`, to its ``base_dir``).
    channels : tuple of str
        The channels in the file, in column order (read from the header).
    time, values : ndarray
        The samples in SI, time shifted to start at 0, shapes (N,), (N, n).
    """

    path: str | Path
    channels: tuple[str, ...] = field(init=False)
    time: np.ndarray = field(init=False, repr=False, compare=False)
    values: np.ndarray = field(init=False, repr=False, compare=False)
    type: ClassVar[str] = "csv"

    def __post_init__(self) -> None:
        path = Path(self.path)
        try:
            with path.open(newline="", encoding="utf-8") as handle:
                reader = csv.reader(handle)
                header = next(reader, None)
                rows = [(reader.line_num, row) for row in reader]
        except OSError as err:
            raise SpecError(f"path = {str(path)!r} cannot be read: {err.strerror}") from None
        except UnicodeDecodeError as err:
            raise SpecError(
                f"path = {str(path)!r} is not UTF-8 text ({err.reason} at byte {err.start})"
            ) from None
        if not header:
            raise SpecError(f"{path}: the file is empty; a header row is required")
        columns = [_csv_column(path, name) for name in header]
        names = [name for name, _ in columns]
        if names[0] != "time" or names.count("time") > 1:
            raise SpecError(f"{path}: the first column, and only it, must be the time")
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated or len(names) < 2:
            raise SpecError(
                f"{path}: columns {header!r} repeat {repeated} or have no channel; "
                "give each channel once"
            )
        data = np.full((len(rows), len(names)), np.nan)
        for i, (line, row) in enumerate(rows):
            if row and len(row) != len(names):
                raise SpecError(
                    f"{path}: line {line} has {len(row)} fields; the header has {len(names)}"
                )
            for j, cell in enumerate(row):
                try:
                    data[i, j] = float(cell)
                except ValueError:
                    pass  # left NaN and reported below with the other bad rows
        bad = np.flatnonzero(~np.all(np.isfinite(data), axis=1))
        if bad.size:
            lines = ", ".join(str(rows[i][0]) for i in bad[:10])
            more = ", ..." if bad.size > 10 else ""
            raise SpecError(
                f"{path}: {bad.size} row(s) with missing, non-numeric or non-finite values, "
                f"at line(s) {lines}{more}; every row needs a finite value in every column"
            )
        if len(rows) < 2:
            raise SpecError(f"{path}: {len(rows)} data row(s); at least 2 are required")
        data *= np.array([factor for _, factor in columns])
        steps = np.diff(data[:, 0])
        if np.any(steps <= 0):
            i = int(np.argmax(steps <= 0))
            later, earlier = float(data[i + 1, 0]), float(data[i, 0])
            raise SpecError(
                f"{path}: time is not strictly increasing: line {rows[i + 1][0]} "
                f"(time {later!r} s) follows line {rows[i][0]} (time {earlier!r} s)"
            )
        object.__setattr__(self, "channels", tuple(names[1:]))
        object.__setattr__(self, "time", data[:, 0] - data[0, 0])
        object.__setattr__(self, "values", data[:, 1:])

    @classmethod
    def from_mapping(
        cls, items: Mapping[str, Any], context: str = "", base_dir: str | Path | None = None
    ) -> Self:
        """The spec from ``path``, relative to ``base_dir`` when given."""
        fields = dict(items)
        if base_dir is not None and "path" in fields:
            fields["path"] = Path(base_dir) / Path(fields["path"])
        return spec_from_mapping(cls, fields, context)

    def build(self) -> Component:
        return _replay(self)


def _replay(spec: CsvReplaySpec) -> Component:
    """The not-a-knot cubic spline through the samples, as the spline kernel's parameters
    (:mod:`gimbal_sim.profiles.kernels`): N, n, the times, the coefficients, the last sample."""
    spline = CubicSpline(spec.time, spec.values, axis=0)
    points, n = spec.values.shape
    head = np.array([points, n], dtype=float)
    return Component(
        SPLINE, np.concatenate([head, spec.time, spline.c.reshape(-1), spec.values[-1]])
    )
