"""The whole benchmark run: every row, ``bench.json`` and the printed tables.

``python -m benchmarks [options]`` (:func:`main`) and ``gimbal-sim bench
[options]`` both parse their options with
:func:`gimbal_sim.commands.bench.add_arguments` and end in :func:`run`.
Filters at each ``--batch`` (:mod:`.filters`), the closed loop and the
stages (:mod:`.stages`; ``--no-loop`` skips them), then the environment
against the physics floors (:mod:`.environments`; ``--no-env`` skips it).
Writes ``bench.json`` (timings in µs, and filterpy's time over the fusion
filter's) into ``--out`` and prints the tables; each row is printed to
stderr as it is measured.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import platform
import shlex
import sys
from collections.abc import Sequence

import numpy as np

from benchmarks.environments import env_rows, env_text
from benchmarks.filters import (
    DT,
    bench_filter,
    bench_filterpy,
    bench_first_reset,
    bench_kalman_spec,
    measurements,
    ratios,
)
from benchmarks.stages import bench_loop, bench_stages
from benchmarks.timing import text_table
from gimbal_sim.filters import FILTERS, FusionLayout, fusion_model
from gimbal_sim.outputs import atomic_output_dir, output_dir
from gimbal_sim.signals import NOMINAL_GEOMETRY
from gimbal_sim.validation import SpecError


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmarks [options]``: ``gimbal-sim bench [options]``, with its exit
    statuses and one-line errors (:mod:`gimbal_sim.cli`)."""
    from gimbal_sim.cli import main as cli_main

    return cli_main(["bench", *(sys.argv[1:] if argv is None else argv)])


def run(args: argparse.Namespace) -> int:
    """Time every row ``args`` asks for; write ``bench.json`` into ``args.out``; print."""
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
        "command": shlex.join(sys.orig_argv),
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


def table(rows: list[dict], summary_ratios: dict) -> str:
    """The filter, loop and stage rows and the filterpy ratios as a printed table."""
    columns = [
        ("filter", "filter", "18s"),
        ("batch", "batch", "5d"),
        ("regime", "regime", "15s"),
        ("us_per_tick", "µs/tick", "10.2f"),
        ("us_per_gimbal_tick", "µs/gimbal/tick", "15.3f"),
    ]
    return "\n".join(text_table(columns, rows, summary_ratios))
