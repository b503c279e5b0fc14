"""``gimbal-sim frf``: a measured frequency response of the loop, its margins and plots."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from gimbal_sim.commands.arguments import count, key_value, seed, toml_value
from gimbal_sim.limits import MAX_POINTS
from gimbal_sim.validation import SpecError


def register(sub: argparse._SubParsersAction) -> None:
    from gimbal_sim.analysis.frf_excitation import INJECTIONS, METHODS, OUTPUTS

    p = sub.add_parser(
        "frf",
        help="measure a frequency response of the loop (plant, open loop, isolation) and its "
        "stability margins",
        description="Inject an excitation into the running loop and estimate the response "
        "with its coherence; write frf.json (with the gain and phase margins, crossover, peak "
        "sensitivity and bandwidth, measured and from the linear model), bode.png and, for "
        "the open loop, nyquist.png. Needs gimbal-sim[control] (python-control).",
    )
    p.add_argument("scenario", help="an environment id (Sway), a scenario name or a TOML path")
    p.add_argument(
        "--axis", default="elevation", choices=("azimuth", "elevation"), help="the axis excited"
    )
    p.add_argument(
        "--injection",
        default="controller",
        metavar="POINT",
        help=f"where the excitation enters: {', '.join(INJECTIONS)}",
    )
    p.add_argument(
        "--output",
        metavar="SIGNAL",
        help=f"the response measured: {', '.join(OUTPUTS)} (the injection's default)",
    )
    p.add_argument("--method", default="sine", help=f"the excitation: {', '.join(METHODS)}")
    p.add_argument("--estimator", default="h1", help="h1 or h2")
    p.add_argument("--fmin", type=float, default=1.0, help="lowest frequency, Hz")
    p.add_argument("--fmax", type=float, default=300.0, help="highest frequency, Hz")
    p.add_argument("--resolution", type=float, help="bin spacing, Hz (default: --fmin)")
    p.add_argument(
        "--points", type=count(1, MAX_POINTS), default=20, help="stepped-sine frequencies"
    )
    p.add_argument(
        "--amplitude", type=float, help="peak excitation, N·m or rad/s (small: see frf.json)"
    )
    p.add_argument("--periods", type=count(1, MAX_POINTS), default=3, help="periods averaged")
    p.add_argument(
        "--realizations", type=count(1, MAX_POINTS), default=1, help="excitations averaged"
    )
    p.add_argument("--settle", type=float, default=0.5, help="s run before analysis")
    p.add_argument("--keep-carrier", action="store_true", help="keep the scenario's carrier")
    p.add_argument("--sensors", help="sensor preset name (replaces the scenario's)")
    p.add_argument("--filter", help="filter name (replaces the scenario's)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a scenario key as gimbal-sim sweep takes it (plant.parameters.friction=0); "
        "repeatable",
    )
    p.add_argument("--seed", type=seed(), default=0, help="random seed")
    p.add_argument("--out", type=Path, help="output folder (default: a new runs/frf-... one)")
    p.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    from gimbal_sim.analysis.frf import measure_frf
    from gimbal_sim.analysis.frf_excitation import FrfSpec
    from gimbal_sim.analysis.frf_output import write_frf
    from gimbal_sim.env.episodes import resolve_scenario
    from gimbal_sim.outputs import output_dir
    from gimbal_sim.scenario.edit import with_settings

    settings = dict(key_value(entry, "--set") for entry in args.set)
    if len(settings) != len(args.set):
        raise SpecError(f"--set names a key twice: {args.set}")
    spec = FrfSpec(
        axis=args.axis,
        injection=args.injection,
        output=args.output,
        method=args.method,
        estimator=args.estimator,
        min_frequency_hz=args.fmin,
        max_frequency_hz=args.fmax,
        resolution_hz=args.resolution,
        points=args.points,
        amplitude=args.amplitude,
        periods=args.periods,
        realizations=args.realizations,
        settle=args.settle,
        keep_carrier=args.keep_carrier,
    )
    scenario = with_settings(
        resolve_scenario(args.scenario), {k: toml_value(v) for k, v in settings.items()}
    ).with_stages(sensors=args.sensors, filter=args.filter)
    out = output_dir(args.out, "frf")
    result = measure_frf(scenario, spec, np.random.default_rng(args.seed))
    write_frf(result, out)
    margins = ", ".join(
        f"{k} {v['measured']:.3g} (linear {v['linear']:.3g})"
        for k, v in result.margins.items()
        if v["measured"] is not None and v["linear"] is not None
    )
    print(
        f"{result.frequency_hz.size} frequencies in {result.wall_time_s:.1f} s"
        f"{'; ' + margins if margins else ''}; wrote {out}/frf.json",
        file=sys.stderr,
    )
    return 0
