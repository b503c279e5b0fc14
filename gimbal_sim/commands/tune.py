"""``gimbal-sim tune``: tune a scenario's controller; results and a live journal in --out."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gimbal_sim.commands.arguments import count, seed
from gimbal_sim.limits import MAX_STEPS
from gimbal_sim.outputs import output_dir
from gimbal_sim.tuning.methods import METHODS
from gimbal_sim.tuning.optuna_method import SAMPLERS
from gimbal_sim.tuning.tune import MAX_BUDGET, MAX_METHOD_SEED, MAX_POPULATION, MAX_SEEDS
from gimbal_sim.validation import SpecError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "tune",
        help="tune the controller's parameters for the lowest cost on fixed seeds",
        description="Search the controller's tunable parameters (all by default) for the "
        "lowest cost (minus the mean episode return over --seeds seeds, the same for every "
        "candidate), a population at a time in one vector-env run. --out gets history.jsonl "
        "(appended as batches complete), best.json, tuned.toml (the scenario with the tuned "
        "controller: gimbal-sim run --scenario DIR/tuned.toml) and convergence.png.",
    )
    p.add_argument(
        "scenario",
        nargs="?",
        help="an environment id (Sway, gimbal_sim/Sway-v0), a scenario name or a TOML path",
    )
    p.add_argument("--controller", help="controller name or dotted path (replaces the scenario's)")
    p.add_argument("--filter", help="filter name (replaces the scenario's)")
    p.add_argument("--sensors", help="sensor preset name (replaces the scenario's)")
    p.add_argument("--method", default="cma", choices=METHODS, help="search method")
    p.add_argument("--sampler", default="tpe", choices=SAMPLERS, help="Optuna's sampler")
    p.add_argument(
        "--budget", type=count(1, MAX_BUDGET), default=200, help="candidate evaluations"
    )
    p.add_argument("--seeds", type=count(1, MAX_SEEDS), default=2, help="evaluation seeds 0..N-1")
    p.add_argument(
        "--seed", type=seed(MAX_METHOD_SEED), default=0, help="seed of the method's draws"
    )
    p.add_argument(
        "--population",
        type=count(2, MAX_POPULATION),
        help="candidates per batch (default: 4 + 3 ln P, P parameters)",
    )
    p.add_argument(
        "--steps", type=count(1, MAX_STEPS), help="episode length in steps (the scenario's)"
    )
    p.add_argument(
        "--space",
        action="append",
        metavar="NAME[=LOW:HIGH]",
        help="search only this parameter, optionally within these bounds (repeatable)",
    )
    p.add_argument(
        "--constraint",
        action="append",
        default=[],
        metavar="QUANTITY[.AXIS]>=BOUND",
        help="a constraint on the tuned loop: gain_margin_db>=6, phase_margin_deg>=45, "
        "peak_sensitivity_db<=6, crossover_hz, bandwidth_hz, torque_rms_nm<=0.2, "
        "torque_peak_nm (repeatable; margins need gimbal-sim[control])",
    )
    p.add_argument("--ray", metavar="ADDRESS", help="run batches on Ray: auto, or HOST:PORT")
    p.add_argument("--out", type=Path, help="output folder (default: a new runs/tune-... one)")
    p.add_argument("--resume", type=Path, metavar="DIR", help="continue the run journalled in DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=main)


def parse_space(entries: list[str] | None) -> dict[str, Any] | None:
    """``["kp_azimuth=0.1:5", "ki_azimuth"]`` → ``{"kp_azimuth": (0.1, 5.0),
    "ki_azimuth": None}`` (None: the controller's bounds)."""
    if not entries:
        return None
    space: dict[str, Any] = {}
    for entry in entries:
        name, _, bounds = entry.partition("=")
        if not bounds:
            space[name] = None
            continue
        low, sep, high = bounds.partition(":")
        try:
            space[name] = (float(low), float(high))
        except ValueError:
            sep = ""
        if not sep:
            raise SpecError(f"--space {entry!r}; allowed: NAME or NAME=LOW:HIGH (numbers)")
    return space


def main(args: argparse.Namespace) -> int:
    from gimbal_sim.tuning import resume, tune

    progress = not args.quiet
    if args.resume is not None:
        if args.scenario is not None or args.out is not None:
            raise SpecError(
                "--resume DIR takes its settings from DIR's journal; give no scenario and no --out"
            )
        result = resume(args.resume, ray=args.ray, progress=progress)
    else:
        if args.scenario is None:
            raise SpecError("a scenario is required (e.g. gimbal-sim tune Sway), or --resume DIR")
        overrides = {
            k: v
            for k, v in (
                ("controller", args.controller),
                ("filter", args.filter),
                ("sensors", args.sensors),
            )
            if v is not None
        }
        result = tune(
            args.scenario,
            space=parse_space(args.space),
            method=args.method,
            budget=args.budget,
            seeds=args.seeds,
            seed=args.seed,
            out=output_dir(args.out, "tune"),
            population=args.population,
            sampler=args.sampler,
            max_episode_steps=args.steps,
            ray=args.ray,
            progress=progress,
            constraints=args.constraint,
            **overrides,
        )
    print(
        f"cost before tuning {result.initial_cost:.6g}, tuned {result.cost:.6g} "
        f"({result.improvement:.3g}× lower, {result.evaluations} evaluations)"
    )
    for name, value in result.parameters.items():
        print(f"  {name:24s} {value:.6g}  (was {result.initial_parameters[name]:.6g})")
    for row in (result.constraints or {}).get("checks", []):
        print(f"  {row['constraint']:24s} {row['axis']}: linear {row['linear']}, measured "
              f"{row.get('measured', '—')}")  # fmt: skip
    print(
        f"wrote {result.folder}/best.json, tuned.toml, convergence.png, history.jsonl",
        file=sys.stderr,
    )
    return 0
