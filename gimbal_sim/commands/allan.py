"""``gimbal-sim allan``: Allan analysis of a simulated preset or of a user's static log.

Simulated::

    gimbal-sim allan --preset mpu6050 --duration 7200 --fs 1000 --seed 0 --out DIR

simulates a static record of the preset's gyro (or ``--sensor accelerometer``),
analyses its three axes and writes ``DIR/allan.json`` (injected and recovered
coefficients side by side, in datasheet units) and ``DIR/allan.png``.

Each recovered coefficient comes with a confidence interval (``--confidence``,
default 0.95; :func:`gimbal_sim.allan.coefficient_intervals`): in allan.json
``recovered_low`` and ``recovered_high`` (null = no upper limit),
``interval_kind`` ("two-sided", "upper limit" with low = 0, or "not fitted"),
``interval_dof`` (equivalent degrees of freedom of a two-sided term) and, for a
preset, ``injected_inside``; a table of them is printed.

A user's log::

    gimbal-sim allan --input log.csv --fs 1000 --column gx --units deg/s --out DIR

analyses one column of a CSV (header row of names), NPY (1-D, or 2-D with an
integer ``--column``) or NPZ (``--column NAME`` or ``NAME:INDEX``; without
``--column`` its only array) file, and also writes ``DIR/sensor.toml``, a
sensor preset with the fitted terms (their intervals in comments) that
:meth:`gimbal_sim.sensors.SensorSuiteSpec.from_toml` reads; the printed table
is what sensor.toml holds.

Nothing about a log is assumed. Its unit is ``--units``, or the one its
column's name states as a suffix: ``gyro_deg_per_s``, ``gx_rad_per_s``,
``accel_g``, ``az_m_per_s2`` (a CSV header name or an NPZ array name; the
suffixes are the units listed under ``--units``); a log whose column states
no unit needs ``--units``, and one that contradicts ``--units`` is refused.
Its sample rate is ``--fs``, or the scalar ``fs_hz`` an NPZ stores (Hz);
with both, they must agree. allan.json's ``source`` says where each came
from.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from gimbal_sim.allan import (
    COEFFICIENT_CONFIDENCE,
    NOT_FITTED,
    SENSORS,
    TAU_SPACINGS,
    UPPER_LIMIT,
    AllanAnalysis,
    AllanIntervals,
    analyse,
    plot_allan,
)
from gimbal_sim.allan.calibration import OUTLIER_ACTIONS, Calibration, calibrate
from gimbal_sim.allan.plot import plot_calibration
from gimbal_sim.commands.arguments import seed
from gimbal_sim.outputs import atomic_output_dir, output_dir
from gimbal_sim.sensors import DATASHEET_OUTPUT_KEYS, load_preset, simulate_static, to_datasheet
from gimbal_sim.sensors.datasheet import datasheet_values
from gimbal_sim.sensors.spec import ALLAN_TERMS
from gimbal_sim.units import factor, parse_unit
from gimbal_sim.validation import SpecError, require_positive

UNITS = {
    "gyro": ("rad_per_s", "deg_per_s", "dps", "deg_per_h"),
    "accelerometer": ("m_per_s2", "g", "mg"),
}
"""Units (names of :data:`gimbal_sim.units.UNITS`) a log may be in, per sensor kind; none is
assumed (see the module docstring). :func:`gimbal_sim.units.parse_unit` also takes the slash
spellings."""

AXES = ("x", "y", "z")

RATE_KEY = "fs_hz"
"""The scalar an NPZ log may store its sample rate (Hz) under; --fs is then optional."""

FILTER_SETTLE = 40.0
"""Fit a part with a low-pass from τ = FILTER_SETTLE / bandwidth on (s·Hz)."""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "allan",
        help="Allan analysis of a simulated sensor preset or of a static log",
        description=__doc__.split("\n\n")[0],
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--preset", help="simulate this shipped sensor preset (e.g. mpu6050)")
    source.add_argument("--input", type=Path, help="a static log: .csv, .npy or .npz")
    parser.add_argument(
        "--sensor",
        choices=sorted(SENSORS),
        default="gyro",
        help="which sensor of the preset to simulate, or what the log holds",
    )
    parser.add_argument("--duration", type=float, default=7200.0, help="s (with --preset)")
    parser.add_argument(
        "--fs",
        type=float,
        help="Hz: the input (physics) rate with --preset (default: the "
        "part's output rate, else 1000), the log's sample rate with --input (required "
        "unless an NPZ stores fs_hz)",
    )
    parser.add_argument("--seed", type=seed(), default=0, help="random seed (with --preset)")
    parser.add_argument("--column", help="column of the log: CSV header name or index, ...")
    units = "; ".join(f"{kind}: {', '.join(table)}" for kind, table in UNITS.items())
    parser.add_argument(
        "--units",
        help=f"unit of the log ({units}; or deg/s, m/s^2, ...); required unless the "
        "column's name ends in one (gyro_deg_per_s)",
    )
    parser.add_argument(
        "--taus",
        choices=TAU_SPACINGS,
        default="octave",
        help="averaging times τ = m/fs: octave (m = 1, 2, 4, ...), decade (1, 2, 4, 10, 20, "
        "40, ...) or all (every m)",
    )
    parser.add_argument(
        "--terms",
        help="terms to fit: 'auto' (the five plus the Gauss–Markov terms, sinusoids and "
        "bandwidth the record supports; default with --input), 'five' (QNBKR, default with "
        "--preset) or letters, e.g. NBK",
    )
    parser.add_argument(
        "--outliers",
        choices=OUTLIER_ACTIONS,
        default="keep",
        help="with --input: samples beyond 10 robust scales are always reported; 'remove' "
        "replaces them by interpolation before the analysis",
    )
    parser.add_argument(
        "--fit-tau-min",
        type=float,
        help="s: fit only τ ≥ this (default: all, or 40/bandwidth "
        "for a preset whose part has a low-pass)",
    )
    parser.add_argument("--fit-tau-max", type=float, help="s: fit only τ ≤ this")
    parser.add_argument(
        "--confidence",
        type=float,
        default=COEFFICIENT_CONFIDENCE,
        help="level of the coefficient intervals",
    )
    parser.add_argument(
        "--out", type=Path, help="output folder (default: a new runs/allan-... one)"
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Analyse, then write allan.json and allan.png (and sensor.toml for a log)."""
    if not 0 < args.confidence < 1:
        raise SpecError(f"--confidence {args.confidence!r} is outside the allowed range (0, 1)")
    args.out = output_dir(args.out, "allan")
    if args.preset is not None:
        samples, fs, source, injected, tau_min = _simulate(args)
        names = AXES
    else:
        return _calibrate(args)
    terms = "QNBKR" if args.terms in (None, "five") else args.terms
    analyses = analyse(
        samples,
        fs,
        taus=args.taus,
        terms=terms,
        tau_range=_tau_range(args, tau_min),
        confidence=args.confidence,
    )
    by_name = dict(zip(names, analyses, strict=True))
    report = _report(args.sensor, source, injected, by_name)
    text = json.dumps(_json_safe(report), indent=2, allow_nan=False)
    title = f"{args.sensor} Allan deviation: {source.get('preset') or source['input']}"
    with atomic_output_dir(args.out) as work:
        (work / "allan.json").write_text(text + "\n")
        plot_allan(by_name, sensor=args.sensor, title=title, path=work / "allan.png")
    written = [args.out / "allan.json", args.out / "allan.png"]
    print(_table(args.sensor, source, injected, by_name))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _tau_range(args: argparse.Namespace, tau_min: float | None):
    for flag, value in (("--fit-tau-min", args.fit_tau_min), ("--fit-tau-max", args.fit_tau_max)):
        if value is not None:
            require_positive(flag, value)
    if (
        args.fit_tau_min is not None
        and args.fit_tau_max is not None
        and args.fit_tau_min >= args.fit_tau_max
    ):
        raise SpecError(
            f"--fit-tau-min {args.fit_tau_min} s is not below --fit-tau-max {args.fit_tau_max} s"
        )
    tau_min = args.fit_tau_min if args.fit_tau_min is not None else tau_min
    if tau_min is None and args.fit_tau_max is None:
        return None
    high = math.inf if args.fit_tau_max is None else args.fit_tau_max
    return (0.0 if tau_min is None else tau_min, high)


def _calibrate(args: argparse.Namespace) -> int:
    """A log: outliers, the five-term and the selected fit, allan.json/png and sensor.toml."""
    tau_range = _tau_range(args, None)
    samples, fs, source = _load_log(args)
    terms = args.terms or "auto"
    calibration = calibrate(
        samples,
        fs,
        sensor=args.sensor,
        terms=terms,
        taus=args.taus,
        tau_range=tau_range,
        confidence=args.confidence,
        outliers=args.outliers,
    )
    by_name = {source["column"]: calibration.analysis}
    report = _report(args.sensor, source, None, by_name)
    report["outliers"] = {
        "action": args.outliers,
        **calibration.outliers.report(fs),
    }
    report["preset_terms"] = calibration.preset_terms()  # what sensor.toml holds
    report["checked_tau_max_s"] = float(calibration.analysis.taus[calibration.checked][-1])
    report["model_over_measured"] = {"five": calibration.worst("five")}
    if calibration.selected is not None:
        fit = calibration.selected
        report["model_over_measured"]["selected"] = calibration.worst("selected")
        report["selected"] = {
            "terms": fit.model.term_names(),
            "bandwidth_fitted": fit.model.bandwidth > 0,
            "chi2": fit.chi2,
            "points": fit.points,
            "parameters": fit.parameters,
            "selection": [step.as_dict() for step in fit.selection],
            "reproduction": calibration.reproduction.as_dict(),
            **calibration.model_datasheet(),
        }
        low, high = calibration.band(0.95)
        report["record_band_95"] = {
            "tau_s": calibration.analysis.taus[calibration.checked].tolist(),
            "low": low.tolist(),
            "high": high.tolist(),
        }
    text = json.dumps(_json_safe(report), indent=2, allow_nan=False)
    title = f"{args.sensor} Allan deviation: {source['input']} [{source['column']}]"
    with atomic_output_dir(args.out) as work:
        (work / "allan.json").write_text(text + "\n")
        plot_calibration(calibration, title=title, path=work / "allan.png")
        (work / "sensor.toml").write_text(calibration.preset_toml(source))
    print(_preset_table(calibration, source))
    for which, worst in report["model_over_measured"].items():
        print(
            f"{which} fit: model/measured {worst['lowest']:.3f} to {worst['highest']:.3f} "
            f"at octave τ ≤ {report['checked_tau_max_s']:.4g} s"
        )
    if calibration.selected is not None:
        bound = calibration.reproduction.bound
        if bound is not None:
            print(
                f"selected fit held within ×{bound:g} of the record "
                f"(Δχ² {calibration.reproduction.delta_chi2:.2f} ≤ "
                f"{calibration.reproduction.threshold:.2f})"
            )
    print(f"outliers: {calibration.outliers.indices.size} ({args.outliers})")
    written = [args.out / name for name in ("allan.json", "allan.png", "sensor.toml")]
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _simulate(args: argparse.Namespace):
    suite = load_preset(args.preset)
    spec = suite.gyro if args.sensor == "gyro" else suite.accelerometer
    fs = args.fs
    if fs is None:
        fs = spec.output_rate if 0 < spec.output_rate < math.inf else 1000.0
    require_positive("--fs", fs)
    require_positive("--duration", args.duration)
    samples = simulate_static(spec, fs, args.duration, np.random.default_rng(args.seed))
    out_rate = spec.output_rate if 0 < spec.output_rate < math.inf else fs
    source = {
        "preset": args.preset,
        "description": suite.description,
        "duration_s": args.duration,
        "input_rate_hz": fs,
        "sample_rate_hz": out_rate,
        "seed": args.seed,
    }
    # The part's low-pass lowers the white-noise Allan variance by about
    # 0.15/(bandwidth·τ) (measured on the 2nd-order Butterworth): from
    # FILTER_SETTLE/bandwidth on, that bias stays below N's own interval.
    tau_min = FILTER_SETTLE / spec.bandwidth if 0 < spec.bandwidth < math.inf else None
    return samples, out_rate, source, to_datasheet(spec), tau_min


def _load_log(args: argparse.Namespace):
    if args.fs is not None:
        require_positive("--fs", args.fs)
    allowed = UNITS[args.sensor]
    if args.units is not None:
        parse_unit(args.units, allowed, key=f"--units (a {args.sensor} unit)")
    path = args.input
    if not path.is_file():
        raise SpecError(f"--input {str(path)!r} does not exist")
    suffix = path.suffix.lower()
    if suffix in (".npy", ".npz"):
        try:
            # never unpickle a user's file: a pickle can run code
            loaded = np.load(path, allow_pickle=False)
            if suffix == ".npz":
                with loaded:
                    values, column = _npz_column(loaded, args.column, str(path))
                    stored_fs = _npz_rate(loaded, str(path))
            else:
                values, column = _npy_column(loaded, args.column, str(path))
                stored_fs = None
        except SpecError:
            raise
        except ValueError as err:
            raise SpecError(
                f"--input {str(path)!r} is not a plain numeric {suffix} file ({err})"
            ) from None
    elif suffix in (".csv", ".txt"):
        values, column = _csv_column(path, args.column)
        stored_fs = None
    else:
        raise SpecError(f"--input {str(path)!r}: unknown file type; use .csv, .npy or .npz")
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
    unit, unit_from = _log_unit(args, column, str(path))
    fs, fs_from = _log_rate(args.fs, stored_fs, str(path))
    source = {
        "input": str(path),
        "column": column,
        "units": unit,
        "units_from": unit_from,
        "sample_rate_hz": fs,
        "sample_rate_from": fs_from,
    }
    return values * factor(unit), fs, source


def _stated_unit(column: str, sensor: str) -> str | None:
    """The unit a column's name states by its suffix (``gyro_deg_per_s:2`` → ``deg_per_s``).

    The suffix is one of :data:`UNITS` for the sensor kind, after an underscore
    (``accel_g``, ``gx_rad_per_s``); the longest match wins, so ``_mg`` is not read as
    ``_g``. None when the name states no unit.
    """
    name = column.partition(":")[0]
    stated = [u for u in UNITS[sensor] if name.endswith(f"_{u}")]
    return max(stated, key=len) if stated else None


def _log_unit(args: argparse.Namespace, column: str, where: str) -> tuple[str, str]:
    """The log's unit and where it came from: --units, the column's name, or both agreeing."""
    allowed = UNITS[args.sensor]
    stated = _stated_unit(column, args.sensor)
    if args.units is None:
        other = [k for k in UNITS if k != args.sensor and _stated_unit(column, k)]
        if stated is None and other:
            raise SpecError(
                f"{where} column {column!r} states {_stated_unit(column, other[0])}, "
                f"an {other[0]} unit; add --sensor {other[0]}"
            )
        if stated is None:
            raise SpecError(
                f"--units is required: {where} column {column!r} does not state its unit "
                f"(a name ending in _<unit>, e.g. gyro_deg_per_s); allowed: {', '.join(allowed)}"
            )
        return stated, "column name"
    given = parse_unit(args.units, allowed, key=f"--units (a {args.sensor} unit)")
    if stated is not None and factor(stated) != factor(given):
        raise SpecError(
            f"--units {args.units} contradicts {where}: its column {column!r} states {stated}; "
            "drop --units, or give the unit the column is in"
        )
    return given, "--units"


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


def _log_rate(given: float | None, stored: float | None, where: str) -> tuple[float, str]:
    """The log's sample rate (Hz) and where it came from: --fs, the file, or both agreeing."""
    if given is None:
        if stored is None:
            raise SpecError(
                f"--fs (the log's sample rate, Hz) is required with --input: {where} stores "
                f"no {RATE_KEY}"
            )
        return stored, RATE_KEY
    if stored is not None and not math.isclose(given, stored, rel_tol=1e-9):
        raise SpecError(
            f"--fs {given:g} Hz contradicts {where}, which stores {RATE_KEY} = {stored:g} Hz; "
            "drop --fs, or fix the file"
        )
    return given, "--fs"


def _npy_column(data: np.ndarray, column: str | None, where: str):
    if data.dtype.kind not in "iuf":
        raise SpecError(
            f"{where} holds {data.dtype} values; real numbers (integer or float) are required"
        )
    if data.ndim == 1 and column in (None, "0"):
        return data.astype(float), "0"
    if data.ndim == 2:
        if column is None:
            raise SpecError(f"{where} has {data.shape[1]} columns; choose one with --column INDEX")
        if not column.lstrip("-").isdigit() or not 0 <= int(column) < data.shape[1]:
            raise SpecError(
                f"--column {column!r} does not exist in {where}: columns 0 to {data.shape[1] - 1}"
            )
        return data[:, int(column)].astype(float), column
    raise SpecError(f"{where} holds an array of shape {data.shape}; expected (n,) or (n, columns)")


def _npz_column(archive, column: str | None, where: str):
    # a scalar (fs_hz, ...) describes the record; only arrays are columns
    names = [name for name in archive.keys() if archive[name].ndim > 0]
    arrays = ", ".join(names)
    key, _, index = (column or "").partition(":")
    if column is None:
        if len(names) != 1:
            raise SpecError(
                f"{where} holds {len(names)} arrays; choose one with --column NAME "
                f"(NAME:INDEX for a column of a 2-D one); arrays: {arrays}"
            )
        key = names[0]
    if key not in names:
        raise SpecError(f"--column {column!r} does not exist in {where}; arrays: {arrays}")
    if archive[key].ndim == 2 and not index:
        raise SpecError(
            f"{where}[{key}] has {archive[key].shape[1]} columns; choose one with "
            f"--column {key}:INDEX"
        )
    values, picked = _npy_column(archive[key], index or None, f"{where}[{key}]")
    return values, key if archive[key].ndim == 1 else f"{key}:{picked}"


def _csv_column(path: Path, column: str | None):
    with path.open() as fh:
        header = fh.readline()
    delimiter = "," if "," in header else None
    names = [h.strip() for h in header.split(delimiter)]
    if column is None:
        raise SpecError(f"{path}: choose a column with --column; header: {', '.join(names)}")
    if column in names:
        index = names.index(column)
    elif column.isdigit() and int(column) < len(names):
        index = int(column)
    else:
        listed = ", ".join(names)
        raise SpecError(f"--column {column!r} does not exist in {path}; header: {listed}")
    try:
        # every row must have the header's width: a ragged row is an error, not a skip
        table = np.genfromtxt(path, delimiter=delimiter, skip_header=1, invalid_raise=True)
    except ValueError as err:
        raise SpecError(f"{path}: not a rectangular table of numbers: {err}") from None
    # one column reads as a 1-D array of rows, one row as a 1-D array of columns
    table = table.reshape(-1, len(names)) if table.ndim == 1 and len(names) == 1 else table
    table = np.atleast_2d(table)
    if table.shape[1] != len(names):
        raise SpecError(
            f"{path}: rows have {table.shape[1]} values, the header names {len(names)} columns"
        )
    return table[:, index].astype(float), names[index]


def _report(sensor: str, source: dict, injected: dict | None, by_name: dict[str, AllanAnalysis]):
    first = next(iter(by_name.values()))
    recovered = {name: a.fit.datasheet(sensor) for name, a in by_name.items()}
    report = {
        "sensor": sensor,
        "source": source,
        "fit_tau_range_s": list(first.tau_range),
        "injected": injected,
        "recovered": recovered,
        "slope_readings": {name: a.readings.datasheet(sensor) for name, a in by_name.items()},
    }
    if injected is not None:
        report["recovered_over_injected"] = {
            name: {key: _ratio(values[key], value) for key, value in injected.items()}
            for name, values in recovered.items()
        }
    keys = DATASHEET_OUTPUT_KEYS[SENSORS[sensor]]
    report["confidence_level"] = first.intervals.confidence
    report["recovered_low"] = {n: a.intervals.low.datasheet(sensor) for n, a in by_name.items()}
    report["recovered_high"] = {n: a.intervals.high.datasheet(sensor) for n, a in by_name.items()}
    report["interval_kind"] = {
        name: dict(zip(keys, a.intervals.kinds, strict=True)) for name, a in by_name.items()
    }
    report["interval_dof"] = {
        name: dict(zip(keys, a.intervals.dof, strict=True)) for name, a in by_name.items()
    }
    if injected is not None:
        report["injected_inside"] = {
            name: _inside(a.intervals, sensor, injected) for name, a in by_name.items()
        }
    curve = {"taus_s": first.taus.tolist()}
    for name, a in by_name.items():
        curve[name] = {key: getattr(a, key).tolist() for key in ("adev", "low", "high", "edf")}
    report["curve"] = curve
    report["curve_units"] = "SI (rad/s for a gyro, m/s^2 for an accelerometer)"
    return report


def _inside(intervals: AllanIntervals, sensor: str, injected: dict) -> dict[str, bool]:
    """For each injected datasheet value, whether the interval holds it."""
    low, high = intervals.low.datasheet(sensor), intervals.high.datasheet(sensor)
    return {key: bool(low[key] <= value <= high[key]) for key, value in injected.items()}


def _interval_text(kind: str, low: float, high: float) -> str:
    if kind == NOT_FITTED:
        return "not fitted (held at 0)"
    if kind == UPPER_LIMIT:
        return f"≤ {high:.4g}" if math.isfinite(high) else "no upper limit"
    return f"[{low:.4g}, {high:.4g}]"


def _table(
    sensor: str,
    source: dict,
    injected: dict | None,
    by_name: dict[str, AllanAnalysis],
) -> str:
    """The recovered coefficients and their intervals (and the injected ones), one row each."""
    first = next(iter(by_name.values()))
    level = f"{100 * first.intervals.confidence:.4g} %"
    what = source.get("preset") or source["input"]
    lines = [
        f"{sensor} Allan coefficients (five-term fit) of {what}, {level} confidence intervals:"
    ]
    columns = ["axis", "coefficient", *(["injected"] if injected else []), "recovered"]
    columns += ["interval", *(["inside"] if injected else [])]
    rows = []
    keys = DATASHEET_OUTPUT_KEYS[SENSORS[sensor]]
    for name, a in by_name.items():
        value = a.fit.datasheet(sensor)
        low, high = a.intervals.low.datasheet(sensor), a.intervals.high.datasheet(sensor)
        inside = _inside(a.intervals, sensor, injected) if injected else {}
        for key, kind in zip(keys, a.intervals.kinds, strict=True):
            row = [name, key, *([f"{injected[key]:.4g}"] if injected else [])]
            row += [f"{value[key]:.4g}", _interval_text(kind, low[key], high[key])]
            rows.append(row + (["yes" if inside[key] else "NO"] if injected else []))
    widths = [max(len(r[i]) for r in [columns, *rows]) for i in range(len(columns))]
    for row in [columns, *rows]:
        lines.append("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)))
    return "\n".join(line.rstrip() for line in lines)


def _preset_table(calibration: Calibration, source: dict) -> str:
    """What sensor.toml holds, one row per value in datasheet units, with its interval.

    The intervals are the selected fit's (or the five-term fit's, without one); a
    coefficient written as 0 says why (not in the model, or negligible: below
    :data:`~gimbal_sim.allan.calibration.NEGLIGIBLE` of the Allan variance at every τ).
    """
    sensor, a, fit = calibration.sensor, calibration.analysis, calibration.selected
    written = datasheet_values(SENSORS[sensor], calibration.preset_five().as_tuple())
    level = f"{100 * a.intervals.confidence:.4g} %"
    what = "selected fit" if fit is not None else "five-term fit"
    terms = ", ".join(calibration.preset_terms()) or "none"
    lines = [
        f"{sensor} preset written to sensor.toml from {source['input']} [{source['column']}] "
        f"({what}; terms {terms}), {level} confidence intervals:"
    ]
    rows = []
    if fit is None:
        low, high = a.intervals.low.datasheet(sensor), a.intervals.high.datasheet(sensor)
        kinds = dict(zip(written, a.intervals.kinds, strict=True))
        fitted = a.fit.datasheet(sensor)
        intervals = {k: _interval_text(kinds[k], low[k], high[k]) for k in written}
    else:
        table = calibration.model_datasheet()
        fitted = {k: v["value"] for k, v in table["five"].items()}
        intervals = {k: f"[{v['low']:.4g}, {v['high']:.4g}]" for k, v in table["five"].items()}
    for (key, value), letter in zip(written.items(), ALLAN_TERMS, strict=True):
        if value:
            rows.append([letter, key, f"{value:.4g}", intervals[key]])
        else:
            why = "negligible, written as 0" if fitted[key] else "not in the model"
            rows.append([letter, key, "0", why])
    if fit is not None:
        for i, term in enumerate(table["gauss_markov"]):
            rows += _extra_rows(f"GM{i + 1}", term)
        for j, term in enumerate(table["sinusoids"]):
            rows += _extra_rows(f"S{j + 1}", term)
        if table["bandwidth_hz"]:
            low, high = table["bandwidth_hz_interval"]
            rows.append(
                ["", "bandwidth_hz", f"{table['bandwidth_hz']:.4g}", f"[{low:.4g}, {high:.4g}]"]
            )
    columns = ["term", "key", "value", "interval"]
    widths = [max(len(r[i]) for r in [columns, *rows]) for i in range(len(columns))]
    for row in [columns, *rows]:
        lines.append("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)))
    return "\n".join(line.rstrip() for line in lines)


def _extra_rows(name: str, term: dict) -> list[list[str]]:
    """Rows of a Gauss–Markov or sinusoid term: each value beside its ``*_interval``."""
    rows = []
    for key, value in term.items():
        if not key.endswith("_interval"):
            low, high = term[f"{key}_interval"]
            rows.append([name, key, f"{value:.4g}", f"[{low:.4g}, {high:.4g}]"])
    return rows


def _json_safe(value):
    """``value`` with NaN and ±inf (not JSON) replaced by None."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _ratio(recovered: float, injected: float) -> float | None:
    """recovered/injected, or None where nothing was injected."""
    return recovered / injected if injected else None
