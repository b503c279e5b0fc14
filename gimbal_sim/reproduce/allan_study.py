"""Study 1, Allan analysis (§2.1): static gyro records at 1 kHz, injected beside recovered.

Two presets: ``paper-experiment`` (the paper's measured white noise) and the
``mpu6050`` datasheet part. A static record of each is simulated
(:func:`~gimbal_sim.sensors.simulate_static`), its elevation channel (IMU y)
analysed (:func:`~gimbal_sim.allan.analyse`: overlapping deviation, five-term
fit, 95 % intervals) and plotted with the fitted terms. The paper found
quantization (Q) and angle random walk (N) dominant; a term is counted as
dominant when it carries ≥ 10 % of the fitted Allan variance somewhere in
τ ∈ [10 ms, 10 s], the range a 1 kHz rate loop cares about. The claim holds
when the fitted coefficients make exactly Q and N dominant (:func:`claim_holds`):
a fit without Q, or with another term as large, fails it. paper-experiment
carries a stated Q (half the measured per-sample variance, its preset says
why); the MPU-6050 preset, with no Q and a bias instability, is the record the
claim should fail on. The MPU-6050's bias-instability band is clipped to the
record (its preset assumes 2000 s).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from gimbal_sim.allan import analyse, plot_allan
from gimbal_sim.reproduce.context import StudyContext
from gimbal_sim.reproduce.results import Comparison, StudyResult
from gimbal_sim.sensors import load_preset, simulate_static, to_datasheet
from gimbal_sim.sensors.spec import ALLAN_TERMS

NAME = "allan"
TITLE = "Allan analysis (§2.1)"
PRESETS = ("paper-experiment", "mpu6050")
FS = 1000.0
DOMINANT_SHARE = 0.10
BAND = (0.01, 10.0)


def dominant_terms(coefficients) -> list[str]:
    """Terms with ≥ DOMINANT_SHARE of the fitted Allan variance somewhere in BAND."""
    taus = np.geomspace(*BAND, 50)
    parts = coefficients.term_variances(taus)
    share = parts / parts.sum(axis=1, keepdims=True)
    return [t for j, t in enumerate(ALLAN_TERMS) if share[:, j].max() >= DOMINANT_SHARE]


def claim_holds(terms: list[str]) -> bool:
    """The paper's §2.1 claim on dominant terms: Q and N, and nothing else."""
    return set(terms) == {"Q", "N"}


def run(ctx: StudyContext) -> StudyResult:
    duration = ctx.pick(quick=100.0, full=2000.0)
    result = StudyResult(NAME)
    result.parameters = {
        "duration_s": duration,
        "sample_rate_hz": FS,
        "channel": "IMU y",
        "presets": list(PRESETS),
    }
    found = {}
    for preset in PRESETS:
        spec = load_preset(preset).gyro
        if spec.bias_instability > 0:
            low, high = spec.bias_instability_band
            spec = replace(spec, bias_instability_band=(low, min(high, duration)))
        samples = simulate_static(spec, FS, duration, ctx.rng(preset))[:, [1]]
        tau_min = 40.0 / spec.bandwidth if 0 < spec.bandwidth < np.inf else None
        (analysis,) = analyse(samples, FS, tau_range=None if tau_min is None else (tau_min, 1e9))
        recovered = analysis.fit.datasheet()
        low = analysis.intervals.low.datasheet()
        high = analysis.intervals.high.datasheet()
        found[preset] = {
            "injected": to_datasheet(spec),
            "recovered": recovered,
            "interval_low": low,
            "interval_high": high,
            "interval_kinds": dict(zip(ALLAN_TERMS, analysis.intervals.kinds, strict=True)),
            "injected_inside": dict(
                zip(ALLAN_TERMS, analysis.intervals.contains(spec.allan_coefficients), strict=True)
            ),
            "dominant_terms": dominant_terms(analysis.fit),
        }
        fig = plot_allan(
            {f"{preset} (y)": analysis},
            title=f"Allan deviation: {preset} gyro, {duration:g} s at 1 kHz",
        )
        result.save(fig, ctx.out, f"allan_{preset}.png")
    exp = found["paper-experiment"]
    terms = exp["dominant_terms"]
    mpu = found["mpu6050"]["dominant_terms"]
    result.add(
        Comparison(
            "setup.sample_rate",
            FS,
            "1 kHz sampling (used as given)",
            None,
            "every record of every study is sampled at 1 kHz",
        ),
        Comparison(
            "allan.dominant_terms",
            " and ".join(terms) or "none",
            "Q and N dominate",
            claim_holds(terms),
            f"fitted on paper-experiment: Q = {exp['recovered']['quantization_deg']:.3g} deg "
            f"(injected {exp['injected']['quantization_deg']:.3g}, assumed: half the "
            f"measured variance), N = {exp['recovered']['arw_deg_per_sqrt_h']:.3g} deg/√h "
            f"(injected {exp['injected']['arw_deg_per_sqrt_h']:.3g}); a term dominates with "
            f"≥ {DOMINANT_SHARE:.0%} of the fitted Allan variance in τ ∈ [{BAND[0]:g}, "
            f"{BAND[1]:g}] s. The same check on mpu6050 gives "
            + (" and ".join(mpu) or "none")
            + (" (it holds there too)" if claim_holds(mpu) else " (it fails there: it can fail)"),
        ),
    )
    result.data = found
    return result
