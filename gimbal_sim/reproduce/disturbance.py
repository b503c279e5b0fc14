"""Study 6, disturbance rejection (§4.2): carrier motion at zero rate command.

1. The paper's test: a carrier pitch sine (amplitude lost; chosen 2°, 1 Hz,
   the ``sway`` scenario's pitch, a parameter), ``paper-experiment``
   sensors, the shipped gimbal, the same default PI gains with and without
   the Kalman; the line-of-sight angle-error variance about the elevation
   axis (:func:`gimbal_sim.analysis.metrics.loop_metrics`, deg²), and that of the
   error with its linear trend removed (the raw gyro's uncorrected drift
   turns the unfiltered platform at a constant rate, which the trend holds).
2. Beyond the paper: the isolation ratio |ω/ω_c| (dB) by stepped sines,
   one frequency per gimbal of one batch (:class:`SteppedSines`), carrier
   pitch rate 2 °/s, on the linear plant with noise-free sensors (the
   Kalman's noise levels those of paper-experiment, σ_θ the moving-base one), for each
   filter, beside
   :func:`gimbal_sim.analysis.linear.isolation` (the model of ``tests/test_loop.py``
   with the loop's delay, hold, motor lag and filter; the FLP at each
   gimbal's final weights), for the PI rate loop. The Kalman's linear model
   takes the gain of the filter's age at the middle of each lock-in window
   (its drift gains are still far from K∞ in a run of seconds) and the
   pair's reading of the carrier's acceleration, the lever measured on the
   record (:func:`carrier_lever`).

The §4.2 verdict is taken on the detrended pointing error (:func:`detrend`)
with each system's elevation gains retuned by :func:`gimbal_sim.tuning.tune`
(:func:`~gimbal_sim.reproduce.loops.retuned_gains`); the default gains and
the raw (undetrended) values are in the note.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from gimbal_sim.analysis import linear
from gimbal_sim.analysis.metrics import axis_signals, loop_metrics
from gimbal_sim.control import RateControllerSpec
from gimbal_sim.filters import make_filter
from gimbal_sim.filters.kalman import FusionKalmanSpec
from gimbal_sim.reproduce import loops
from gimbal_sim.reproduce.context import StudyContext
from gimbal_sim.reproduce.records import ELEVATION
from gimbal_sim.reproduce.results import Comparison, StudyResult, figure
from gimbal_sim.scenario.loader import Scenario
from gimbal_sim.sensors import SensorSuiteSpec, load_preset
from gimbal_sim.signals import CARRIER_CHANNELS
from gimbal_sim.units import DEG
from gimbal_sim.validation import require_int

NAME = "disturbance"
TITLE = "Disturbance rejection (§4.2)"
PITCH = CARRIER_CHANNELS.index("pitch")
FILTERS = ("passthrough", "lowpass", "flp", "kalman")
SETTLE = 0.5


class SteppedSines:
    """Carrier pitch rate A·cos(2πf_i t) for gimbal i: one frequency per gimbal (a Profile)."""

    def __init__(self, frequency: np.ndarray, amplitude: float) -> None:
        self.w = 2.0 * math.pi * np.asarray(frequency, dtype=float)
        self.amplitude = amplitude

    def reset(self, batch, rng, indices=None) -> None:
        """Nothing random; the batch must hold one gimbal per frequency."""

    def evaluate(self, time: np.ndarray):
        zeros = np.zeros((time.size, len(CARRIER_CHANNELS)))
        position, velocity, acceleration = zeros.copy(), zeros.copy(), zeros.copy()
        phase = self.w * time
        position[:, PITCH] = self.amplitude / self.w * np.sin(phase)
        velocity[:, PITCH] = self.amplitude * np.cos(phase)
        acceleration[:, PITCH] = -self.amplitude * self.w * np.sin(phase)
        return position, velocity, acceleration


def loops_dt(record) -> float:
    """The record's tick (s)."""
    return float(record.arrays["time"][0, 1] - record.arrays["time"][0, 0])


def detrend(x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``x`` (B, T) minus its least-squares line in ``t`` (T,), and the slopes (B,).

    The pointing error of a loop fed by an uncorrected gyro drift b grows as
    −b·t; the line holds that drift, the residual what the loop itself leaves.
    """
    design = np.stack([t - t.mean(), np.ones_like(t)], axis=1)
    coefficients, *_ = np.linalg.lstsq(design, x.T, rcond=None)
    return x - (design @ coefficients).T, coefficients[0]


def window_age(t: np.ndarray, frequency: float, dt: float) -> int:
    """Filter age (ticks since reset) at the middle of :func:`lock_in`'s window at f."""
    periods = math.floor((t[-1] - t[0]) * frequency)
    return round((t[-1] - 0.5 * periods / frequency) / dt)


def carrier_lever(arrays: dict, keep: np.ndarray, frequency: np.ndarray) -> float:
    """ℓ (m): the elevation pair's common mode (a₊ + a₋)/2 over the carrier's pitch acceleration.

    Per gimbal i, Re of the lock-in ratio at its frequency f_i ≤ 30 Hz, the
    acceleration being dω_c/dt of the carrier's realized pitch rate; the median.
    It is the lever through which θ_acc reads the carrier's motion
    (:func:`gimbal_sim.analysis.linear.isolation`).
    """
    t = arrays["time"][0, keep]
    pairs = arrays["accel_pairs"][:, keep, ELEVATION]
    common = 0.5 * (pairs[:, :, 0] + pairs[:, :, 1])
    acceleration = np.gradient(arrays["carrier_velocity"][:, keep, PITCH], t, axis=1)
    ratios = [
        (lock_in(common[i], t, f) / lock_in(acceleration[i], t, f)).real
        for i, f in enumerate(frequency)
        if f <= 30.0
    ]
    return float(np.median(ratios))


def lock_in(x: np.ndarray, t: np.ndarray, frequency: float) -> complex:
    """Complex amplitude of x at ``frequency`` over the last whole periods of t."""
    periods = math.floor((t[-1] - t[0]) * frequency)
    keep = t >= t[-1] - periods / frequency
    return complex(2.0 * np.mean(x[keep] * np.exp(-2j * np.pi * frequency * t[keep])))


def run(
    ctx: StudyContext,
    amplitude_deg: float = 2.0,
    frequency_hz: float = 1.0,
    moving_base_angle_noise_deg: float = 20.0,
    tuning_budget: int = 30,
) -> StudyResult:
    """The study; ``tuning_budget`` candidates per system for the retuned gains (CMA-ES;
    a quick run a third of it, at least 12: two CMA generations)."""
    require_int("disturbance.tuning_budget", tuning_budget, 12, 10_000)
    tuning_budget = ctx.pick(quick=max(12, tuning_budget // 3), full=tuning_budget)
    sensors = load_preset("paper-experiment")
    result = StudyResult(NAME)
    duration = ctx.pick(quick=3.0, full=10.0)
    carrier = [
        {
            "type": "sine",
            "channel": "pitch",
            "amplitude_deg": amplitude_deg,
            "frequency_hz": frequency_hz,
        }
    ]
    fig, axes = figure(1, 2, (11.0, 4.0))
    moving = replace(loops.kalman_for(sensors), angle_noise=moving_base_angle_noise_deg * DEG)
    sway = {}
    for system, (scn, gains) in _sway_systems(
        ctx, sensors, carrier, moving, tuning_budget
    ).items():
        sway[system], t, residual = _sway_case(ctx, system, scn, gains, duration)
        axes[0, 0].plot(t, residual[0] / DEG, lw=0.8, label=system)
    axes[0, 0].set(
        xlabel="t (s)",
        ylabel="LOS angle error, detrended (deg)",
        title=f"carrier pitch {amplitude_deg:g}°, {frequency_hz:g} Hz",
    )
    axes[0, 0].legend(fontsize=7)
    isolation = _isolation(ctx, sensors, axes[0, 1], moving_base_angle_noise_deg * DEG)
    result.save(fig, ctx.out, "disturbance.png")
    result.parameters = {
        "amplitude_deg": amplitude_deg,
        "frequency_hz": frequency_hz,
        "seconds": duration,
        "isolation_rate_amplitude_deg_per_s": 2.0,
        "tuning_budget": tuning_budget,
        "tuning": "gimbal_sim.tuning.tune, CMA-ES over kp_elevation, ki_elevation, 2 seeds, "
        "angle_weight 0",
        "verdict_quantity": "detrended LOS angle-error variance, retuned gains",
    }
    result.chosen = {
        "amplitude_deg, frequency_hz": (
            f"the paper's disturbance is lost: carrier pitch {amplitude_deg:g}° at "
            f"{frequency_hz:g} Hz (the sway scenario's)"
        ),
        "moving_base_angle_noise_deg": (
            f"on a moving carrier θ_acc also reads the carrier's linear acceleration (here "
            f"up to r·A·(2πf)²/g ≈ 1.8°, r = 0.22 m): the Kalman is told σ_θ = "
            f"{moving_base_angle_noise_deg:g}° (its still-base default is ~0.07°)"
        ),
    }
    result.data = {"sway": sway, "isolation": isolation}
    result.add(*_sway_comparisons(sway, duration - SETTLE))
    result.add(*_isolation_comparisons(isolation))
    return result


def _sway_systems(
    ctx: StudyContext,
    sensors: SensorSuiteSpec,
    carrier: list[dict],
    moving: FusionKalmanSpec,
    tuning_budget: int,
) -> dict[str, tuple[Scenario, dict[str, float] | None]]:
    """The five systems of the sway test, each a scenario and its retuned gains (None: the
    shipped defaults): unfiltered and filtered (the Kalman told the moving-base angle noise
    ``moving``), the Kalman with its still-base angle noise, and the first two retuned."""
    filters = {"unfiltered": "passthrough", "filtered": moving}
    scenarios = {
        name: loops.scenario("static", sensors, "passthrough", carrier=carrier).with_stages(
            filter=value
        )
        for name, value in filters.items()
    }
    retuned = {
        name: loops.retuned_gains(scn, ctx.quick, tuning_budget, ctx.seed)
        for name, scn in scenarios.items()
    }
    return {
        "unfiltered": (scenarios["unfiltered"], None),
        "filtered": (scenarios["filtered"], None),
        "filtered, still-base angle noise": (
            loops.scenario("static", sensors, "kalman", carrier=carrier),
            None,
        ),
        "unfiltered, retuned": (scenarios["unfiltered"], retuned["unfiltered"]),
        "filtered, retuned": (scenarios["filtered"], retuned["filtered"]),
    }


def _sway_case(
    ctx: StudyContext,
    system: str,
    scn: Scenario,
    gains: dict[str, float] | None,
    duration: float,
) -> tuple[dict, np.ndarray, np.ndarray]:
    """One system on the swaying carrier: its pointing-error variances (deg², raw and
    detrended), drift rate and the detrended angle its own rate estimate implies; with the
    time (T,) and the detrended elevation angle error (B, T) after settling, rad."""
    per_gimbal = {} if gains is None else {k: np.full(2, v) for k, v in gains.items()}
    record = loops.run(
        scn.build(),
        duration,
        2,
        ctx.rng(system.split(",")[0] if gains else system),
        progress=ctx.progress,
        label=f"{NAME} {system}",
        **per_gimbal,
    )
    metrics = loop_metrics(record, settle=SETTLE)
    s = axis_signals(record, SETTLE)
    angle = s["angle_error"][:, :, ELEVATION]
    t = s["time"][0]
    residual, slope = detrend(angle, t)
    keep = record.arrays["time"][0] >= SETTLE
    estimate_error = (
        record.arrays["estimated_rate"][:, keep, ELEVATION] - s["rate_error"][:, :, ELEVATION]
    )
    believed, _ = detrend(np.cumsum(estimate_error, axis=1) * loops_dt(record), t)
    case = {
        "estimate_error_angle_variance_deg2": float(np.var(believed, axis=1).mean() / DEG**2),
        "angle_error_variance_deg2": metrics["angle_error_variance_deg2"]["elevation"],
        "detrended_variance_deg2": float(np.var(residual, axis=1).mean() / DEG**2),
        "drift_rate_deg_per_s": float(slope.mean() / DEG),
        "gains": gains or {"kp": loops.gains(scn).kp[1], "ki": loops.gains(scn).ki[1]},
    }
    return case, t, residual


def _isolation_comparisons(isolation: dict) -> list[Comparison]:
    """Each filter's stepped-sine isolation against the linear model's (f ≤ 30 Hz)."""
    return [
        Comparison(
            f"beyond.isolation.{name}",
            v["worst_deviation_db"],
            "stepped-sine isolation within 2 dB of the linear model (f ≤ 30 Hz)",
            v["worst_deviation_db"] <= 2.0,
            "largest |simulated − linear| (dB)"
            + (
                f"; the cause: the Kalman's drift gains fall like 1/k (its drifts are "
                "near-constants) and are far from K∞ within the run, so its angle column "
                "H_θ, which lets θ_acc's reading of the carrier's acceleration (lever "
                f"{v['angle_lever_m']:.3g} m, measured on the pair's common mode) into the "
                f"loop, is much larger than at K∞. At K∞ the model is "
                f"{v['worst_deviation_steady_gain_db']:.3g} dB off; with the gain of the "
                "age at the middle of each lock-in window, the value here; the rest is the "
                "gain changing across the window"
                if name == "kalman"
                else ""
            ),
        )
        for name, v in isolation.items()
    ]


def _sway_comparisons(sway: dict, seconds: float) -> list[Comparison]:
    """The §4.2 verdict: detrended pointing-error variance with each system's retuned gains."""
    u, f = sway["unfiltered, retuned"], sway["filtered, retuned"]
    same_u, same_f = sway["unfiltered"], sway["filtered"]
    still_base = sway["filtered, still-base angle noise"]
    ramp = (same_u["drift_rate_deg_per_s"] * seconds) ** 2 / 12.0
    note = (
        f"detrended (the uncorrected gyro drift turns the unfiltered platform at "
        f"{same_u['drift_rate_deg_per_s']:.3g} deg/s: a ramp of variance (b·{seconds:g} s)²/12 "
        f"= {ramp:.3g} deg², against the undetrended {same_u['angle_error_variance_deg2']:.3g}); "
        f"retuned by gimbal_sim.tuning: unfiltered kp {u['gains']['kp']:.3g}, ki "
        f"{u['gains']['ki']:.3g}; filtered kp {f['gains']['kp']:.3g}, ki {f['gains']['ki']:.3g}. "
        f"Same default gains, detrended: {same_u['detrended_variance_deg2']:.3g} vs "
        f"{same_f['detrended_variance_deg2']:.3g} deg²; the Kalman with its still-base angle "
        f"noise {still_base['detrended_variance_deg2']:.3g} deg² (θ_acc corrupted by the "
        "carrier's acceleration). The loop holds its rate estimate, not the truth: the "
        "integrated estimate error, detrended, is "
        f"{u['estimate_error_angle_variance_deg2']:.3g} (unfiltered) and "
        f"{f['estimate_error_angle_variance_deg2']:.3g} deg² (filtered), beside the pointing "
        "errors above. The paper's disturbance amplitude is lost, so the "
        "magnitudes are not comparable"
    )
    holds = f["detrended_variance_deg2"] < u["detrended_variance_deg2"]
    return [
        Comparison(
            "exp.disturbance.unfiltered_variance",
            u["detrended_variance_deg2"],
            "filtered < unfiltered",
            holds,
            note,
        ),
        Comparison(
            "exp.disturbance.filtered_variance",
            f["detrended_variance_deg2"],
            "filtered < unfiltered",
            holds,
            note,
        ),
    ]


def _per_gimbal_db(
    axis: linear.AxisModel,
    kp: float,
    ki: float,
    rows: list[np.ndarray],
    frequency: np.ndarray,
    lever: float,
) -> np.ndarray:
    """20·log10|ω/ω_c| (dB) of :func:`gimbal_sim.analysis.linear.isolation` at each gimbal's
    frequency, with the filter row that gimbal had (``rows[i]``, at that frequency: its
    FLP weights, its Kalman gain's age)."""
    return np.array(
        [
            20
            * np.log10(
                abs(linear.isolation(axis, kp, ki, row, np.array([f]), angle_lever=lever)[0])
            )
            for row, f in zip(rows, frequency, strict=True)
        ]
    )


def _isolation(ctx: StudyContext, noise_of, ax, angle_noise: float) -> dict:
    """Each filter's isolation |ω_LOS/ω_carrier| (dB) on the linear plant, one gimbal per
    stepped-sine frequency, beside the linear model's; drawn on ``ax``."""
    frequency = np.geomspace(
        *ctx.pick(quick=(0.5, 100.0), full=(0.1, 100.0)), ctx.pick(quick=5, full=10)
    )
    duration = SETTLE + 1.05 / frequency[0]  # a whole period of the lowest after settling
    ideal = load_preset("ideal")
    out = {}
    for index, name in enumerate(FILTERS):
        # a Kalman needs noise levels the ideal sensors lack: it comes from noise_of below
        built = "passthrough" if name == "kalman" else name
        scn = loops.scenario("static", ideal, built, parameters=loops.LINEAR)
        loop = scn.build()
        loop.carrier = SteppedSines(frequency, 2.0 * DEG)
        loops.with_filter(loop, name, noise_of)
        if name == "kalman":
            kalman = replace(loops.fixed_noise_kalman(noise_of), angle_noise=angle_noise)
            loop.filter = make_filter(kalman, geometry=loop.plant.geometry)
        record = loops.run(
            loop,
            duration,
            frequency.size,
            ctx.rng(name),
            progress=ctx.progress,
            label=f"isolation {name}",
        )
        a = record.arrays
        keep = a["time"][0] >= SETTLE
        t = a["time"][0, keep]
        simulated = np.array(
            [
                20
                * np.log10(
                    abs(lock_in(a["true_rate"][i, keep, 1], t, f))
                    / abs(lock_in(a["carrier_velocity"][i, keep, PITCH], t, f))
                )
                for i, f in enumerate(frequency)
            ]
        )
        lever = carrier_lever(a, keep, frequency)
        predicted, steady, dense, curve = _linear_isolation(
            name, loop, loops.gains(scn), frequency, t, lever
        )
        low = frequency <= 30.0
        out[name] = {
            "frequency_hz": frequency,
            "simulated_db": simulated,
            "linear_db": predicted,
            "worst_deviation_db": float(np.max(np.abs(simulated - predicted)[low])),
            "angle_lever_m": lever,
            "worst_deviation_steady_gain_db": float(np.max(np.abs(simulated - steady)[low])),
        }
        color = f"C{index}"
        ax.semilogx(frequency, simulated, "o", color=color, label=f"{name} simulated")
        if curve is not None:
            ax.semilogx(dense, curve, "-", color=color, lw=1, label=f"{name} linear")
        else:
            ax.semilogx(frequency, predicted, "--", color=color, lw=1, label=f"{name} linear")
    ax.set(
        xlabel="carrier pitch frequency (Hz)",
        ylabel="|ω_LOS / ω_carrier| (dB)",
        title="isolation, PI, stepped sines (linear plant)",
    )
    ax.legend(fontsize=6)
    return out


def _linear_isolation(
    name: str,
    loop,
    gains: RateControllerSpec,
    frequency: np.ndarray,
    t: np.ndarray,
    lever: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """The linear model's isolation (dB) at each gimbal's ``frequency`` with the filter
    row that gimbal had (the FLP's weights; the Kalman's gain of the age at the middle of
    its lock-in window), the same at the steady filter (the FLP's: its own), and the dense
    frequencies and steady curve to draw (None for the FLP, whose rows differ by gimbal)."""
    axis = linear.AxisModel.of_plant(loop.plant, "elevation", loop.dt)
    kp, ki = gains.kp[ELEVATION], gains.ki[ELEVATION]
    dense = np.geomspace(frequency[0], frequency[-1], 200)
    if name == "flp":
        weights = loop.filter.weights[:, ELEVATION]
        rows = [
            linear.fir_row(w, np.array([f]), loop.dt)
            for w, f in zip(weights, frequency, strict=True)
        ]
        predicted = _per_gimbal_db(axis, kp, ki, rows, frequency, lever)
        return predicted, predicted, dense, None
    row = linear.filter_row(loop.filter, ELEVATION, dense, loop.dt)
    response = linear.isolation(axis, kp, ki, row, dense, angle_lever=lever)
    curve = 20 * np.log10(np.abs(response))
    steady = np.interp(np.log(frequency), np.log(dense), curve)
    if name != "kalman":
        return steady, steady, dense, curve
    rows = [
        linear.kalman_row(
            loop.filter.model,
            ELEVATION,
            np.array([f]),
            loop.dt,
            loop.filter.schedule.gain(window_age(t, f, loop.dt)),
        )
        for f in frequency
    ]
    return _per_gimbal_db(axis, kp, ki, rows, frequency, lever), steady, dense, curve
