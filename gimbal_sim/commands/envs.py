"""``gimbal-sim envs``: the registered Gymnasium environments, one line each."""

from __future__ import annotations

import argparse

from gimbal_sim.env.registration import shipped_envs


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "envs",
        help="list the Gymnasium environment ids",
        description="List the environment ids that importing gimbal_sim registers (one per "
        "scenario in envs/), with their episode length and description.",
    )
    p.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    envs = shipped_envs()
    width = max(len(k) for k in envs)
    # the file stem too: --scenario, tune and sweep take either (gimbal_sim.scenario.names)
    stems = max(len(e["scenario"]) for e in envs.values())
    for env_id, entry in envs.items():
        print(
            f"{env_id:<{width}}  {entry['scenario']:<{stems}}  "
            f"{entry['max_episode_steps']:>6} steps  {entry['description']}"
        )
    print(
        f"{'gimbal_sim/Gimbal-v0':<{width}}  {'':<{stems}}  {'':>6}        "
        "any scenario: scenario=NAME_OR_TOML"
    )
    return 0
