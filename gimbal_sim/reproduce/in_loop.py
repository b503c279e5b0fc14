"""The filtering studies in the closed loop of the paper's Fig. 4 (the primary variant).

§3.3 simulates each filter inside the platform's rate loop and §4.1 measures
on the stabilized platform, so there the filter's output also carries the
platform's own jitter, which the noise fed back through the filter and the
controller causes. Here each compared filter closes the elevation rate loop
of the shipped gimbal in its own run (:func:`~gimbal_sim.reproduce.loops.scenario`
with the preset's sensors, the scenario's PI gains for that filter), all runs
drawing the same sensor noise (one stream). Over the second half of a run,
per gimbal and averaged, with r the rate command, ω̂ the loop's rate estimate
(the filter's output), y the gyro and ω the platform's true rate:

- ``variance``: var(ω̂ − r), what an instrument on the platform sees (the
  paper's "noise variance"); for ``raw`` the unfiltered loop's var(y − r);
- ``estimate_error``: var(ω̂ − ω), the filter's error against the truth;
- ``jitter``: var(ω − r), the platform's true motion left by the loop.

The open-loop filtering of :mod:`~gimbal_sim.reproduce.records` (a prescribed
motion, the same sensors) is the named variant ``open loop``.
"""

from __future__ import annotations

import numpy as np

from gimbal_sim.filters import ForwardLinearPredictorSpec
from gimbal_sim.reproduce import loops
from gimbal_sim.reproduce.context import StudyContext
from gimbal_sim.reproduce.records import ELEVATION
from gimbal_sim.sensors import load_preset
from gimbal_sim.units import DEG

LOOP_FILTERS = {"raw": "passthrough", "kalman": "kalman", "flp": "flp", "lowpass": "lowpass"}
"""Compared name → the filter closing the loop (``raw``: the gyro fed back as it is)."""


def filters_in_loop(
    ctx: StudyContext,
    stream: str,
    preset: str,
    scenario: str,
    seconds: float,
    flp_order: int,
    flp_step: float,
    batch: int = 2,
) -> dict:
    """Each filter closing the loop of ``scenario`` on ``preset``'s sensors (module doc).

    Returns ``variance``, ``estimate_error``, ``jitter`` ((deg/s)², per filter)
    and ``diverged`` (per filter, any gimbal of the batch).
    """
    sensors = load_preset(preset)
    out: dict = {"preset": preset, "scenario": scenario, "seconds": seconds}
    for key in ("variance", "estimate_error", "jitter", "diverged"):
        out[key] = {}
    for name, filt in LOOP_FILTERS.items():
        scn = loops.scenario(scenario, sensors, filt)
        if name == "flp":
            scn = scn.with_stages(
                filter=ForwardLinearPredictorSpec(order=flp_order, step_size=flp_step)
            )
        loop = scn.build(on_divergence="flag")
        record = loops.run(
            loop,
            seconds,
            batch,
            ctx.rng(stream),
            progress=ctx.progress,
            label=f"{stream} {name} in loop",
        )
        a = record.arrays
        half = a["time"].shape[1] // 2
        command = a["command"][:, half:, ELEVATION]
        true = a["true_rate"][:, half:, 1]  # IMU y: the elevation rate
        output = (
            a["measured_rate"][:, half:, 1]
            if name == "raw"
            else a["estimated_rate"][:, half:, ELEVATION]
        )
        out["variance"][name] = _variance(output - command)
        out["estimate_error"][name] = _variance(output - true)
        out["jitter"][name] = _variance(true - command)
        out["diverged"][name] = bool(np.any(loop.diverged))
    return out


def _variance(x: np.ndarray) -> float:
    """Per-gimbal variance over time, averaged, in (deg/s)² (NaN where a run diverged)."""
    return float(np.nanmean(np.var(x, axis=1)) / DEG**2)


def summary(case: dict) -> str:
    """One sentence: the loop's variances, their ratios to raw, the jitter behind them."""
    v, j = case["variance"], case["jitter"]
    parts = ", ".join(
        f"{n} {v[n]:.3g} (ratio {v[n] / v['raw']:.3g}, jitter {j[n]:.3g})"
        for n in ("kalman", "flp", "lowpass")
    )
    diverged = [n for n, d in case["diverged"].items() if d]
    return f"closed loop (Fig. 4, {case['scenario']}): raw {v['raw']:.3g}, {parts}" + (
        f"; diverged: {', '.join(diverged)}" if diverged else ""
    )


__all__ = ["LOOP_FILTERS", "filters_in_loop", "summary"]
