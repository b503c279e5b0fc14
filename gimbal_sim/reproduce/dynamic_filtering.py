"""Study 3, dynamic filtering (§3.3.2, §4.1.2): a moving platform, error against the true rate.

Cases: the 2 °/s, 1 Hz sine rate on ``paper-sim`` and on ``paper-experiment``,
and a random motion on ``paper-experiment`` (the paper's hand-driven
platform; chosen here as white noise through a 4th-order 10 Hz Butterworth,
2 °/s rms, as in ``experiments/flp_study.py``). For each filter: the error
variance var(output − true rate) over the second half of the record, and the
convergence time: the first time after which the error power (its
second-half mean removed, squared, averaged over the batch and a 250 ms
window) stays below twice its second-half mean.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from gimbal_sim.filters.prediction import DEFAULT_ORDER, DEFAULT_STEP_SIZE
from gimbal_sim.reproduce.context import StudyContext
from gimbal_sim.reproduce.records import (
    ELEVATION,
    error_variance,
    filtered,
    make_filters,
    random_rate,
    sensor_record,
    sine_rate,
)
from gimbal_sim.reproduce.results import Comparison, StudyResult, figure
from gimbal_sim.sensors import load_preset
from gimbal_sim.units import DEG

NAME = "dynamic"
TITLE = "Dynamic filtering (§3.3.2, §4.1.2)"
DT = 1e-3
SINE = (2.0, 1.0)  # deg/s, Hz: the paper's command
RANDOM = (2.0, 10.0)  # deg/s rms, Hz bandwidth: chosen
WINDOW = 0.25  # s
BATCH = 2


def convergence_time(error: np.ndarray, dt: float) -> float:
    """When the windowed error power last leaves 2× its second-half mean (s), see module doc."""
    half = error.shape[1] // 2
    centred = error - error[:, half:].mean(axis=1, keepdims=True)
    power = ndimage.uniform_filter1d(np.mean(centred**2, axis=0), int(WINDOW / dt))
    above = np.flatnonzero(power > 2.0 * power[half:].mean())
    above = above[above < half]
    return float((above[-1] + 1) * dt) if above.size else 0.0


def run(
    ctx: StudyContext, flp_order: int = DEFAULT_ORDER, flp_step: float = DEFAULT_STEP_SIZE
) -> StudyResult:
    ticks = int(ctx.pick(quick=6.0, full=60.0) / DT)
    cases = {
        "sim": ("paper-sim", sine_rate(BATCH, ticks, DT, SINE[0] * DEG, SINE[1])),
        "exp": ("paper-experiment", sine_rate(BATCH, ticks, DT, SINE[0] * DEG, SINE[1])),
        "random": (
            "paper-experiment",
            random_rate(BATCH, ticks, DT, RANDOM[0] * DEG, RANDOM[1], ctx.rng("random motion")),
        ),
    }
    result = StudyResult(NAME)
    result.parameters = {
        "seconds": ticks * DT,
        "batch": BATCH,
        "sine_deg_per_s_hz": SINE,
        "random_rms_deg_per_s_bandwidth_hz": RANDOM,
        "flp_order": flp_order,
        "flp_step_size": flp_step,
    }
    result.chosen = {
        "random motion": (
            f"the hand-driven motion is not described: white noise low-passed at {RANDOM[1]} Hz "
            f"(4th-order Butterworth), {RANDOM[0]} deg/s rms"
        )
    }
    fig, axes = figure(3, 2, (12.0, 9.0))
    data = {}
    for row, (key, (preset, motion)) in enumerate(cases.items()):
        sensors = load_preset(preset)
        record = sensor_record(sensors, motion, ctx.rng(key))
        outputs = filtered(make_filters(sensors, flp_order, flp_step), record, DT)
        half = ticks // 2
        raw = record.gyro[:, :, 1]
        case = {
            "preset": preset,
            "variance_deg2_per_s2": {"raw": error_variance(raw, motion.rate, half) / DEG**2},
            "convergence_s": {},
        }
        show = motion.time <= 2.0
        axes[row, 0].plot(
            motion.time[show], raw[0, show] / DEG, color="0.75", lw=0.5, label="raw gyro"
        )
        for name, e in outputs.items():
            rate = e.rate[:, :, ELEVATION]
            case["variance_deg2_per_s2"][name] = error_variance(rate, motion.rate, half) / DEG**2
            case["convergence_s"][name] = convergence_time(rate - motion.rate, DT)
            axes[row, 0].plot(motion.time[show], rate[0, show] / DEG, lw=0.8, label=name)
            power = (
                ndimage.uniform_filter1d(
                    np.mean((rate - motion.rate) ** 2, axis=0), int(WINDOW / DT)
                )
                / DEG**2
            )
            axes[row, 1].semilogy(motion.time, power, lw=0.8, label=name)
        axes[row, 0].plot(
            motion.time[show], motion.rate[0, show] / DEG, "k", lw=1, label="true rate"
        )
        axes[row, 0].set(xlabel="t (s)", ylabel="deg/s", title=f"{key}: {preset}")
        axes[row, 1].set(
            xlabel="t (s)", ylabel="error power ((deg/s)², 250 ms window)", title="convergence"
        )
        axes[row, 0].legend(fontsize=6, loc="upper right")
        axes[row, 1].legend(fontsize=6)
        data[key] = case
    result.save(fig, ctx.out, "dynamic.png")
    result.data = data
    result.add(*_comparisons(data))
    return result


def _comparisons(data: dict) -> list[Comparison]:
    out = [
        Comparison(
            "sim.dynamic.command",
            SINE[0],
            "2 deg/s, 1 Hz (used as given)",
            None,
            "the prescribed true rate",
        )
    ]
    for key in ("sim", "exp"):
        v, c = data[key]["variance_deg2_per_s2"], data[key]["convergence_s"]
        holds = v["kalman"] < v["flp"] < v["raw"]
        note = (
            f"20 Hz low-pass {v['lowpass']:.3g}; the FLP (K = 64) lags the moving rate, "
            "the Kalman follows it through α_acc"
        )
        out += [
            Comparison(
                f"{key}.dynamic.raw_variance",
                v["raw"],
                "Kalman < FLP < raw",
                holds,
                "the raw error is the injected noise; the paper's 0.56 in the experiment "
                "exceeds its static 0.323 (its gyro noise grew in motion; ours does not)"
                if key == "exp"
                else "the injected noise",
            ),
            Comparison(
                f"{key}.dynamic.kalman_variance", v["kalman"], "Kalman < FLP < raw", holds, note
            ),
            Comparison(f"{key}.dynamic.flp_variance", v["flp"], "Kalman < FLP < raw", holds, note),
        ]
        if key == "sim":
            out.append(
                Comparison(
                    "sim.dynamic.kalman_converges_faster",
                    f"Kalman {c['kalman']:.3g} s, FLP {c['flp']:.3g} s",
                    "Kalman converges faster than FLP",
                    c["kalman"] < c["flp"],
                    "convergence time as in the module docstring",
                )
            )
    r = data["random"]["variance_deg2_per_s2"]
    out.append(
        Comparison(
            "exp.random.kalman_better",
            f"Kalman {r['kalman']:.3g}, FLP {r['flp']:.3g} (deg/s)²",
            "Kalman better than FLP on random motion",
            r["kalman"] < r["flp"],
            f"raw {r['raw']:.3g}, 20 Hz low-pass {r['lowpass']:.3g}",
        )
    )
    return out
