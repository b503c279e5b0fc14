"""Every shipped scenario runs stably with every shipped filter: no divergence, no limit
cycle (the lag-adding low-pass gets its own gains through [controller.per_filter])."""

from __future__ import annotations

import numpy as np
import pytest

from gimbal_sim.analysis.metrics import loop_metrics
from gimbal_sim.filters import FILTERS
from gimbal_sim.scenario.loader import load_scenario, shipped_scenarios
from gimbal_sim.units import DEG

SETTLED_TORQUE_SHARE = 0.1
"""A settled loop's motor torque RMS is below this share of the torque limit (1 N·m);
a limit cycle drives the motors to saturation (0.87 N·m RMS with the low-pass at the
full-loop gains)."""


def scenario_with(name: str, filter_name: str):
    scenario = load_scenario(name)
    if scenario.stage_names()["filter"] == filter_name:
        return scenario  # the scenario's own table (the paper presets' drift noises)
    return scenario.with_stages(filter=filter_name)


CASES = [
    (name, f)
    for name in shipped_scenarios()
    for f in FILTERS
    # the paper's presets have no drift process: a default Kalman table is
    # refused as uncontrollable (the scenario's own table sets the drift noise)
    if not (f == "kalman" and name.startswith("paper"))
]


@pytest.mark.parametrize(("name", "filter_name"), CASES)
def test_every_scenario_settles_with_every_filter(name, filter_name):
    record = scenario_with(name, filter_name).build().run(1.0, 1, np.random.default_rng(0))
    late = record.arrays["motor_torque"][:, 500:]
    assert np.isfinite(late).all()
    assert np.sqrt(np.mean(late**2)) < SETTLED_TORQUE_SHARE * 1.0
    rms = loop_metrics(record, settle=0.5)["los_rate_rms_rad_per_s"]
    assert max(rms.values()) < 20 * DEG  # a limit cycle reached 186 °/s


def test_the_low_pass_limit_cycles_without_its_own_gains():
    """What per_filter guards against: the full-loop gains with the 20 Hz low-pass."""
    scenario = load_scenario("sway")
    loop = scenario.with_stages(filter="lowpass", controller=scenario.controller).build()
    late = loop.run(1.0, 1, np.random.default_rng(0)).arrays["motor_torque"][:, 500:]
    assert np.sqrt(np.mean(late**2)) > 3 * SETTLED_TORQUE_SHARE
