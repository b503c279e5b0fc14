"""The loop's tick engines: the general engine needs nothing of the fused one, the scenario
injects the engine, and ``gimbal-sim run`` gives the same metrics through either.

The metrics are compared with the general run's as the reference: both engines run the
same row kernels (``tests/test_fused.py``: bit for bit), so every metric agrees (to a
relative 1e-8, the tolerance of a tick computed to rounding), and every metric the
general run leaves undefined is undefined in the fused one too.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from gimbal_sim.cli import main
from gimbal_sim.engine import GeneralTick
from gimbal_sim.fused import FusedTick
from gimbal_sim.loop import ClosedLoop, LoopSpec
from gimbal_sim.scenario.loader import load_scenario, shipped_scenarios

GENERAL_LOOP = """
import sys
import numpy as np
from gimbal_sim.control import make_controller
from gimbal_sim.filters.passthrough import PassThrough
from gimbal_sim.loop import ClosedLoop
from gimbal_sim.plant.gimbal_plant import GimbalPlant
from gimbal_sim.profiles import make_profile
from gimbal_sim.sensors import SensorSuite, load_preset
from gimbal_sim.signals import CARRIER_CHANNELS

plant = GimbalPlant()
loop = ClosedLoop(
    plant,
    SensorSuite(load_preset("ideal"), 1.0 / plant.timestep),
    PassThrough(),
    make_controller("pi"),
    make_profile([], CARRIER_CHANNELS),
)
loop.reset(1, np.random.default_rng(0))
loop.step()
print(sorted(m for m in sys.modules if m.startswith("gimbal_sim.fused")))
"""


def test_a_general_loop_imports_nothing_of_the_fused_engine():
    """In a fresh interpreter: a loop built and stepped from the stages alone leaves
    ``gimbal_sim.fused`` unimported (loop.py does not import it)."""
    out = subprocess.run(
        [sys.executable, "-c", GENERAL_LOOP], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]", out.stdout


def test_the_scenario_injects_the_engine_and_loop_spec_fused_still_selects_it():
    scenario = load_scenario("sway")
    assert type(scenario.build().engine) is GeneralTick
    assert type(replace(scenario, fused=True).build().engine) is FusedTick
    shipped = scenario.build()
    parts = (shipped.plant, shipped.sensors, shipped.filter, shipped.controller, shipped.carrier)
    assert type(ClosedLoop(*parts, spec=LoopSpec(fused=True)).engine) is FusedTick
    # an injected engine wins over the spec's default
    assert type(ClosedLoop(*parts, spec=LoopSpec(), engine=FusedTick).engine) is FusedTick


def _fused_scenarios() -> list[str]:
    return [n for n in shipped_scenarios() if FusedTick.supports(load_scenario(n).build())]


def _assert_same_metrics(got, expected, where: str) -> None:
    if isinstance(expected, dict):
        assert got.keys() == expected.keys(), where
        for key, value in expected.items():
            _assert_same_metrics(got[key], value, f"{where}.{key}")
    elif isinstance(expected, list):
        assert len(got) == len(expected), where
        for k, (a, b) in enumerate(zip(got, expected, strict=True)):
            _assert_same_metrics(a, b, f"{where}[{k}]")
    elif isinstance(expected, float) and not isinstance(got, str):
        assert got is not None and math.isclose(got, expected, rel_tol=1e-8, abs_tol=1e-12), (
            where,
            got,
            expected,
        )
    else:
        assert got == expected, where


def test_the_fused_path_takes_every_shipped_scenario():
    assert _fused_scenarios() == list(shipped_scenarios())


@pytest.mark.parametrize("name", _fused_scenarios())
def test_gimbal_sim_run_gives_the_same_metrics_on_both_engines(tmp_path, name):
    """``gimbal-sim run`` (0.3 s, metrics after 0.1 s) of every shipped scenario the fused
    engine takes: the same metrics.json with and without ``--fused``, and the same
    record bit for bit (both engines run the same kernels)."""
    summaries = []
    for fused in (False, True):
        out = tmp_path / ("fused" if fused else "general")
        argv = ["run", "--scenario", name, "--duration", "0.3", "--settle", "0.1"]
        argv += ["--batch", "2", "--seed", "3", "--out", str(out), "--quiet"]
        assert main([*argv, "--fused"] if fused else argv) == 0
        summaries.append(json.loads((out / "metrics.json").read_text()))
    general, fused_summary = summaries
    _assert_same_metrics(fused_summary, general, name)
    records = [np.load(tmp_path / kind / "record.npz") for kind in ("general", "fused")]
    for name in records[0].files:
        assert np.array_equal(records[1][name], records[0][name], equal_nan=True), name


def test_the_fused_engine_runs_several_physics_steps_a_tick_on_the_field_plant():
    """FieldSway's plant (5 physics steps a tick, noslip, Stribeck torque, a voltage-mode
    dcmotor, structural modes) with sensors at the physics rate: the fused engine's
    ticks equal the general engine's to rounding (|Δ| ≤ 1e-10·max|x| per field), over
    a partial reset and an agent's torque, the held torque included."""
    scenario = load_scenario("field-sway")
    sensors = scenario.sensors
    fast = {"output_rate": 1.0 / scenario.build_plant().timestep}
    scenario = replace(
        scenario,
        sensors=replace(
            sensors,
            gyro=replace(sensors.gyro, **fast),
            accelerometer=replace(sensors.accelerometer, **fast),
        ),
    )
    general, fused = scenario.build(), replace(scenario, fused=True).build()
    assert fused.substeps == 5 and type(fused.engine) is FusedTick
    for loop in (general, fused):
        loop.reset(2, np.random.default_rng(2))
    for k in range(200):
        if k == 100:
            for loop in (general, fused):
                loop.reset(2, np.random.default_rng(5), indices=np.array([1]))
        given = {"torque": np.full((2, 2), 0.01)} if k % 3 == 0 else {}
        expected, got = general.step(**given), fused.step(**given)
        for part in ("truth", "measurement", "estimate"):
            for name, value in vars(getattr(expected, part)).items():
                if value is None:
                    continue
                actual = getattr(getattr(got, part), name)
                if value.dtype == bool:
                    assert np.array_equal(actual, value), (k, part, name)
                    continue
                assert np.array_equal(np.isnan(actual), np.isnan(value)), (k, part, name)
                scale = np.nanmax(np.abs(value), initial=0.0)
                error = np.nanmax(np.abs(actual - value), initial=0.0)
                assert error <= 1e-10 * scale, (k, part, name)
        np.testing.assert_allclose(got.torque_command, expected.torque_command, 1e-10, 1e-14)
