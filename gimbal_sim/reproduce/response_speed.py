"""Study 4, response speed (§4.1.2): how far each filter's output lags the true rate.

On ``paper-experiment`` sensors: (a) the random motion of the dynamic study,
each output's delay behind the true rate by cross-correlation
(:func:`~gimbal_sim.reproduce.timing.correlation_lag`); (b) a 10 °/s rate
step at t₀ (after the filters settled), each output averaged over a batch of
gimbals (to beat the noise down), its pre-step mean removed, and the time to
63 % of the step (:func:`~gimbal_sim.reproduce.timing.rise_to`). Compared:
the Kalman, the FLP, the paper's 20 Hz 2nd-order low-pass and a 2nd-order
Butterworth whose white-noise gain Σh² equals the Kalman's static variance
ratio (the low-pass "of similar smoothing"). The paper: Kalman and FLP lead
the low-pass by about 0.01 s.
"""

from __future__ import annotations

import numpy as np
from scipy import optimize, signal

from gimbal_sim.filters import LowPassFilter, LowPassSpec
from gimbal_sim.filters.prediction import DEFAULT_ORDER, DEFAULT_STEP_SIZE
from gimbal_sim.reproduce.context import StudyContext
from gimbal_sim.reproduce.records import (
    ELEVATION,
    Motion,
    error_variance,
    filtered,
    make_filters,
    random_rate,
    sensor_record,
    still,
)
from gimbal_sim.reproduce.results import Comparison, StudyResult, figure
from gimbal_sim.reproduce.timing import correlation_lag, rise_to
from gimbal_sim.sensors import SensorSuiteSpec, load_preset
from gimbal_sim.units import DEG

NAME = "response"
TITLE = "Response speed (§4.1.2)"
DT = 1e-3
STEP = 10.0  # deg/s
MOST_LAG = 0.1  # s


def white_noise_gain(cutoff: float) -> float:
    """Σh² of the 2nd-order Butterworth low-pass at ``cutoff`` Hz (1 kHz)."""
    sos = signal.butter(2, cutoff, fs=1.0 / DT, output="sos")
    impulse = np.zeros(4000)
    impulse[0] = 1.0
    return float(np.sum(signal.sosfilt(sos, impulse) ** 2))


def step_motion(batch: int, ticks: int, start: int) -> Motion:
    """A rate step of STEP at tick ``start``: θ its ramp, α its one-sample impulse."""
    rate = np.zeros((batch, ticks))
    rate[:, start:] = STEP * DEG
    angle = np.cumsum(rate, axis=1) * DT - rate * DT
    acceleration = np.zeros((batch, ticks))
    acceleration[:, start] = STEP * DEG / DT
    return Motion(angle, rate, acceleration, DT)


def run(
    ctx: StudyContext, flp_order: int = DEFAULT_ORDER, flp_step: float = DEFAULT_STEP_SIZE
) -> StudyResult:
    """The study: each filter's lag behind a random rate (cross-correlation) and its 63 %
    rise after a rate step, against the 20 Hz low-pass and a low-pass matched to the
    Kalman's noise gain."""
    sensors = load_preset("paper-experiment")
    result = StudyResult(NAME)
    ratio, matched = _matched_cutoff(ctx, sensors, flp_order, flp_step)

    def all_filters():
        out = make_filters(sensors, flp_order, flp_step)
        out["lowpass matched"] = LowPassFilter(LowPassSpec(cutoff_hz=matched))
        return out

    ticks = int(ctx.pick(quick=5.0, full=30.0) / DT)
    motion = random_rate(2, ticks, DT, 2.0 * DEG, 10.0, ctx.rng("random motion"))
    outputs = filtered(all_filters(), sensor_record(sensors, motion, ctx.rng("random")), DT)
    half = ticks // 2
    lags = {
        name: correlation_lag(e.rate[:, half:, ELEVATION], motion.rate[:, half:], DT, MOST_LAG)
        for name, e in outputs.items()
    }
    batch = ctx.pick(quick=8, full=32)
    start = int(ctx.pick(quick=1.0, full=2.0) / DT)
    steps = step_motion(batch, start + int(0.3 / DT), start)
    stepped = filtered(all_filters(), sensor_record(sensors, steps, ctx.rng("step")), DT)
    responses, rise = {}, {}
    for name, e in stepped.items():
        mean = e.rate[:, :, ELEVATION].mean(axis=0)
        y = (mean - mean[start - 200 : start].mean()) / (STEP * DEG)
        responses[name] = y[start - 20 :]
        rise[name] = rise_to(y[start:], DT)
    lead = {name: lags["lowpass"] - lags[name] for name in ("kalman", "flp")}
    result.parameters = {
        "random_seconds": ticks * DT,
        "step_deg_per_s": STEP,
        "step_batch": batch,
        "matched_lowpass_cutoff_hz": matched,
        "kalman_static_variance_ratio": ratio,
    }
    result.data = {"correlation_lag_s": lags, "rise_63_s": rise, "lead_over_lowpass_s": lead}
    _plot(result, ctx, responses, rise, batch, motion, outputs, lags)
    result.add(
        Comparison(
            "setup.lowpass_bandwidth",
            20.0,
            "2nd-order 20 Hz low-pass (used as given)",
            None,
            f"also a matched low-pass at {matched:.3g} Hz (the Kalman's noise gain)",
        ),
        Comparison(
            "exp.response.lead",
            lead["kalman"],
            "Kalman and FLP lead the 20 Hz low-pass",
            lead["kalman"] > 0 and lead["flp"] > 0,
            f"Kalman lead by cross-correlation; FLP lead {lead['flp']:.3g} s; 63 % step "
            f"times: Kalman {rise['kalman'] * 1e3:.3g} ms, FLP {rise['flp'] * 1e3:.3g} ms, "
            f"20 Hz low-pass {rise['lowpass'] * 1e3:.3g} ms, matched "
            f"{matched:.3g} Hz low-pass {rise['lowpass matched'] * 1e3:.3g} ms",
        ),
    )
    return result


def _matched_cutoff(
    ctx: StudyContext, sensors: SensorSuiteSpec, flp_order: int, flp_step: float
) -> tuple[float, float]:
    """The Kalman's static noise gain (its error variance over the raw gyro's, at rest)
    and the cutoff (Hz) of the 2nd-order low-pass with the same white-noise gain."""
    ticks = int(ctx.pick(quick=4.0, full=20.0) / DT)
    rest = still(2, ticks, DT)
    record = sensor_record(sensors, rest, ctx.rng("static"))
    (kalman_rest,) = filtered(
        {"kalman": make_filters(sensors, flp_order, flp_step)["kalman"]}, record, DT
    ).values()
    ratio = error_variance(kalman_rest.rate[:, :, ELEVATION], rest.rate, ticks // 2) / (
        error_variance(record.gyro[:, :, 1], rest.rate, ticks // 2)
    )
    return ratio, float(optimize.brentq(lambda f: white_noise_gain(f) - ratio, 0.2, 450.0))


def _plot(
    result: StudyResult,
    ctx: StudyContext,
    responses: dict,
    rise: dict,
    batch: int,
    motion: Motion,
    outputs: dict,
    lags: dict,
) -> None:
    """response.png: the mean step responses, and a second of the random motion with each
    filter's output (from the middle of the record, where the lags are measured)."""
    half = len(motion.time) // 2
    fig, axes = figure(1, 2, (11.0, 4.0))
    t = (np.arange(responses["kalman"].size) - 20) * DT
    for name, y in responses.items():
        axes[0, 0].plot(t * 1e3, y, label=f"{name}: 63 % at {rise[name] * 1e3:.1f} ms")
    axes[0, 0].axhline(0.63, color="0.5", ls=":")
    axes[0, 0].set(
        xlabel="t − t_step (ms)",
        ylabel="normalized output",
        title=f"{STEP:g} °/s step (mean of {batch} gimbals)",
    )
    axes[0, 0].legend(fontsize=7)
    window = (motion.time >= motion.time[half]) & (motion.time < motion.time[half] + 1.0)
    axes[0, 1].plot(
        motion.time[window], motion.rate[0, window] / DEG, "k", lw=1.2, label="true rate"
    )
    for name, e in outputs.items():
        axes[0, 1].plot(
            motion.time[window],
            e.rate[0, window, ELEVATION] / DEG,
            lw=0.7,
            label=f"{name}: lag {lags[name] * 1e3:.1f} ms",
        )
    axes[0, 1].set(xlabel="t (s)", ylabel="deg/s", title="random motion (paper-experiment)")
    axes[0, 1].legend(fontsize=7)
    result.save(fig, ctx.out, "response.png")
