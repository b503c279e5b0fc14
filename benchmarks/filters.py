"""The filter rows: cost per tick of each filter at each batch size, beside filterpy.

Every filter is built by :func:`~gimbal_sim.filters.make_filter` (or its
constructor) and driven by ``reset`` and ``step``, through the same
pre-generated random measurements (a cycle of :data:`CYCLE` ticks, so that
generating data is not timed).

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
sensor preset. filterpy's blocks are ``--filterpy-gimbal-ticks`` calls long.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

import numpy as np

from benchmarks.timing import entry, timed
from gimbal_sim.filters import (
    FilterPyAdapter,
    FusionKalmanFilter,
    FusionKalmanSpec,
    FusionLayout,
    FusionModel,
    ScheduleCache,
    make_filter,
    measurement_at,
)
from gimbal_sim.signals import Measurement
from gimbal_sim.stages import Filter
from gimbal_sim.testing import synthetic_record
from gimbal_sim.units import DEG, STANDARD_GRAVITY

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


def measurements(batch: int, rng: np.random.Generator) -> list[Measurement]:
    """CYCLE ticks of plausible random measurements for ``batch`` gimbals
    (:func:`~gimbal_sim.testing.synthetic_record`), each tick's arrays contiguous as the
    sensors hand them to a filter (a tick of the record is a view striding over its ticks)."""
    record = synthetic_record(rng, batch, CYCLE, DT)
    ticks = (measurement_at(record, k) for k in range(CYCLE))
    return [
        Measurement(m.time.copy(), m.gyro.copy(), m.accel_pairs.copy(), m.encoder.copy())
        for m in ticks
    ]


def stepper(filt: Filter, data: list[Measurement]) -> Callable[[int], None]:
    """``run(ticks)``: ``filt`` stepped ``ticks`` times through the cycle of ``data``."""

    def run(ticks: int) -> None:
        for k in range(ticks):
            filt.step(data[k % CYCLE])

    return run


def stagger(filt: Filter, batch: int, data: list[Measurement]) -> None:
    """Reset, then restart element b at tick b: afterwards all ages differ (untimed)."""
    filt.reset(batch, DT)
    for b in range(1, batch):
        filt.step(data[b % CYCLE])
        filt.reset(batch, DT, indices=np.array([b]))


def bench_filter(
    name: str,
    batch: int,
    data: list[Measurement],
    spec: FusionKalmanSpec,
    layout: FusionLayout,
    args: argparse.Namespace,
) -> list[dict]:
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
    batch: int,
    data: list[Measurement],
    spec: FusionKalmanSpec,
    model: FusionModel,
    layout: FusionLayout,
    args: argparse.Namespace,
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


def bench_first_reset(spec: FusionKalmanSpec, args: argparse.Namespace) -> dict:
    """A new filter's first full reset on a cache of its own: the up-front cost of a model."""

    def first_resets(n: int) -> None:
        for _ in range(n):
            FusionKalmanFilter(spec, schedules=ScheduleCache()).reset(1, DT)

    seconds = timed(first_resets, RESETS, args.repeat)
    return entry("kalman: reset", 1, "new model", seconds, RESETS)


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
