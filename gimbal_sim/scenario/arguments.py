"""An environment's constructor arguments → the scenario and the task it runs."""

from __future__ import annotations

import dataclasses
import os
from typing import Any

from gimbal_sim.scenario.loader import DEFAULT_SCENARIO, Scenario, load_scenario
from gimbal_sim.scenario.task_spec import TaskSpec
from gimbal_sim.validation import SpecError, as_float, require_positive

STAGE_ARGUMENTS = ("sensors", "filter", "controller", "carrier", "command")
TASK_ARGUMENTS = tuple(f.name for f in dataclasses.fields(TaskSpec))


def make_task(
    scenario: str | os.PathLike[str] | Scenario = DEFAULT_SCENARIO,
    control_rate: float | None = None,
    fused: bool | None = None,
    **overrides: Any,
) -> tuple[Scenario, TaskSpec]:
    """The scenario (a shipped name, a TOML path or a Scenario) with the given stages and
    task settings replaced; every argument is checked here, before anything is built."""
    unknown = sorted(set(overrides) - set(STAGE_ARGUMENTS) - set(TASK_ARGUMENTS))
    if unknown:
        allowed = ", ".join(
            ["scenario", "control_rate", "fused", *STAGE_ARGUMENTS, *TASK_ARGUMENTS]
        )
        raise SpecError(f"unknown argument(s) {', '.join(unknown)}; allowed: {allowed}")
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    scenario = scenario.with_stages(**{k: overrides[k] for k in STAGE_ARGUMENTS if k in overrides})
    if control_rate is not None:
        rate = as_float("control_rate", control_rate)
        require_positive("control_rate", rate)
        scenario = dataclasses.replace(scenario, control_rate=rate)
    if fused is not None:
        scenario = dataclasses.replace(scenario, fused=fused)
    task = scenario.task.with_overrides(
        **{k: overrides[k] for k in TASK_ARGUMENTS if k in overrides}
    )
    return scenario, task
