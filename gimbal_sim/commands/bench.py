"""``gimbal-sim bench``: cost per tick of each filter at batch 1 and 256, beside filterpy.

It also times a whole closed-loop tick of the shipped default scenario and
each of its stages (plant, sensors, filter, controller, carrier motion), then
every shipped sensor preset, controller type and scenario profile as a stage
of its own (:mod:`~gimbal_sim.commands.bench_stages`), at the same batch
sizes (``--no-loop`` skips them); and the environment against the physics
floors (:mod:`~gimbal_sim.commands.bench_env`; ``--no-env`` skips it).

Every stage is timed through its public interface only: filters are built
by :func:`~gimbal_sim.filters.make_filter` (or their constructors) and driven
by ``reset`` and ``step``, the closed loop by its ``step`` and each stage's
own ``step`` or ``evaluate``. Every filter steps through the same
pre-generated random measurements (a cycle of 64 ticks, so that generating
data is not timed).

The fusion Kalman filter is timed in its transient (every batch element of a
different age, as in a vector env with autoreset) and after its gain froze.
Its gain schedule is built lazily as the oldest element ages and shared by
the filters of one model (:data:`~gimbal_sim.filters.SHARED_SCHEDULES`): an
untimed transient block first builds it for the ages the timed blocks reach,
as in every episode after the first of a process, and the frozen regime is
reached by stepping :data:`FREEZE_TICKS` ticks untimed. "kalman: z only" is
the part of its step that reads z from the Measurement
(:meth:`~gimbal_sim.filters.FusionLayout.measurement_vector`: the gyro and
``pair_angle_and_acceleration``). "kalman: reset" is a new filter's first
full reset on a :class:`~gimbal_sim.filters.ScheduleCache` of its own, as for
a model new to the process (its µs/tick is per reset): deriving and checking
the model, the DARE and the first 64 ages of the schedule. The rest of the
schedule is built during the first episode's steps (about 20 µs per age until
the freeze), which the public interface cannot time apart from the steps.

As a reference, ``filterpy.kalman.KalmanFilter`` on the same model
(:func:`~gimbal_sim.filters.fusion_model`: the same A, C, Q, R, one object
per gimbal) is timed doing ``predict(); update(z)`` with z prepared
beforehand; so is the same model split into one filterpy object per axis (as
the paper writes the filter); and :class:`~gimbal_sim.filters.FilterPyAdapter`
(the same objects behind the Filter protocol) doing whole steps.

The Kalman model uses the paper's simulation noise (gyro 1 °/s, α_acc √5 °/s²
per sample at 1 kHz, d = 5 cm), given explicitly, so the benchmark needs no
sensor preset. A result is the median of ``--repeat`` timed blocks of
``--ticks`` ticks (filterpy: ``--filterpy-gimbal-ticks`` calls per block), on
whatever else the machine is running: read the ratios, not the digits.
Writes ``bench.json`` (timings in µs, and filterpy's time over the fusion
filter's) into ``--out`` and prints a table.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import platform
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gimbal_sim.commands.arguments import count, seed
from gimbal_sim.commands.bench_env import env_rows, env_text
from gimbal_sim.commands.bench_stages import bench_stages
from gimbal_sim.commands.bench_timing import entry, text_table, timed
from gimbal_sim.filters import (
    FILTERS,
    FilterPyAdapter,
    FusionKalmanFilter,
    FusionKalmanSpec,
    FusionLayout,
    FusionModel,
    ScheduleCache,
    fusion_model,
    make_filter,
)
from gimbal_sim.limits import MAX_BATCH, MAX_STEPS
from gimbal_sim.outputs import atomic_output_dir, output_dir
from gimbal_sim.scenario.loader import DEFAULT_SCENARIO, load_scenario
from gimbal_sim.signals import NOMINAL_GEOMETRY, Measurement
from gimbal_sim.units import DEG, STANDARD_GRAVITY
from gimbal_sim.validation import SpecError

DT = 1e-3
PAIR_DISTANCE = 0.05
"""The paper's d (m), that of :data:`~gimbal_sim.signals.NOMINAL_GEOMETRY` too."""
CYCLE = 64
FREEZE_TICKS = 20000
"""Ticks after a full reset by which the bench model's gain has frozen (it does at age 12 288)."""
RESETS = 10
"""First resets per timed block."""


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
        description=__doc__.split("\n", 1)[0] + " Writes bench.json into --out (default: a new "
        "runs/bench-... folder).",
    )
    p.add_argument("--out", type=Path, help="output folder (default: a new runs/bench-... one)")
    p.add_argument(
        "--batch", type=count(1, MAX_BATCH), nargs="+", default=[1, 256], help="batch sizes"
    )
    p.add_argument("--filters", nargs="+", default=list(FILTERS), help="filter names")
    p.add_argument("--ticks", type=count(1, MAX_STEPS), default=2000, help="ticks per timed block")
    p.add_argument(
        "--filterpy-gimbal-ticks",
        type=count(1, MAX_STEPS),
        default=20000,
        help="filterpy predict+update calls per timed block (ticks = this / batch)",
    )
    p.add_argument(
        "--repeat", type=count(1, MAX_STEPS), default=3, help="timed blocks per entry (median)"
    )
    p.add_argument(
        "--seed",
        type=seed(),
        default=0,
        help="seed of the timed inputs: the random measurements and the loop noise",
    )
    p.add_argument(
        "--no-loop",
        dest="loop",
        action="store_false",
        help="skip the closed-loop rows (a tick of the default scenario and its stages)",
    )
    p.add_argument(
        "--no-env",
        dest="env",
        action="store_false",
        help="skip the environment rows (env.step, vector envs, physics floors, memory)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="short blocks and small batches: a smoke run that writes every field",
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


def stepper(filt, data: list[Measurement]) -> Callable[[int], None]:
    def run(ticks: int) -> None:
        for k in range(ticks):
            filt.step(data[k % CYCLE])

    return run


def stagger(filt, batch: int, data) -> None:
    """Reset, then restart element b at tick b: afterwards all ages differ (untimed)."""
    filt.reset(batch, DT)
    for b in range(1, batch):
        filt.step(data[b % CYCLE])
        filt.reset(batch, DT, indices=np.array([b]))


def bench_filter(name: str, batch: int, data, spec, layout: FusionLayout, args) -> list[dict]:
    """Entries of one filter at one batch size (three for the Kalman filter)."""
    filt = make_filter(spec if name == "kalman" else name)
    filt.reset(batch, DT)
    out = []
    regime = "steady"
    if name == "kalman":
        # transient: a fresh, staggered start per block (every element of another age,
        # as in a vector env with autoreset); the first, untimed block builds the gain
        # schedule for the ages the others reach, as for every episode after the first
        def transient(ticks: int) -> None:
            stagger(filt, batch, data)
            stepper(filt, data)(ticks)

        transient(args.ticks)
        seconds = timed(transient, args.ticks, args.repeat)
        out.append(entry(name, batch, "transient", seconds, args.ticks))
        filt.reset(batch, DT)
        stepper(filt, data)(FREEZE_TICKS)
        regime = "frozen"
    stepper(filt, data)(CYCLE)
    seconds = timed(stepper(filt, data), args.ticks, args.repeat)
    out.append(entry(name, batch, regime, seconds, args.ticks))
    if name == "kalman":
        # the share of a step spent reading z (pair_angle_and_acceleration and the gyro)
        def assemble(ticks: int) -> None:
            for k in range(ticks):
                layout.measurement_vector(data[k % CYCLE])

        seconds = timed(assemble, args.ticks, args.repeat)
        out.append(entry("kalman: z only", batch, "part of a step", seconds, args.ticks))
    return out


def bench_filterpy(
    batch: int, data, spec, model: FusionModel, layout: FusionLayout, args
) -> list[dict]:
    """filterpy's KalmanFilter on the same model (z prepared), and the adapter's whole steps."""
    zs = [layout.measurement_vector(m) for m in data]
    objects = [model.filterpy_filter() for _ in range(batch)]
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
    per_axis = [axis_filters(model) for _ in range(batch)]
    rows = [[i for i, (a, _) in enumerate(model.measurements) if a == ax] for ax in (0, 1)]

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


def axis_filters(model: FusionModel) -> list:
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


def bench_first_reset(spec, args) -> dict:
    """A new filter's first full reset on a cache of its own: the up-front cost of a model."""

    def first_resets(n: int) -> None:
        for _ in range(n):
            FusionKalmanFilter(spec, schedules=ScheduleCache()).reset(1, DT)

    seconds = timed(first_resets, RESETS, args.repeat)
    return entry("kalman: reset", 1, "new model", seconds, RESETS)


def bench_loop(batch: int, args: argparse.Namespace) -> list[dict]:
    """The closed loop of the shipped default scenario: a whole tick, then each stage.

    The filter is first stepped untimed for as many ticks as the timed rows
    step it, then the loop is reset: a lazily built table (the Kalman gain
    schedule, kept across full resets) is then ready, so the rows show the
    steady cost of an episode after the first.
    """
    loop = load_scenario(DEFAULT_SCENARIO).build()
    ticks = min(args.ticks, max(20, 20000 // batch))
    loop.reset(batch, np.random.default_rng(args.seed))
    warm = loop.step().measurement
    for _ in range(2 * args.repeat * ticks + 1):  # "loop tick" and "  filter" both step it
        loop.filter.step(warm)
    loop.reset(batch, np.random.default_rng(args.seed))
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
    for name in args.filters:
        if name not in FILTERS:
            raise SpecError(f"--filters: {name!r} is not known; allowed: {', '.join(FILTERS)}")
    args.out = output_dir(args.out, "bench")
    if args.quick:
        args.ticks, args.repeat = min(args.ticks, 50), 1
        args.batch, args.filterpy_gimbal_ticks = [1, 16], min(args.filterpy_gimbal_ticks, 200)
    rng = np.random.default_rng(args.seed)
    spec = bench_kalman_spec()
    # the model and z layout of FusionKalmanFilter(spec), for the filterpy reference
    model = fusion_model(spec, DT, NOMINAL_GEOMETRY)
    layout = FusionLayout(model, NOMINAL_GEOMETRY)
    rows: list[dict] = []
    for batch in args.batch:
        data = measurements(batch, rng)
        for name in args.filters:
            rows += bench_filter(name, batch, data, spec, layout, args)
        rows += bench_filterpy(batch, data, spec, model, layout, args)
        if args.loop:
            rows += bench_loop(batch, args)
            rows += bench_stages(batch, args)
    rows.append(bench_first_reset(spec, args))
    env_table, env_summary = env_rows(args.quick, args.repeat) if args.env else ([], {})
    summary = {
        "command": "gimbal-sim " + " ".join(sys.argv[1:]),
        "date": _dt.datetime.now().isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "processor": platform.processor(),
        "dt_s": DT,
        "kalman_model": (
            f"{len(model.states)} states, {len(model.measurements)} measurements; "
            "paper simulation noise (bench_kalman_spec)"
        ),
        "results": rows,
        "ratios": ratios(rows),
        "env": {"results": env_table, **env_summary},
    }
    with atomic_output_dir(args.out) as work:
        (work / "bench.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(table(rows, summary["ratios"]))
    if env_table:
        print(env_text(env_table, env_summary))
    print(f"wrote {args.out}/bench.json", file=sys.stderr)
    return 0


def ratios(rows: list[dict]) -> dict:
    """filterpy's µs per gimbal-tick over the fusion filter's, per batch and regime."""
    out: dict = {}
    references = (("filterpy KF", "filterpy"), ("filterpy KF ×2", "filterpy_per_axis"))
    for batch in sorted({r["batch"] for r in rows}):
        for name, label in references:
            ref = [r for r in rows if r["filter"] == name and r["batch"] == batch]
            for r in rows:
                if r["filter"] == "kalman" and r["batch"] == batch and ref:
                    ratio = ref[0]["us_per_gimbal_tick"] / r["us_per_gimbal_tick"]
                    out[f"{label}_over_kalman_{r['regime']}_batch_{batch}"] = ratio
    return out


def table(rows: list[dict], summary_ratios: dict) -> str:
    columns = [
        ("filter", "filter", "18s"),
        ("batch", "batch", "5d"),
        ("regime", "regime", "15s"),
        ("us_per_tick", "µs/tick", "10.2f"),
        ("us_per_gimbal_tick", "µs/gimbal/tick", "15.3f"),
    ]
    return "\n".join(text_table(columns, rows, summary_ratios))
