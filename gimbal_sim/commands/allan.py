"""``gimbal-sim allan``: Allan analysis of a simulated preset or of a user's static log.

Simulated::

    gimbal-sim allan --preset mpu6050 --duration 7200 --fs 1000 --seed 0 --out DIR

simulates a static record of the preset's gyro (or ``--sensor accelerometer``;
:func:`gimbal_sim.allan.simulate_preset`), analyses its three axes and writes
``DIR/allan.json`` (injected and recovered coefficients side by side, in
datasheet units, with their confidence intervals at ``--confidence``;
:func:`gimbal_sim.allan.allan_report`) and ``DIR/allan.png``, and prints
:func:`gimbal_sim.allan.coefficient_table`.

A user's log::

    gimbal-sim allan --input log.csv --fs 1000 --column gx --units deg/s --out DIR

reads one column of a CSV, NPY or NPZ file (:func:`gimbal_sim.allan.read_log`,
whose docstring gives the formats and how the unit and the rate are found;
``--units`` and ``--fs`` may be left out only where the file states them),
calibrates it (:func:`gimbal_sim.allan.calibrate`) and also writes
``DIR/sensor.toml``, a sensor preset with the fitted terms that
:meth:`gimbal_sim.sensors.SensorSuiteSpec.from_toml` reads; the printed table
(:func:`gimbal_sim.allan.preset_table`) is what sensor.toml holds.

This module only parses the arguments, calls those functions and writes the files.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from gimbal_sim.allan import (
    AXES,
    COEFFICIENT_CONFIDENCE,
    LOG_UNITS,
    OUTLIER_ACTIONS,
    SENSORS,
    TAU_SPACINGS,
    ArgumentNames,
    allan_report,
    analyse,
    calibrate,
    calibration_report,
    calibration_summary,
    coefficient_table,
    plot_allan,
    plot_calibration,
    plot_title,
    preset_table,
    read_log,
    report_json,
    simulate_preset,
)
from gimbal_sim.commands.arguments import seed
from gimbal_sim.outputs import atomic_output_dir, output_dir
from gimbal_sim.validation import SpecError, require_positive

FLAGS = ArgumentNames(
    path="--input",
    column="--column",
    unit="--units",
    rate="--fs",
    sensor="--sensor",
    duration="--duration",
)
"""The errors of the log reader and the preset simulation name these flags."""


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
    units = "; ".join(f"{kind}: {', '.join(table)}" for kind, table in LOG_UNITS.items())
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
    if args.preset is None:
        return _calibrate(args)
    record = simulate_preset(
        args.preset,
        duration=args.duration,
        rng=np.random.default_rng(args.seed),
        sensor=args.sensor,
        rate=args.fs,
        names=FLAGS,
    )
    source = {**record.source, "seed": args.seed}
    terms = "QNBKR" if args.terms in (None, "five") else args.terms
    analyses = analyse(
        record.samples,
        record.rate,
        taus=args.taus,
        terms=terms,
        tau_range=_tau_range(args, record.fit_tau_min),
        confidence=args.confidence,
    )
    by_name = dict(zip(AXES, analyses, strict=True))
    report = allan_report(args.sensor, source, by_name, record.injected)
    with atomic_output_dir(args.out) as work:
        (work / "allan.json").write_text(report_json(report))
        title = plot_title(args.sensor, source)
        plot_allan(by_name, sensor=args.sensor, title=title, path=work / "allan.png")
    written = [args.out / "allan.json", args.out / "allan.png"]
    print(coefficient_table(args.sensor, source, by_name, record.injected))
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
    log = read_log(
        args.input,
        column=args.column,
        rate=args.fs,
        unit=args.units,
        sensor=args.sensor,
        names=FLAGS,
    )
    calibration = calibrate(
        log.samples,
        log.rate,
        sensor=args.sensor,
        terms=args.terms or "auto",
        taus=args.taus,
        tau_range=tau_range,
        confidence=args.confidence,
        outliers=args.outliers,
    )
    source = log.source()
    report = calibration_report(calibration, source)
    with atomic_output_dir(args.out) as work:
        (work / "allan.json").write_text(report_json(report))
        title = plot_title(args.sensor, source)
        plot_calibration(calibration, title=title, path=work / "allan.png")
        (work / "sensor.toml").write_text(calibration.preset_toml(source))
    print(preset_table(calibration, source))
    print(calibration_summary(calibration))
    written = [args.out / name for name in ("allan.json", "allan.png", "sensor.toml")]
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
