"""``gimbal-sim run``: one closed-loop run, written as metrics JSON, NPZ record and a PNG."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from gimbal_sim.analysis.metrics import loop_metrics
from gimbal_sim.analysis.plots import plot_run
from gimbal_sim.analysis.video import check_video_path
from gimbal_sim.analysis.video import record as record_video
from gimbal_sim.commands.arguments import count, seed
from gimbal_sim.env.gimbal_env import GimbalEnv
from gimbal_sim.limits import MAX_BATCH, MAX_DURATION, run_ticks
from gimbal_sim.loop import Record
from gimbal_sim.outputs import atomic_output_dir, output_dir
from gimbal_sim.scenario.loader import DEFAULT_SCENARIO, Scenario, load_scenario
from gimbal_sim.scenario.stage_tables import describe_stage
from gimbal_sim.validation import SpecError, require_range

DEFAULT_SETTLE = 0.5
"""Seconds at the start of a run that the metrics leave out, unless --settle says otherwise."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run the closed loop and write metrics, a record and a time plot",
        description="Run B gimbals in closed loop for a scenario (shipped name or TOML file) and "
        "write metrics.json, record.npz and timeplot.png into --out.",
    )
    p.add_argument("--scenario", default=DEFAULT_SCENARIO, help="shipped name or TOML path")
    p.add_argument("--duration", type=float, help="seconds (default: the scenario's)")
    p.add_argument(
        "--disturbance",
        help="carrier motion: the name of a shipped scenario, or a TOML file, whose "
        "[[carrier]] tables replace the scenario's",
    )
    p.add_argument("--sensors", help="sensor preset name (replaces the scenario's)")
    p.add_argument("--filter", help="filter name (replaces the scenario's)")
    p.add_argument("--controller", help="controller name (replaces the scenario's)")
    p.add_argument("--batch", type=count(1, MAX_BATCH), default=1, help="gimbals side by side")
    p.add_argument("--seed", type=seed(), default=0, help="random seed")
    p.add_argument(
        "--settle", type=float, help=f"s excluded from metrics (default: {DEFAULT_SETTLE})"
    )
    p.add_argument("--out", type=Path, help="output folder (default: a new runs/run-... folder)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--fused",
        action="store_true",
        help="compiled ticks (the scenario's fused = true)",
    )
    p.add_argument(
        "--video",
        type=Path,
        metavar="FILE",
        help="also record the scenario as a video (FILE.mp4 or FILE.gif; in --out unless "
        "absolute): one gimbal, reset with --seed, for the same duration; it draws its noise "
        "as gimbal_sim.env.GimbalEnv does (needs gimbal-sim[video])",
    )
    p.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    # everything that can be checked is checked before any folder is made
    batch, seed = args.batch, args.seed
    # a default the user never typed is named as one in any message about it
    settle = DEFAULT_SETTLE if args.settle is None else args.settle
    settle_key = "--settle" if args.settle is not None else "--settle (default)"
    require_range("--settle", settle, 0.0, MAX_DURATION)
    out = output_dir(args.out, "run")
    scenario = load_scenario(args.scenario)
    if args.disturbance is not None:
        scenario = scenario.with_stages(carrier=load_scenario(args.disturbance).carrier)
    scenario = scenario.with_stages(
        sensors=args.sensors, filter=args.filter, controller=args.controller
    )
    if args.fused:
        scenario = dataclasses.replace(scenario, fused=True)
    duration = scenario.duration if args.duration is None else args.duration
    require_range("--duration", duration, 0.0, MAX_DURATION, low_open=True)
    if settle >= duration:
        length = (
            f"--duration {duration} s"
            if args.duration is not None
            else f"the scenario's duration ({duration} s; set it with --duration)"
        )
        given = (
            f"--settle {settle} s" if args.settle is not None else f"--settle (default {settle} s)"
        )
        raise SpecError(f"{length} must exceed {given}, the time the metrics leave out")
    if args.video is not None:
        check_video_path(args.video)  # before the run, not after it
    loop = scenario.build()
    run_ticks(duration, loop.dt, batch, settle=settle, prefix="--", settle_key=settle_key)
    with atomic_output_dir(out) as work:
        record = loop.run(duration, batch, np.random.default_rng(seed), progress=not args.quiet)
        write_results(
            work, scenario, record, duration=duration, batch=batch, seed=seed, settle=settle
        )
        if args.video is not None:
            # the environment's gimbal draws from its own stream: the same
            # scenario and seed, not gimbal 0 of the record (see --help)
            with GimbalEnv(scenario=scenario, render_mode="rgb_array") as env:
                video = record_video(
                    env,
                    seconds=duration,
                    path=args.video if args.video.is_absolute() else work / args.video,
                    seed=seed,
                    progress=not args.quiet,
                )
    if args.video is not None:
        shown = video if args.video.is_absolute() else out / args.video
        print(f"wrote {shown}", file=sys.stderr)
    print(f"wrote {out}/metrics.json, record.npz, timeplot.png", file=sys.stderr)
    return 0


def write_results(
    out: Path,
    scenario: Scenario,
    record: Record,
    *,
    duration: float,
    batch: int,
    seed: int,
    settle: float,
) -> None:
    """Write metrics.json, record.npz and timeplot.png into ``out`` and print the metrics."""
    metrics = loop_metrics(record, settle=settle)
    summary = {
        "scenario": scenario.name,
        "description": scenario.description,
        "duration_s": duration,
        "batch": batch,
        "seed": seed,
        "settle_s": settle,
        "stages": {
            key: describe_stage(getattr(scenario, key))
            for key in ("sensors", "filter", "controller", "carrier", "command")
        },
        "metrics": metrics,
    }
    (out / "metrics.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    record.save(out / "record.npz")
    notes = [
        f"{axis} {key} undefined: {reason}"
        for key, reasons in metrics["undefined"].items()
        for axis, reason in reasons.items()
    ] + [f"{axis}: {note}" for axis, note in metrics["notes"].items()]
    plot_run(record, out / "timeplot.png", title=scenario.summary(), notes=notes)
    for key in (
        "los_rate_rms_deg_per_s",
        "angle_error_variance_deg2",
        "isolation_db",
        "pointing_drift_deg_per_s",
    ):
        values = ", ".join(
            f"{axis} {'— (see below)' if v is None else f'{v:.4g}'}"
            for axis, v in metrics[key].items()
        )
        print(f"{key:28s} {values}")
    for note in notes:
        print(f"note: {note}")
