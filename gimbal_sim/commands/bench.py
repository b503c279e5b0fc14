"""``gimbal-sim bench``: cost per tick of each filter at batch 1 and 256, beside filterpy.

It also times a whole closed-loop tick of the shipped default scenario and
each of its stages (plant, sensors, filter, controller, carrier motion) at the
same batch sizes (``--no-loop`` skips them).

Every filter steps through the same pre-generated random measurements (a
cycle of 64 ticks, so that generating data is not timed). The fusion Kalman
filter is timed in its transient (every batch element of a different age, as
in a vector env with autoreset, the gains looked up in the already built
schedule, as in every episode after the first of a process) and after its
gain froze; "kalman: z only" is the part of its step
that reads z from the Measurement (the gyro and
``pair_angle_and_acceleration``), and "gain schedule" the one-off cost per
age of building the schedule (paid once per model and process, lazily, as the
oldest batch element ages). As a reference, ``filterpy.kalman.KalmanFilter``
on the same model (the same A, C, Q, R, one object per gimbal) is timed doing
``predict(); update(z)`` with z prepared beforehand; so is the same model split
into one filterpy object per axis (as the paper writes the filter); and
:class:`~gimbal_sim.filters.FilterPyAdapter` (the same objects behind the
Filter protocol) doing whole steps.

The Kalman model uses the paper's simulation noise (gyro 1 °/s, α_acc √5 °/s²
per sample at 1 kHz, d = 5 cm), given explicitly, so the benchmark needs no
sensor preset. A result is the median of ``--repeat`` timed blocks of
``--ticks`` ticks (filterpy: ``--filterpy-gimbal-ticks`` calls per block), on
whatever else the machine is running: read the ratios, not the digits.
Writes ``bench.json`` into ``--out`` and prints a table.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gimbal_sim.filters import (
    FILTERS,
    FilterPyAdapter,
    FusionKalmanFilter,
    FusionKalmanSpec,
    GainSchedule,
    make_filter,
)
from gimbal_sim.scenario import DEFAULT_SCENARIO, load_scenario
from gimbal_sim.signals import STANDARD_GRAVITY, Measurement, SensorGeometry
from gimbal_sim.validation import SpecError

DEG = math.pi / 180.0
DT = 1e-3
PAIR_DISTANCE = 0.05
CYCLE = 64
TARGET_RATIO_BATCH_1 = 3.0
TARGET_US_PER_GIMBAL_BATCH_256 = 0.5


def bench_kalman_spec() -> FusionKalmanSpec:
    """The paper's simulation noise (section 3.3) as explicit values; drifts slowly wandering."""
    member = math.sqrt(5.0 * DEG**2 * 2.0 * PAIR_DISTANCE**2)  # σ_a so that var α_acc = 5 (°/s²)²
    return FusionKalmanSpec(
        gyro_noise=1.0 * DEG,
        acceleration_noise=math.sqrt(5.0) * DEG,
        angle_noise=member / (math.sqrt(2.0) * STANDARD_GRAVITY),
        gyro_drift_noise=0.03 * DEG,
        accel_drift_noise=0.3 * DEG,
        initial_gyro_drift_std=0.5 * DEG,
        initial_accel_drift_std=1.0 * DEG,
    )


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="time each filter and the closed loop per tick at batch 1 and 256",
        description=__doc__.split("\n", 1)[0] + " Writes bench.json into --out.",
    )
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--batch", type=int, nargs="+", default=[1, 256], help="batch sizes")
    p.add_argument("--filters", nargs="+", default=list(FILTERS), help="filter names")
    p.add_argument("--ticks", type=int, default=2000, help="ticks per timed block")
    p.add_argument(
        "--filterpy-gimbal-ticks",
        type=int,
        default=20000,
        help="filterpy predict+update calls per timed block (ticks = this / batch)",
    )
    p.add_argument("--repeat", type=int, default=3, help="timed blocks per entry (median)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--no-loop",
        dest="loop",
        action="store_false",
        help="skip the closed-loop rows (a tick of the default scenario and its stages)",
    )
    p.set_defaults(handler=main)


def measurements(batch: int, rng: np.random.Generator) -> list[Measurement]:
    """CYCLE ticks of plausible random measurements for ``batch`` gimbals."""
    out = []
    for k in range(CYCLE):
        gyro = 0.01 + 0.02 * rng.standard_normal((batch, 3))
        pairs = 0.05 * rng.standard_normal((batch, 2, 2))
        out.append(
            Measurement(
                time=np.full(batch, k * DT),
                gyro=gyro,
                accel_pairs=pairs,
                encoder=np.zeros((batch, 2)),
            )
        )
    return out


def timed(run: Callable[[int], None], ticks: int, repeat: int) -> float:
    """Median seconds per tick of ``run(ticks)`` over ``repeat`` blocks."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        run(ticks)
        times.append((time.perf_counter() - start) / ticks)
    return statistics.median(times)


def stepper(filt, data: list[Measurement]) -> Callable[[int], None]:
    def run(ticks: int) -> None:
        for k in range(ticks):
            filt.step(data[k % CYCLE])

    return run


def entry(name: str, batch: int, regime: str, seconds: float, ticks: int) -> dict:
    print(
        f"  {name:16s} batch {batch:4d} {regime:15s} {seconds * 1e6:10.2f} µs/tick",
        file=sys.stderr,
    )
    return {
        "filter": name,
        "batch": batch,
        "regime": regime,
        "ticks": ticks,
        "us_per_tick": seconds * 1e6,
        "us_per_gimbal_tick": seconds * 1e6 / batch,
    }


def stagger(filt, batch: int, geometry, data) -> None:
    """Reset, then restart element b at tick b: afterwards all ages differ (untimed)."""
    filt.reset(batch, DT)
    for b in range(1, batch):
        filt.step(data[b % CYCLE])
        filt.reset(batch, DT, indices=np.array([b]))


def bench_filter(name: str, batch: int, data, geometry, spec, args) -> list[dict]:
    """Entries of one filter at one batch size (two for the Kalman filter)."""
    filt = FusionKalmanFilter(spec) if name == "kalman" else make_filter(name)
    filt.reset(batch, DT)
    out = []
    regime = "steady"
    if name == "kalman":
        # transient: a fresh, staggered start per block (every element of another age,
        # as in a vector env with autoreset); the gain schedule already built, as for
        # every episode after the first in a process (its build is timed apart)
        def transient(ticks: int) -> None:
            stagger(filt, batch, geometry, data)
            stepper(filt, data)(ticks)

        filt.schedule.ensure(args.ticks + batch)
        seconds = timed(transient, args.ticks, args.repeat)
        out.append(entry(name, batch, "transient", seconds, args.ticks))
        filt.reset(batch, DT)
        filt.schedule.ensure(10**9)  # to the freeze (the bench model has one), untimed
        stepper(filt, data)(filt.schedule.frozen_age + 1)
        regime = "frozen"
    stepper(filt, data)(CYCLE)
    seconds = timed(stepper(filt, data), args.ticks, args.repeat)
    out.append(entry(name, batch, regime, seconds, args.ticks))
    if name == "kalman":
        # the share of a step spent reading z (pair_angle_and_acceleration and the gyro)
        def assemble(ticks: int) -> None:
            for k in range(ticks):
                filt.layout.measurement_vector(data[k % CYCLE])

        seconds = timed(assemble, args.ticks, args.repeat)
        out.append(entry("kalman: z only", batch, "part of a step", seconds, args.ticks))
    return out


def bench_filterpy(batch: int, data, geometry, spec, args) -> list[dict]:
    """filterpy's KalmanFilter on the same model (z prepared), and the adapter's whole steps."""
    fusion = FusionKalmanFilter(spec)
    fusion.reset(batch, DT)
    zs = [fusion.layout.measurement_vector(m) for m in data]
    objects = [fusion.model.filterpy_filter() for _ in range(batch)]
    ticks = max(1, args.filterpy_gimbal_ticks // batch)

    def run(n: int) -> None:
        for k in range(n):
            z = zs[k % CYCLE]
            for b, obj in enumerate(objects):
                obj.predict()
                obj.update(z[b])

    seconds = timed(run, ticks, args.repeat)
    reference = entry("filterpy KF", batch, "predict+update", seconds, ticks)
    # the same model as the paper writes it, one filter per axis: two objects per gimbal
    per_axis = [axis_filters(fusion.model) for _ in range(batch)]
    rows = [[i for i, (a, _) in enumerate(fusion.model.measurements) if a == ax] for ax in (0, 1)]

    def run_per_axis(n: int) -> None:
        for k in range(n):
            z = zs[k % CYCLE]
            for b, pair in enumerate(per_axis):
                for obj, r in zip(pair, rows, strict=True):
                    obj.predict()
                    obj.update(z[b, r])

    seconds = timed(run_per_axis, ticks, args.repeat)
    split = entry("filterpy KF ×2", batch, "per axis", seconds, ticks)
    adapter = FilterPyAdapter(spec=spec)
    adapter.reset(batch, DT)
    seconds = timed(stepper(adapter, data), ticks, args.repeat)
    return [reference, split, entry("FilterPyAdapter", batch, "step", seconds, ticks)]


def axis_filters(model) -> list:
    """Two filterpy KalmanFilters, one per axis block of the block-diagonal ``model``."""
    from filterpy.kalman import KalmanFilter

    out = []
    for axis in (0, 1):
        s = [i for i, (a, _) in enumerate(model.states) if a == axis]
        r = [i for i, (a, _) in enumerate(model.measurements) if a == axis]
        kf = KalmanFilter(dim_x=len(s), dim_z=len(r))
        kf.F, kf.H = model.A[np.ix_(s, s)], model.C[np.ix_(r, s)]
        kf.Q, kf.R = model.Q[np.ix_(s, s)], model.R[np.ix_(r, r)]
        kf.x, kf.P = model.x0[s][:, None], model.P0[np.ix_(s, s)]
        out.append(kf)
    return out


def bench_schedule(geometry, spec) -> dict:
    """Cost per age of building the gain schedule (once per model and process)."""
    fusion = FusionKalmanFilter(spec)
    fusion.reset(1, DT)
    m = fusion.model
    ages = 4096

    def build(n: int) -> None:
        GainSchedule(m.A, m.C, m.Q, m.R, m.P0, spec.gain_tolerance).ensure(n - 1)

    return entry("gain schedule", 1, "build per age", timed(build, ages, 1), ages)


def bench_loop(batch: int, args: argparse.Namespace) -> list[dict]:
    """The closed loop of the shipped default scenario: a whole tick, then each stage.

    The Kalman filter's gain schedule is built beforehand for the ages timed,
    so the tick shows its steady cost (schedule lookups, before the freeze).
    """
    loop = load_scenario(DEFAULT_SCENARIO).build()
    loop.reset(batch, np.random.default_rng(args.seed))
    ticks = min(args.ticks, max(20, 20000 // batch))
    schedule = getattr(loop.filter, "schedule", None)
    if schedule is not None:
        schedule.ensure((args.repeat + 1) * ticks + 10)
    tick = loop.step()
    still = np.zeros((batch, 2))
    stages = {
        "loop tick": loop.step,
        "  plant step": lambda: loop.plant.step(still, loop.carrier.evaluate(loop.plant.time)),
        "  sensors": lambda: loop.sensors.step(tick.truth),
        "  filter": lambda: loop.filter.step(tick.measurement),
        "  controller": lambda: loop.controller.step(
            tick.command, tick.estimate, tick.measurement
        ),
        "  carrier motion": lambda: loop.carrier.evaluate(tick.truth.time),
    }
    rows = []
    for name, call in stages.items():

        def run(n: int, call: Callable[[], object] = call) -> None:
            for _ in range(n):
                call()

        rows.append(entry(name, batch, DEFAULT_SCENARIO, timed(run, ticks, args.repeat), ticks))
    return rows


def main(args: argparse.Namespace) -> int:
    for key in ("ticks", "repeat", "filterpy_gimbal_ticks"):
        if getattr(args, key) < 1:
            raise SpecError(f"--{key.replace('_', '-')} = {getattr(args, key)}; ≥ 1 is required")
    if any(b < 1 for b in args.batch):
        raise SpecError(f"--batch {args.batch}; whole numbers ≥ 1 are required")
    for name in args.filters:
        if name not in FILTERS:
            raise SpecError(f"--filters: {name!r} is not known; allowed: {', '.join(FILTERS)}")
    rng = np.random.default_rng(args.seed)
    geometry = SensorGeometry(np.array([PAIR_DISTANCE, PAIR_DISTANCE]))
    spec = bench_kalman_spec()
    rows: list[dict] = []
    for batch in args.batch:
        data = measurements(batch, rng)
        for name in args.filters:
            rows += bench_filter(name, batch, data, geometry, spec, args)
        rows += bench_filterpy(batch, data, geometry, spec, args)
        if args.loop:
            rows += bench_loop(batch, args)
    rows.append(bench_schedule(geometry, spec))
    summary = {
        "command": "gimbal-sim " + " ".join(sys.argv[1:]),
        "date": _dt.datetime.now().isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "processor": platform.processor(),
        "dt_s": DT,
        "kalman_model": "8 states, 5 measurements; paper simulation noise (bench_kalman_spec)",
        "results": rows,
        "ratios": ratios(rows),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(table(rows, summary["ratios"]))
    print(f"wrote {args.out}/bench.json", file=sys.stderr)
    return 0


def ratios(rows: list[dict]) -> dict:
    """filterpy's µs per gimbal-tick over the fusion filter's, per batch and regime; targets."""
    out: dict = {}
    references = (("filterpy KF", "filterpy"), ("filterpy KF ×2", "filterpy_per_axis"))
    for batch in sorted({r["batch"] for r in rows}):
        for name, label in references:
            ref = [r for r in rows if r["filter"] == name and r["batch"] == batch]
            for r in rows:
                if r["filter"] == "kalman" and r["batch"] == batch and ref:
                    ratio = ref[0]["us_per_gimbal_tick"] / r["us_per_gimbal_tick"]
                    out[f"{label}_over_kalman_{r['regime']}_batch_{batch}"] = ratio
    for regime in ("transient", "frozen"):
        key = f"filterpy_over_kalman_{regime}_batch_1"
        if key in out:
            out[f"target_batch_1_ratio_ge_3_{regime}"] = out[key] >= TARGET_RATIO_BATCH_1
        big = [
            r
            for r in rows
            if r["filter"] == "kalman" and r["batch"] == 256 and r["regime"] == regime
        ]
        if big:
            out[f"target_batch_256_lt_0.5us_{regime}"] = (
                big[0]["us_per_gimbal_tick"] < TARGET_US_PER_GIMBAL_BATCH_256
            )
    return out


def table(rows: list[dict], summary_ratios: dict) -> str:
    lines = [
        f"{'filter':18s} {'batch':>5s} {'regime':15s} {'µs/tick':>10s} {'µs/gimbal/tick':>15s}"
    ]
    for r in rows:
        lines.append(
            f"{r['filter']:18s} {r['batch']:5d} {r['regime']:15s} {r['us_per_tick']:10.2f} "
            f"{r['us_per_gimbal_tick']:15.3f}"
        )
    lines.append("")
    for key, value in summary_ratios.items():
        lines.append(
            f"{key:45s} {value:.2f}" if not isinstance(value, bool) else f"{key:45s} {value}"
        )
    return "\n".join(lines)
