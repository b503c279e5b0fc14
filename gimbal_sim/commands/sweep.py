"""``gimbal-sim sweep``: a grid or random sample over scenario keys; a table and plots."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gimbal_sim.commands.arguments import count, key_value, seed, toml_value
from gimbal_sim.limits import MAX_POINTS, MAX_STEPS
from gimbal_sim.outputs import output_dir
from gimbal_sim.validation import SpecError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a grid or random sample of scenario variations and tabulate their metrics",
        description="Vary dotted keys of a scenario (carrier.0.frequency_hz, "
        "plant.parameters.friction, sensors, filter, controller, ...) and the seed; write "
        "results.csv (and results.parquet with pyarrow), isolation.png (when a *frequency_hz "
        "key is swept: simulated points beside the linear single-axis model) and sweep.json. "
        "Points differing only in seed run as one batch.",
    )
    p.add_argument("scenario", help="an environment id (Sway), a scenario name or a TOML path")
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="grid values of a key (TOML values: 0.5,1,2 or [0.01,0.02],[0,0]); repeatable",
    )
    p.add_argument(
        "--random",
        action="append",
        default=[],
        metavar="KEY=LOW:HIGH",
        help="uniform random values of a key, --samples of them; repeatable",
    )
    p.add_argument(
        "--samples", type=count(1, MAX_POINTS), help="random draws (required with --random)"
    )
    p.add_argument("--seed", type=seed(), default=0, help="seed of the random draws")
    p.add_argument(
        "--steps", type=count(2, MAX_STEPS), help="run length in steps (the scenario's)"
    )
    p.add_argument("--settle", type=float, default=0.5, help="s excluded from metrics")
    p.add_argument("--ray", metavar="ADDRESS", help="run batches on Ray: auto, or HOST:PORT")
    p.add_argument("--out", type=Path, help="output folder (default: a new runs/sweep-... one)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=main)


def split_values(text: str) -> list[str]:
    """``"0.5,[1,2],x"`` → ``["0.5", "[1,2]", "x"]``: commas outside brackets separate."""
    parts, depth, current = [], 0, ""
    for char in text:
        depth += (char == "[") - (char == "]")
        if char == "," and depth == 0:
            parts.append(current)
            current = ""
        else:
            current += char
    return [*parts, current]


def main(args: argparse.Namespace) -> int:
    from gimbal_sim.analysis.sweep import run_sweep, sweep_points

    grid = {}
    for entry in args.grid:
        key, values = key_value(entry, "--grid")
        grid[key] = [toml_value(v) for v in split_values(values)]
    random = {}
    for entry in args.random:
        key, bounds = key_value(entry, "--random")
        low, sep, high = bounds.partition(":")
        value = (toml_value(low), toml_value(high))
        if not sep or not all(isinstance(v, int | float) for v in value):
            raise SpecError(f"--random {entry!r}; allowed: KEY=LOW:HIGH (numbers)")
        random[key] = value
    if random and args.samples is None:
        raise SpecError("--random needs --samples N, the number of random draws (N ≥ 1)")
    if args.samples is not None and not random:
        raise SpecError(f"--samples {args.samples} draws only --random keys; none is given")
    points = sweep_points(grid, random, args.samples or 0, args.seed)
    out = output_dir(args.out, "sweep")
    result = run_sweep(
        args.scenario, points, args.steps, args.settle, out, args.ray, progress=not args.quiet
    )
    print(f"{len(result.rows)} point(s); wrote {out}/results.csv", file=sys.stderr)
    return 0
