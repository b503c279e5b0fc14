"""Study 2, static filtering (§3.3.1 on ``paper-sim``, §4.1.1 on ``paper-experiment``).

The platform at rest (zero rate command; the true rate is 0), the preset's
sensors (:func:`~gimbal_sim.reproduce.records.sensor_record`), and the three
filters of :func:`~gimbal_sim.reproduce.records.make_filters`. Over the second
half of the record (the first is left for convergence), per gimbal and
averaged: the noise variance var(output − truth) of the raw gyro and of each
filter; the Kalman drift estimate's mean absolute error against the injected
drift; the angular-acceleration noise variance of α_acc = (a₊ − a₋)/(2d) and
of the Kalman's α, and the error of its α-drift estimate; Welch spectra of
each error (dB) and the largest reduction below the raw one (f ≥ 1 Hz).

The paper-sim Kalman variance depends on an assumption the paper does not
state: how noisy the accelerometers' angle θ_acc is. paper-sim gives only
the noise of the pair's angular acceleration, and the pair members then
carry so little noise that θ_acc is precise to about 0.01°, which the filter
fuses. A sweep adds white angle noise σ_θ (common to both members, known to
the filter) and plots the Kalman variance against it.

Every variance has its analytic prediction beside it
(:mod:`~gimbal_sim.reproduce.predictions`): the Kalman's from its DARE gain
and the Lyapunov equation of its error on this noise, the FLP's from its
final weights (σ²·Σw²), the low-pass's from its impulse response. The
prediction also answers what the paper's values need: the sample time T
(per-sample noise held, as the paper injects it) and the deliberate mismatch
of the filter's assumed gyro noise (σ_g scaled) that give the paper's Kalman
variance, and the order K of an averaging predictor (Σw² = 1/K) that gives
its FLP ratio. ``sample_time_s`` and ``kalman_gyro_noise_scale`` run the
simulation itself at such a T or mismatch (open loop; the closed loop runs at
the scenario's 1 kHz).

The verdicts on the variances are taken in the closed loop of the paper's
Fig. 4 (:mod:`~gimbal_sim.reproduce.in_loop`: each filter in the rate loop of
the ``paper-static`` scenario, the output's variance about the zero command);
the open-loop values above are the named variant ``beyond.open_loop.*``. The
spectra, drift estimates and predictions are those of the open loop. The paper's
numbers, and our comparisons with them, are in
:mod:`~gimbal_sim.reproduce.static_comparisons`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from gimbal_sim.analysis import linear
from gimbal_sim.filters import FusionKalmanFilter
from gimbal_sim.filters.kalman import FusionKalmanSpec, noise_levels
from gimbal_sim.filters.prediction import DEFAULT_ORDER, DEFAULT_STEP_SIZE
from gimbal_sim.reproduce import in_loop, predictions
from gimbal_sim.reproduce.context import StudyContext
from gimbal_sim.reproduce.records import (
    ELEVATION,
    error_variance,
    filtered,
    kalman_for,
    make_filters,
    sensor_record,
    still,
)
from gimbal_sim.reproduce.results import StudyResult, figure
from gimbal_sim.reproduce.spectra import largest_reduction_db, welch_db
from gimbal_sim.reproduce.static_comparisons import JERK_SCALES, PAPER, comparisons
from gimbal_sim.sensors import SensorSuiteSpec, load_preset
from gimbal_sim.signals import NOMINAL_GEOMETRY
from gimbal_sim.units import DEG
from gimbal_sim.validation import require_range

NAME = "static"
TITLE = "Static filtering (§3.3.1, §4.1.1)"
CASES = {"sim": "paper-sim", "exp": "paper-experiment"}
DT = 1e-3
SWEEP_DEG = (0.0, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0)
QUICK_SWEEP_DEG = (0.0, 0.1, 1.0)
LOOP_SECONDS = (2.0, 10.0)  # quick, full: each filter's closed-loop run


def mismatched(spec: FusionKalmanSpec, sensors: SensorSuiteSpec, dt: float, scale: float):
    """``spec`` with its assumed gyro noise σ_g ``scale`` times the sensors' (a mismatch)."""
    if scale == 1.0:
        return spec
    levels = noise_levels(spec, dt, NOMINAL_GEOMETRY, sensors.gyro, sensors.accelerometer)
    return replace(spec, gyro_noise=tuple(float(g) * scale for g in levels.gyro))


def explain(sensors: SensorSuiteSpec, dt: float, scale: float, paper: tuple) -> dict:
    """The analytic side of one case (module doc), variances in (deg/s)²."""
    truth = kalman_for(sensors)
    spec = mismatched(truth, sensors, dt, scale)

    def kalman(candidate, at=sensors, step=dt, true=truth) -> float:
        return predictions.kalman_rate_variance(candidate, at, step, truth=true) / DEG**2

    def at_step(step: float) -> float:
        resampled = predictions.at_sample_time(sensors, step)
        return kalman(mismatched(truth, resampled, step, scale), resampled, step)

    raw, paper_kalman, paper_flp = paper
    jerk = [
        kalman(replace(spec, angular_jerk_noise=spec.angular_jerk_noise * f)) for f in JERK_SCALES
    ]
    return {
        "kalman_dare_deg2_per_s2": kalman(spec),
        "kalman_matched_dare_deg2_per_s2": kalman(truth),
        "kalman_over_jerk_noise_scale": dict(zip(map(str, JERK_SCALES), jerk, strict=True)),
        "sample_time_for_paper_kalman_s": predictions.solve_log(
            at_step, paper_kalman * _raw(sensors, dt) / raw, 1e-4, 0.05
        ),
        "gyro_noise_scale_for_paper_kalman": predictions.solve_log(
            lambda f: kalman(mismatched(truth, sensors, dt, f)),
            paper_kalman * _raw(sensors, dt) / raw,
            1e-3,
            1.0,
        ),
        "averaging_order_for_paper_flp": raw / paper_flp,
    }


def _raw(sensors: SensorSuiteSpec, dt: float) -> float:
    """Per-sample variance N²/T + 2Q²/T² of the preset's gyro noise, (deg/s)²."""
    q = float(np.broadcast_to(np.asarray(sensors.gyro.quantization, float), (3,))[1])
    return float((sensors.gyro.angle_random_walk**2 / dt + 2.0 * (q / dt) ** 2) / DEG**2)


def analyse_case(
    ctx: StudyContext, key: str, flp_order: int, flp_step: float, dt: float, scale: float
) -> dict:
    """One preset at rest: variances and their predictions, drift errors, spectra (deg outside)."""
    sensors = predictions.at_sample_time(load_preset(CASES[key]), dt)
    ticks = int(ctx.pick(quick=6.0, full=60.0) / dt)
    motion = still(2, ticks, dt)
    record = sensor_record(sensors, motion, ctx.rng(key))
    filters = make_filters(sensors, flp_order, flp_step)
    filters["kalman"] = FusionKalmanFilter(
        mismatched(kalman_for(sensors), sensors, dt, scale), sensors.gyro, sensors.accelerometer
    )
    outputs = filtered(filters, record, dt)
    half = ticks // 2
    truth = motion.rate
    raw = record.gyro[:, :, 1]
    out: dict = {"preset": CASES[key], "seconds": ticks * dt}
    out["raw_mean_deg_per_s"] = float(raw[:, half:].mean() / DEG)
    out["variance_deg2_per_s2"] = {"raw": error_variance(raw, truth, half) / DEG**2} | {
        name: error_variance(e.rate[:, :, ELEVATION], truth, half) / DEG**2
        for name, e in outputs.items()
    }
    white = _raw(sensors, dt)
    lag1 = predictions.gyro_lag1(sensors, dt) / DEG**2
    weights = filters["flp"].weights[:, ELEVATION].mean(axis=0)
    out["predicted_variance_deg2_per_s2"] = {
        "raw": white,
        "flp": predictions.fir_variance(weights, white, lag1),
        "lowpass": predictions.sos_variance(filters["lowpass"].sos, white, lag1),
    } | explain(sensors, dt, scale, PAPER[key][0])
    kalman = outputs["kalman"]
    drift = float(np.broadcast_to(np.asarray(sensors.gyro.bias, float), (3,))[1])
    out["gyro_drift_injected_deg_per_s"] = drift / DEG
    estimate = kalman.gyro_drift[:, half:, ELEVATION]
    out["gyro_drift_estimate_deg_per_s"] = float(estimate.mean() / DEG)
    out["gyro_drift_error_deg_per_s"] = float(np.abs(estimate - drift).mean() / DEG)
    d = float(sensors.pair_distance or NOMINAL_GEOMETRY.pair_distance[ELEVATION])
    pairs = record.accel_pairs[:, :, ELEVATION]
    alpha = (pairs[:, :, 0] - pairs[:, :, 1]) / (2.0 * d)
    accel_drift = float(np.broadcast_to(np.asarray(sensors.pair_bias, float), (2,))[1]) / d
    out["accel_mean_deg_per_s2"] = float(alpha[:, half:].mean() / DEG)
    out["accel_variance_deg2_per_s4"] = {
        "raw": float(np.var(alpha[:, half:], axis=1).mean() / DEG**2),
        "kalman": float(
            np.var(kalman.angular_acceleration[:, half:, ELEVATION], axis=1).mean() / DEG**2
        ),
    }
    accel_estimate = kalman.accel_drift[:, half:, ELEVATION]
    out["accel_drift_injected_deg_per_s2"] = accel_drift / DEG
    out["accel_drift_error_deg_per_s2"] = float(np.abs(accel_estimate - accel_drift).mean() / DEG)
    frequency, raw_db = welch_db((raw[:, half:] - truth[:, half:]) / DEG, 1.0 / dt)
    spectra = {"raw": raw_db}
    out["psd_reduction_db"] = {}
    out["predicted_psd_reduction_db"] = {}
    levels = noise_levels(
        kalman_for(sensors), dt, NOMINAL_GEOMETRY, sensors.gyro, sensors.accelerometer
    )
    for name, e in outputs.items():
        _, spectra[name] = welch_db((e.rate[:, half:, ELEVATION] - truth[:, half:]) / DEG, 1 / dt)
        out["psd_reduction_db"][name] = largest_reduction_db(raw_db, spectra[name], frequency)
        raw_psd, out_psd = predictions.error_spectra(
            linear.filter_row(filters[name], ELEVATION, frequency, dt),
            frequency,
            dt,
            (white * DEG**2, lag1 * DEG**2),
            float(levels.angle[ELEVATION]) ** 2,
            float(levels.angular_acceleration[ELEVATION]) ** 2,
        )
        out["predicted_psd_reduction_db"][name] = largest_reduction_db(
            10 * np.log10(raw_psd), 10 * np.log10(out_psd), frequency
        )
    out["_plot"] = {
        "time": motion.time,
        "raw": raw[0] / DEG,
        "rates": {n: e.rate[0, :, ELEVATION] / DEG for n, e in outputs.items()},
        "drift": kalman.gyro_drift[0, :, ELEVATION] / DEG,
        "frequency": frequency,
        "spectra": spectra,
    }
    return out


def angle_noise_sweep(ctx: StudyContext, levels_deg, flp_order, flp_step) -> dict:
    """Kalman static variance on paper-sim against the extra angle noise σ_θ (deg)."""
    sensors = load_preset("paper-sim")
    ticks = int(ctx.pick(quick=4.0, full=20.0) / DT)
    motion = still(2, ticks, DT)
    variance, predicted = [], []
    for level in levels_deg:
        record = sensor_record(sensors, motion, ctx.rng(f"sweep {level}"), level * DEG)
        kalman = make_filters(sensors, flp_order, flp_step, level * DEG)["kalman"]
        (estimate,) = filtered({"kalman": kalman}, record, DT).values()
        variance.append(
            error_variance(estimate.rate[:, :, ELEVATION], motion.rate, ticks // 2) / DEG**2
        )
        spec = kalman_for(sensors, level * DEG)
        predicted.append(predictions.kalman_rate_variance(spec, sensors, DT) / DEG**2)
    return {
        "angle_noise_deg": list(levels_deg),
        "kalman_variance_deg2_per_s2": variance,
        "kalman_dare_deg2_per_s2": predicted,
    }


def run(
    ctx: StudyContext,
    flp_order: int = DEFAULT_ORDER,
    flp_step: float = DEFAULT_STEP_SIZE,
    sample_time_s: float = DT,
    kalman_gyro_noise_scale: float = 1.0,
) -> StudyResult:
    """The study; ``sample_time_s`` T (s, per-sample noise held) and the Kalman's
    assumed-σ_g factor ``kalman_gyro_noise_scale`` (1: matched) are the two
    knobs that can move our values to the paper's (module doc)."""
    require_range("static.sample_time_s", sample_time_s, 1e-4, 0.02)
    require_range("static.kalman_gyro_noise_scale", kalman_gyro_noise_scale, 1e-3, 1e3)
    result = StudyResult(NAME)
    result.parameters = {
        "flp_order": flp_order,
        "flp_step_size": flp_step,
        "flp_variant": "nlms",
        "batch": 2,
        "sample_time_s": sample_time_s,
        "kalman_gyro_noise_scale": kalman_gyro_noise_scale,
    }
    result.chosen = {
        "flp_order, flp_step_size": (
            f"the paper's K and μ are lost: K = {flp_order}, μ = {flp_step} (NLMS), the package "
            "defaults chosen by experiments/flp_study.py"
        )
    }
    cases = {
        key: analyse_case(ctx, key, flp_order, flp_step, sample_time_s, kalman_gyro_noise_scale)
        for key in CASES
    }
    sweep = angle_noise_sweep(
        ctx, ctx.pick(quick=QUICK_SWEEP_DEG, full=SWEEP_DEG), flp_order, flp_step
    )
    seconds = ctx.pick(quick=LOOP_SECONDS[0], full=LOOP_SECONDS[1])
    loop = {
        key: in_loop.filters_in_loop(
            ctx, f"loop {key}", preset, "paper-static", seconds, flp_order, flp_step
        )
        for key, preset in CASES.items()
    }
    for key, case in cases.items():
        _plot_case(result, ctx, key, case.pop("_plot"))
    _plot_sweep(result, ctx, sweep, cases["sim"])
    result.data = {"cases": cases, "closed_loop": loop, "angle_noise_sweep": sweep}
    result.add(*comparisons(cases, loop, sweep))
    return result


def _plot_case(result: StudyResult, ctx: StudyContext, key: str, p: dict) -> None:
    fig, axes = figure(1, 3, (14.0, 4.0))
    show = p["time"] <= 2.0
    axes[0, 0].plot(p["time"][show], p["raw"][show], color="0.7", lw=0.5, label="raw gyro")
    for name, rate in p["rates"].items():
        axes[0, 0].plot(p["time"][show], rate[show], lw=0.8, label=name)
    axes[0, 0].set(xlabel="t (s)", ylabel="rate (deg/s)", title=f"{CASES[key]}: at rest")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[0, 1].plot(p["time"], p["drift"], label="Kalman drift estimate")
    axes[0, 1].axhline(np.mean(p["raw"]), color="k", ls="--", label="raw mean")
    axes[0, 1].set(xlabel="t (s)", ylabel="deg/s", title="gyro drift")
    axes[0, 1].legend(fontsize=7)
    for name, db in p["spectra"].items():
        axes[0, 2].semilogx(
            p["frequency"][1:], db[1:], lw=1, label=name, color="0.5" if name == "raw" else None
        )
    axes[0, 2].set(xlabel="f (Hz)", ylabel="PSD (dB (deg/s)²/Hz)", title="error spectra")
    axes[0, 2].legend(fontsize=7)
    result.save(fig, ctx.out, f"static_{CASES[key]}.png")


def _plot_sweep(result: StudyResult, ctx: StudyContext, sweep: dict, sim: dict) -> None:
    fig, axes = figure(1, 1, (6.0, 4.0))
    ax = axes[0, 0]
    levels = np.maximum(sweep["angle_noise_deg"], 1e-3)
    ax.loglog(levels, sweep["kalman_variance_deg2_per_s2"], "o-", label="Kalman (ours)")
    ax.loglog(levels, sweep["kalman_dare_deg2_per_s2"], "k:", label="Kalman, DARE prediction")
    ax.axhline(0.0056, color="C0", ls="--", label="paper Kalman 0.0056")
    ax.axhline(sim["variance_deg2_per_s2"]["flp"], color="C1", ls=":", label="our FLP")
    ax.axhline(0.0119, color="C1", ls="--", label="paper FLP 0.0119")
    ax.set(
        xlabel="extra angle noise σ_θ (deg; 0 plotted at 1e-3)",
        ylabel="static variance ((deg/s)²)",
        title="paper-sim: Kalman vs angle noise",
    )
    ax.legend(fontsize=7)
    result.save(fig, ctx.out, "static_angle_noise_sweep.png")


__all__ = ["NAME", "TITLE", "run"]
