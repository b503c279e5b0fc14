"""``gimbal-sim bench``: cost per tick of each filter at batch 1 and 256, beside filterpy.

Also the closed loop of the default scenario and each of its stages, every
shipped sensor preset, controller and profile as a stage, and the
environment against the physics floors. This module only parses: the
harness is the top-level ``benchmarks/`` folder of the source repository
(not part of the installed package), found beside the ``gimbal_sim``
folder the package was installed from (an editable install, or a checkout)
and run with the parsed options; ``python -m benchmarks`` in a checkout is
the same command. Its module docstrings say what each row times.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import gimbal_sim
from gimbal_sim.commands.arguments import count, seed
from gimbal_sim.filters import FILTERS
from gimbal_sim.limits import MAX_BATCH, MAX_STEPS
from gimbal_sim.validation import SpecError

HARNESS = "benchmarks"
"""The harness's package name, and its folder's at the repository root."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``gimbal-sim bench`` (and of ``python -m benchmarks``)."""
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


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="time each filter and the closed loop per tick at batch 1 and 256",
        description=__doc__.split("\n", 1)[0] + " Writes bench.json into --out (default: a new "
        "runs/bench-... folder). Needs the source repository's benchmarks/ folder.",
    )
    add_arguments(p)
    p.set_defaults(handler=main)


def harness_folder() -> Path:
    """Where the harness is when the package was installed from a source checkout: the
    repository root holds ``gimbal_sim/`` and ``benchmarks/`` side by side."""
    return Path(gimbal_sim.__file__).resolve().parents[1] / HARNESS


def load_harness() -> ModuleType:
    """``benchmarks.run`` from :func:`harness_folder`, imported by its path (the repository
    root need not be on ``sys.path``); the package already imported if it is that one (as
    under ``python -m benchmarks``)."""
    folder = harness_folder()
    init = folder / "__init__.py"
    if not init.is_file():
        raise SpecError(
            f"the benchmark harness is not installed: it is the {HARNESS}/ folder of the "
            f"gimbal_sim source repository, not part of the package (looked for {folder}); "
            "clone the repository, install it from there with python -m pip install -e . "
            f"and run gimbal-sim bench (or python -m {HARNESS}) in it"
        )
    package = sys.modules.get(HARNESS)
    if package is None:
        spec = importlib.util.spec_from_file_location(
            HARNESS, init, submodule_search_locations=[str(folder)]
        )
        package = importlib.util.module_from_spec(spec)
        sys.modules[HARNESS] = package
        try:
            spec.loader.exec_module(package)
        except BaseException:
            del sys.modules[HARNESS]  # a failed import leaves no half-made package behind
            raise
    elif Path(package.__file__ or "").resolve() != init.resolve():
        raise SpecError(
            f"another {HARNESS!r} package is imported ({package.__file__}), "
            f"not the harness at {folder}"
        )
    return importlib.import_module(f"{HARNESS}.run")


def main(args: argparse.Namespace) -> int:
    return load_harness().run(args)
