"""The static-filtering study's verdicts (:mod:`~gimbal_sim.reproduce.static_filtering`):
the paper's numbers, and each of ours beside them with the note of what explains the
difference (the predictions, the tuning, the sample time the paper's value needs)."""

from __future__ import annotations

from gimbal_sim.reproduce import in_loop, predictions
from gimbal_sim.reproduce.results import Comparison

DRIFT_CLAIM = 0.02  # deg/s, the paper's mean error
ACCEL_DRIFT_CLAIM = 0.1  # deg/s², the paper's mean error (unit assumed)
PAPER = {  # (raw, Kalman, FLP) variances and (Kalman, FLP) largest PSD reductions, dB
    "sim": ((1.0, 0.0056, 0.0119), (25.0, 15.0)),
    "exp": ((0.323, 0.061, 0.127), (30.0, 20.0)),
}
JERK_SCALES = (0.01, 100.0)  # the span of the jerk-noise tuning the prediction is scanned over


def comparisons(cases: dict, loop: dict, sweep: dict) -> list[Comparison]:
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


def _order(raw: float, flp: float, kalman: float) -> bool:
    return kalman < flp < raw
