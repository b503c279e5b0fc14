"""Closed-loop runs for the loop studies: scenarios with swapped stages, per-gimbal gains."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from gimbal_sim.control import RateControllerSpec
from gimbal_sim.filters import make_filter
from gimbal_sim.filters.kalman import FusionKalmanSpec, noise_levels
from gimbal_sim.limits import run_ticks
from gimbal_sim.loop import ClosedLoop, Record
from gimbal_sim.plant.gimbal_plant import GimbalParameters
from gimbal_sim.reproduce.records import ELEVATION, kalman_for
from gimbal_sim.scenario.loader import Scenario, load_scenario
from gimbal_sim.sensors import SensorSuiteSpec
from gimbal_sim.signals import NOMINAL_GEOMETRY
from gimbal_sim.tuning import tune

LINEAR = GimbalParameters(friction=0.0, imbalance=(0.0, 0.0, 0.0))
"""The plant without its nonlinear paths (Coulomb friction, imbalance under gravity)."""

SYSTEMS = {"unfiltered": "passthrough", "filtered": "kalman"}
"""The paper's two closed-loop systems (§4.2): raw gyro feedback, or the Kalman's."""


def fixed_noise_kalman(noise_of: SensorSuiteSpec) -> FusionKalmanSpec:
    """:func:`kalman_for` with every noise level fixed to ``noise_of``'s (for other sensors)."""
    spec = kalman_for(noise_of)
    levels = noise_levels(spec, 1e-3, NOMINAL_GEOMETRY, noise_of.gyro, noise_of.accelerometer)
    return replace(
        spec,
        gyro_noise=tuple(levels.gyro),
        angle_noise=float(levels.angle[ELEVATION]),
        acceleration_noise=tuple(levels.angular_acceleration),
        initial_gyro_drift_std=tuple(np.maximum(levels.initial_gyro_drift, 1e-3)),
        initial_accel_drift_std=tuple(np.maximum(levels.initial_accel_drift, 1e-2)),
    )


def scenario(
    name: str,
    sensors: SensorSuiteSpec,
    filter_name: str,
    *,
    parameters: GimbalParameters | None = None,
    **stages: Any,
) -> Scenario:
    """Shipped scenario ``name`` with the given sensors, filter (by name) and stages.

    The Kalman gets :func:`kalman_for` the sensors; the scenario's own
    per-filter controller tables stay in force (the low-pass runs its gentler gains).
    """
    base = load_scenario(name)
    value: Any = kalman_for(sensors) if filter_name == "kalman" else filter_name
    out = base.with_stages(sensors=sensors, filter=value, **stages)
    return out if parameters is None else replace(out, parameters=parameters)


def gains(scn: Scenario) -> RateControllerSpec:
    """The controller spec the scenario runs with its filter."""
    return scn.active_controller


def with_filter(loop: ClosedLoop, value: Any, noise_of: SensorSuiteSpec) -> ClosedLoop:
    """``loop`` with its filter replaced, a Kalman's noise taken from ``noise_of``."""
    spec = fixed_noise_kalman(noise_of) if value == "kalman" else value
    loop.filter = make_filter(spec, geometry=loop.plant.geometry)
    return loop


def run(
    loop: ClosedLoop,
    duration: float,
    batch: int,
    rng: np.random.Generator,
    *,
    kp: np.ndarray | None = None,
    ki: np.ndarray | None = None,
    progress: bool = False,
    label: str = "",
    observe: Callable[[int, ClosedLoop], None] | None = None,
) -> Record:
    """Reset, give each gimbal its own elevation gains (kp, ki (B,)), run and record.

    As :meth:`ClosedLoop.run`, with per-gimbal gains set between reset and
    the first tick (:meth:`RateController.set_gains`), the azimuth keeping its spec's.
    ``observe(k, loop)`` is called after tick k (to read a filter's state).
    """
    ticks = run_ticks(duration, loop.dt, batch)
    loop.reset(batch, rng)
    if kp is not None:
        spec = loop.controller.spec
        both_kp = np.tile(np.asarray(spec.kp, dtype=float), (batch, 1))
        both_ki = np.tile(np.asarray(spec.ki, dtype=float), (batch, 1))
        both_kp[:, ELEVATION], both_ki[:, ELEVATION] = kp, ki
        loop.controller.set_gains(kp=both_kp, ki=both_ki)
    record = Record(ticks)
    for k in tqdm(range(ticks), disable=not progress or None, leave=False, desc=label):
        record.store(k, loop.step())
        if observe is not None:
            observe(k, loop)
    return record


_TUNED: dict[tuple, dict[str, float]] = {}


def retuned_gains(scn: Scenario, quick: bool, budget: int, seed: int = 0) -> dict[str, float]:
    """Elevation kp, ki of ``scn`` found by :func:`gimbal_sim.tuning.tune` (CMA-ES), cached.

    The cost is the environment's with the pointing-angle term off
    (``angle_weight = 0``): the rate error and the effort, which a constant
    drift only offsets. Two seeds, episodes of 1 s (quick) or 2 s. Kept per
    process, keyed by the scenario, so a study asked twice tunes once.
    """
    key = (repr(scn), quick, budget, seed)
    if key not in _TUNED:
        found = tune(
            scn,
            space=["kp_elevation", "ki_elevation"],
            method="cma",
            budget=budget,
            seeds=2,
            seed=seed,
            max_episode_steps=1000 if quick else 2000,
            progress=False,
            angle_weight=0.0,
        )
        _TUNED[key] = {
            "kp": found.parameters["kp_elevation"],
            "ki": found.parameters["ki_elevation"],
        }
    return dict(_TUNED[key])
