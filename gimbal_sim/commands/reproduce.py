"""``gimbal-sim reproduce``: the paper's experiments, figures, its numbers beside ours.

::

    gimbal-sim reproduce [--quick] [--only STUDY ...] [--out DIR] [--seed N]
                         [--set STUDY.KEY=VALUE ...]

writes into DIR one PNG per figure, ``summary.json`` (every number, the
configuration: package versions, seed, presets, every chosen parameter) and
``summary.md`` (the table). Studies: allan, static, dynamic, response,
closed_loop, disturbance, gyro_error (see :mod:`gimbal_sim.reproduce`).
``--set`` gives a study a value the paper lost, e.g. ``--set
disturbance.amplitude_deg=1.0`` or ``--set static.flp_order=16``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gimbal_sim.commands.arguments import seed
from gimbal_sim.outputs import output_dir
from gimbal_sim.reproduce import STUDIES, parse_parameter, reproduce


def add_arguments(parser: argparse.ArgumentParser, *, only: bool = True) -> None:
    """The options shared by the subcommand and the experiment scripts."""
    parser.add_argument(
        "--out", type=Path, help="output folder (default: a new runs/reproduce-... one)"
    )
    parser.add_argument("--quick", action="store_true", help="short records (CI, a first look)")
    parser.add_argument("--seed", type=seed(), default=0, help="random seed")
    if only:
        parser.add_argument(
            "--only",
            nargs="+",
            choices=list(STUDIES),
            metavar="STUDY",
            help=f"run only these studies ({', '.join(STUDIES)})",
        )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="STUDY.KEY=VALUE",
        help="a value the paper lost, for one study",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "reproduce",
        help="reproduce Guo & Hong 2019: studies, figures, the paper's numbers beside ours",
        description=__doc__.split("\n\n")[0],
    )
    add_arguments(parser)
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    args.out = output_dir(args.out, "reproduce")
    parameters: dict[str, dict] = {}
    for text in args.set:
        name, key, value = parse_parameter(text)
        parameters.setdefault(name, {})[key] = value
    doc = reproduce(
        args.out,
        only=getattr(args, "only", None),
        quick=args.quick,
        seed=args.seed,
        parameters=parameters,
    )
    rows = doc["paper"].values()
    agree = sum(r["agrees"] is True for r in rows)
    disagree = sum(r["agrees"] is False for r in rows)
    print(
        f"{agree} of the paper's claims hold, {disagree} do not "
        f"({doc['configuration']['elapsed_s']:.0f} s); wrote {args.out}/summary.md"
    )
    return 0


def study_main(name: str, argv: list[str] | None = None) -> int:
    """``python experiments/NAME.py --out DIR [--quick] [--seed N]``: one study alone."""
    from gimbal_sim.cli import main

    parser = argparse.ArgumentParser(description=f"gimbal-sim reproduce --only {name}")
    add_arguments(parser, only=False)
    args = parser.parse_args(argv)
    forwarded = ["reproduce", "--only", name, "--seed", str(args.seed)]
    forwarded += ["--out", str(args.out)] * (args.out is not None)
    forwarded += ["--quick"] * args.quick
    for text in args.set:
        forwarded += ["--set", text]
    return main(forwarded)
