"""Margin-constrained tuning: the constraints hold on the measured loop."""

from __future__ import annotations

import pytest

from gimbal_sim.scenario.loader import load_scenario
from gimbal_sim.tuning import tune
from gimbal_sim.tuning.constraints import Constraint
from gimbal_sim.validation import SpecError

pytest.importorskip("control")
pytest.importorskip("cma")

CONSTRAINTS = ("gain_margin_db>=6", "phase_margin_deg.elevation>=45")


def plant():
    """Sway on ideal sensors: the return rewards elevation gain past a 6 dB margin."""
    return load_scenario("sway").with_stages(sensors="ideal", filter="passthrough")


def tiny(constraints=()):
    return tune(
        plant(),
        space={"kp_elevation": None, "ki_elevation": None},
        budget=24,
        seeds=1,
        population=6,
        max_episode_steps=600,
        progress=False,
        constraints=constraints,
    )


def test_constrained_tuning_meets_every_constraint_on_the_measured_frf():
    from gimbal_sim.tuning.constraints import ConstraintSet
    from gimbal_sim.tuning.evaluate import Evaluator

    free = tiny()
    loop = Evaluator(plant(), 600).env(1).loop
    margins = ConstraintSet(["gain_margin_db>=0"], loop, loop.controller.tuned_table)
    assert margins.margins(free.parameters)["elevation"]["gain_margin_db"] < 6  # the premise
    constrained = tiny(CONSTRAINTS)
    checks = constrained.constraints["checks"]
    assert {c["axis"] for c in checks} == {"azimuth", "elevation"}
    for check in checks:
        bound = Constraint.parse(check["constraint"]).bound
        assert check["measured"] >= bound and check["linear"] >= bound, check
    assert constrained.constraints["feasible_measured"]
    # infeasible candidates were kept, penalized, with their raw cost and violations
    infeasible = [e for e in constrained.entries if e.get("feasible") is False]
    assert all(e["cost"] > e["raw_cost"] and e["violation"] > 0 for e in infeasible)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("overshoot_pct<=5", "unknown quantity 'overshoot_pct'"),
        ("gain_margin_db>6", "allowed: QUANTITY"),
        ("gain_margin_db.roll>=6", "unknown axis 'roll'"),
        ("gain_margin_db>=six", "not a finite number"),
    ],
)
def test_bad_constraints_are_refused_before_any_run(text, match):
    with pytest.raises(SpecError, match=match):
        tune("sway", budget=1, constraints=[text], progress=False)


def test_violations_are_relative_and_an_unbounded_margin_meets_only_a_lower_bound():
    margin = Constraint.parse("gain_margin_db>=6")
    assert margin.violation(7.0) == 0.0
    assert margin.violation(3.0) == pytest.approx(0.5)  # 3 dB short of 6
    assert margin.violation(None) == 0.0  # no phase crossover: an infinite gain margin
    torque = Constraint.parse("torque_rms_nm.elevation<=0.2")
    assert torque.axis == "elevation" and str(torque) == "torque_rms_nm.elevation<=0.2"
    assert torque.violation(0.5) == pytest.approx(0.3)  # relative to max(|bound|, 1)
    assert torque.violation(None) == 1.0
