"""Configuration: scenario files (``envs/*.toml``) into the stages of a loop and a task.

=====================  ==========================================================
module                 holds
=====================  ==========================================================
:mod:`.loader`         :class:`Scenario`, :func:`load_scenario`: TOML → stages
:mod:`.schema`         the scenario files' JSON Schema (``gimbal-sim schema``)
:mod:`.task_spec`      :class:`TaskSpec`: action mode, reward, randomization
:mod:`.arguments`      constructor arguments → the scenario and the task
:mod:`.edit`           dotted-key edits of a scenario's source mapping
:mod:`.names`          the shipped scenarios' names and environment ids
=====================  ==========================================================

Configuration sits below the environment layer (:mod:`gimbal_sim.env`) and
imports nothing from it.
"""

from gimbal_sim.scenario.loader import (
    DEFAULT_SCENARIO,
    Scenario,
    load_scenario,
    scenario_from_mapping,
)
from gimbal_sim.scenario.task_spec import TaskSpec

__all__ = ["DEFAULT_SCENARIO", "Scenario", "TaskSpec", "load_scenario", "scenario_from_mapping"]
