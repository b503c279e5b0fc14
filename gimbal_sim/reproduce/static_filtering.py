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
spectra, drift estimates and predictions are those of the open loop.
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
from gimbal_sim.reproduce.results import Comparison, StudyResult, figure
from gimbal_sim.reproduce.spectra import largest_reduction_db, welch_db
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
DRIFT_CLAIM = 0.02  # deg/s, the paper's mean error
ACCEL_DRIFT_CLAIM = 0.1  # deg/s², the paper's mean error (unit assumed)
PAPER = {  # (raw, Kalman, FLP) variances and (Kalman, FLP) largest PSD reductions, dB
    "sim": ((1.0, 0.0056, 0.0119), (25.0, 15.0)),
    "exp": ((0.323, 0.061, 0.127), (30.0, 20.0)),
}
LOOP_SECONDS = (2.0, 10.0)  # quick, full: each filter's closed-loop run
JERK_SCALES = (0.01, 100.0)  # the span of the jerk-noise tuning the prediction is scanned over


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


def _order(raw: float, flp: float, kalman: float) -> bool:
    return kalman < flp < raw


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
    result.add(*_comparisons(cases, loop, sweep))
    return result


def _comparisons(cases: dict, loop: dict, sweep: dict) -> list[Comparison]:
    """Every comparison of the study: the injected inputs, then per case the variances
    (closed and open loop) and the PSD reductions, then the experiment's drifts."""
    out = _input_comparisons(cases["sim"])
    for key, case in cases.items():
        out += _variance_comparisons(key, case, loop[key], sweep)
        out += _psd_comparisons(key, case)
        if key == "exp":
            out.append(
                Comparison(
                    "exp.static.raw_variance",
                    case["variance_deg2_per_s2"]["raw"],
                    "injected as given",
                    None,
                    "the paper-experiment preset injects the paper's 0.323",
                )
            )
    return out + _drift_comparisons(cases["sim"], cases["exp"])


def _input_comparisons(sim: dict) -> list[Comparison]:
    """The paper-sim noise as measured on our raw records (inputs, no claim to hold)."""
    return [
        Comparison(
            "sim.gyro_noise_variance",
            sim["variance_deg2_per_s2"]["raw"],
            "injected as given",
            None,
            "measured on our raw record",
        ),
        Comparison(
            "sim.gyro_noise_mean",
            sim["raw_mean_deg_per_s"],
            "injected as given",
            None,
            "measured on our raw record",
        ),
        Comparison(
            "sim.accel_noise_variance",
            sim["accel_variance_deg2_per_s4"]["raw"],
            "injected as given",
            None,
            "measured on α_acc = (a₊ − a₋)/(2d), d = 5 cm",
        ),
        Comparison(
            "sim.accel_noise_mean",
            sim["accel_mean_deg_per_s2"],
            "injected as given",
            None,
            "measured on α_acc",
        ),
    ]


def _variance_comparisons(key: str, case: dict, loop_case: dict, sweep: dict) -> list[Comparison]:
    """Case ``key``'s Kalman and FLP variances, in the loop (the paper's claim) and open
    loop (``beyond.open_loop.*``), each with the note of what explains the difference."""
    v = case["variance_deg2_per_s2"]
    p = case["predicted_variance_deg2_per_s2"]
    (paper_raw, paper_kalman, paper_flp), _ = PAPER[key]
    lv = loop_case["variance"]
    holds = _order(lv["raw"], lv["flp"], lv["kalman"])
    open_holds = _order(v["raw"], v["flp"], v["kalman"])
    closed = (
        in_loop.summary(loop_case)
        + f"; the paper's ratios Kalman {paper_kalman / paper_raw:.3g}, FLP "
        f"{paper_flp / paper_raw:.3g}"
        + (
            ""
            if holds
            else f"; the order fails by {abs(lv['flp'] / lv['kalman'] - 1):.1%} (Kalman vs FLP)"
        )
        + ". Open loop (variant, beyond.open_loop.*): "
    )
    flp_note = (
        f"ratio to raw {v['flp'] / v['raw']:.3g} vs the paper's {paper_flp / paper_raw:.3g}; "
        f"predicted at the final weights σ²Σw² = {p['flp']:.3g} (simulated {v['flp']:.3g}). "
        f"The paper's ratio is that of an averaging predictor of order "
        f"K = {p['averaging_order_for_paper_flp']:.3g} (Σw² = 1/K); its K and μ are lost"
    )
    out = []
    for name, note in (("kalman", _kalman_note(key, case, sweep)), ("flp", flp_note)):
        out += [
            Comparison(
                f"{key}.static.{name}_variance",
                lv[name],
                "Kalman < FLP < raw",
                holds,
                closed + note,
            ),
            Comparison(
                f"beyond.open_loop.{key}.static.{name}_variance",
                v[name],
                "Kalman < FLP < raw (open loop: a prescribed still platform)",
                open_holds,
                f"raw {v['raw']:.3g}; "
                + note
                + (
                    ""
                    if open_holds
                    else f". Open loop the FLP's σ²Σw² = {p['flp']:.3g} lies below the "
                    f"Kalman's DARE {p['kalman_dare_deg2_per_s2']:.3g}: the order reverses"
                ),
            ),
        ]
    return out


def _kalman_note(key: str, case: dict, sweep: dict) -> str:
    """What explains the Kalman's open-loop variance against the paper's: the DARE
    prediction, the jerk-noise tuning, the sample time or noise scale the paper's value
    needs, the 20 Hz low-pass, and (paper-sim) the angle-noise sweep's last level."""
    v = case["variance_deg2_per_s2"]
    p = case["predicted_variance_deg2_per_s2"]
    (paper_raw, paper_kalman, _), _ = PAPER[key]
    levels, values = sweep["angle_noise_deg"], sweep["kalman_variance_deg2_per_s2"]
    step = _maybe(p["sample_time_for_paper_kalman_s"], 1e3, "ms")
    scale = _maybe(p["gyro_noise_scale_for_paper_kalman"], 1.0, "×")
    jerk = p["kalman_over_jerk_noise_scale"]
    return (
        f"ratio to raw {v['kalman'] / v['raw']:.3g} vs the paper's "
        f"{paper_kalman / paper_raw:.3g}. DARE prediction {p['kalman_dare_deg2_per_s2']:.3g} "
        f"(simulated {v['kalman']:.3g}); the prediction over the jerk-noise tuning "
        f"×{JERK_SCALES[0]:g}…×{JERK_SCALES[-1]:g}: "
        + " … ".join(f"{x:.3g}" for x in jerk.values())
        + (
            " (the paper's value lies inside: the tuning can explain it). "
            if min(jerk.values()) <= paper_kalman / paper_raw * v["raw"] <= max(jerk.values())
            else " (the paper's value lies outside: the tuning cannot explain it). "
        )
        + f"The paper's value needs T = {step} at "
        f"the same per-sample noise, or a filter whose assumed σ_g is {scale} the true; "
        f"20 Hz low-pass {v['lowpass']:.3g} (predicted {p['lowpass']:.3g})"
        + (
            f". With extra angle noise σ_θ = {levels[-1]:g}° it is {values[-1]:.3g} "
            f"(DARE {sweep['kalman_dare_deg2_per_s2'][-1]:.3g}, "
            "static_angle_noise_sweep.png)"
            if key == "sim"
            else ""
        )
    )


def _psd_comparisons(key: str, case: dict) -> list[Comparison]:
    """Case ``key``'s largest PSD reductions (Kalman, FLP) against the paper's "up to"
    figures, and whether those agree with the paper's own variance ratios."""
    red, predicted_db = case["psd_reduction_db"], case["predicted_psd_reduction_db"]
    (paper_raw, paper_kalman, paper_flp), (paper_kalman_db, paper_flp_db) = PAPER[key]
    out = []
    for name, paper_db, paper_var in (
        ("kalman", paper_kalman_db, paper_kalman),
        ("flp", paper_flp_db, paper_flp),
    ):
        needed = -predictions.ratio_db(paper_var / paper_raw)
        consistent = predictions.psd_claim_consistent(paper_var / paper_raw, paper_db)
        out.append(
            Comparison(
                f"{key}.static.{name}_psd_reduction",
                red[name],
                "Kalman reduces the PSD more than FLP",
                red["kalman"] > red["flp"],
                f"largest Welch-PSD reduction over f ≥ 1 Hz (open loop), predicted from the "
                f"filters' responses: Kalman {predicted_db['kalman']:.3g}, FLP "
                f"{predicted_db['flp']:.3g} dB"
                + (
                    f" (a tie: {abs(red['kalman'] - red['flp']):.2g} dB apart, both at the "
                    "spectra's high-frequency floor, so the direction is not resolved)"
                    if abs(red["kalman"] - red["flp"]) < 1.0
                    else ""
                )
                + "; the paper's "
                "variance ratio "
                f"{paper_var / paper_raw:.3g} is {needed:.1f} dB on average over frequency, "
                + (
                    f"so its 'up to {paper_db:g} dB' is consistent"
                    if consistent
                    else f"so its 'up to {paper_db:g} dB' contradicts it: the paper is "
                    "inconsistent with itself here"
                ),
            )
        )
    return out


def _drift_comparisons(sim: dict, exp: dict) -> list[Comparison]:
    """The paper-experiment case's drift estimates and α noise against the paper's claims."""
    return [
        Comparison(
            "exp.static.gyro_drift",
            exp["gyro_drift_estimate_deg_per_s"],
            "Kalman drift estimate fluctuates around the drift",
            abs(exp["gyro_drift_estimate_deg_per_s"] - exp["gyro_drift_injected_deg_per_s"])
            < DRIFT_CLAIM,
            f"injected {exp['gyro_drift_injected_deg_per_s']:.3g} deg/s; ours is the mean "
            "Kalman estimate",
        ),
        Comparison(
            "exp.static.drift_error",
            exp["gyro_drift_error_deg_per_s"],
            f"mean drift error ≤ {DRIFT_CLAIM} deg/s",
            exp["gyro_drift_error_deg_per_s"] <= DRIFT_CLAIM,
            f"paper-sim: {sim['gyro_drift_error_deg_per_s']:.3g} deg/s",
        ),
        Comparison(
            "exp.static.accel_raw_variance",
            exp["accel_variance_deg2_per_s4"]["raw"],
            "injected as given",
            None,
            "measured on α_acc",
        ),
        Comparison(
            "exp.static.accel_kalman_variance",
            exp["accel_variance_deg2_per_s4"]["kalman"],
            "Kalman reduces the α noise",
            exp["accel_variance_deg2_per_s4"]["kalman"] < exp["accel_variance_deg2_per_s4"]["raw"],
            "set by the filter's angular_jerk_noise (a tuning value, default 3 rad/s³/√Hz)",
        ),
        Comparison(
            "exp.static.accel_drift_error",
            exp["accel_drift_error_deg_per_s2"],
            f"mean α-drift error ≤ {ACCEL_DRIFT_CLAIM}",
            exp["accel_drift_error_deg_per_s2"] <= ACCEL_DRIFT_CLAIM,
            f"injected α drift {exp['accel_drift_injected_deg_per_s2']:.3g} deg/s² "
            "(the paper's is lost; paper-sim's 1 assumed); it converges slowly "
            "(α_acc is noisy), so a short record leaves a larger error",
        ),
    ]


def _maybe(value: float | None, factor: float, unit: str) -> str:
    return "none in the searched range" if value is None else f"{value * factor:.3g} {unit}"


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
