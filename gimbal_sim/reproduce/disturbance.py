"""Study 6, disturbance rejection (§4.2): carrier motion at zero rate command.

1. The paper's test: a carrier pitch sine (amplitude lost; chosen 2°, 1 Hz,
   the ``sway`` scenario's pitch, a parameter), ``paper-experiment``
   sensors, the shipped gimbal, the same default PI gains with and without
   the Kalman; the line-of-sight angle-error variance about the elevation
   axis (:func:`gimbal_sim.metrics.loop_metrics`, deg²), and that of the
   error with its linear trend removed (the raw gyro's uncorrected drift
   turns the unfiltered platform at a constant rate, which the trend holds).
2. Beyond the paper: the isolation ratio |ω/ω_c| (dB) by stepped sines,
   one frequency per gimbal of one batch (:class:`SteppedSines`), carrier
   pitch rate 2 °/s, on the linear plant with noise-free sensors (the
   Kalman's noise levels those of paper-experiment, σ_θ the moving-base one), for each
   filter, beside
   :func:`gimbal_sim.linear.isolation` (the model of ``tests/test_loop.py``
   with the loop's delay, hold, motor lag and filter; the FLP at each
   gimbal's final weights), for the PI rate loop.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from gimbal_sim import linear
from gimbal_sim.filters import make_filter
from gimbal_sim.metrics import axis_signals, loop_metrics
from gimbal_sim.reproduce import loops
from gimbal_sim.reproduce.context import StudyContext
from gimbal_sim.reproduce.records import ELEVATION
from gimbal_sim.reproduce.results import Comparison, StudyResult, figure
from gimbal_sim.sensors import load_preset
from gimbal_sim.signals import CARRIER_CHANNELS
from gimbal_sim.units import DEG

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
) -> StudyResult:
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
    sway = {}
    fig, axes = figure(1, 2, (11.0, 4.0))
    moving = replace(loops.kalman_for(sensors), angle_noise=moving_base_angle_noise_deg * DEG)
    systems = {**loops.SYSTEMS, "filtered, still-base angle noise": "kalman"}
    for system, filt in systems.items():
        scn = loops.scenario("static", sensors, filt, carrier=carrier)
        if system == "filtered":
            scn = scn.with_stages(filter=moving)
        record = loops.run(
            scn.build(),
            duration,
            2,
            ctx.rng(system),
            progress=ctx.progress,
            label=f"{NAME} {system}",
        )
        metrics = loop_metrics(record, settle=SETTLE)
        s = axis_signals(record, SETTLE)
        angle = s["angle_error"][:, :, ELEVATION]
        t = s["time"][0]
        trend = np.array([np.polyval(np.polyfit(t, a, 1), t) for a in angle])
        sway[system] = {
            "angle_error_variance_deg2": metrics["angle_error_variance_deg2"]["elevation"],
            "detrended_variance_deg2": float(np.var(angle - trend, axis=1).mean() / DEG**2),
            "drift_rate_deg_per_s": float(np.mean(np.polyfit(t, angle.T, 1)[0]) / DEG),
        }
        axes[0, 0].plot(t, angle[0] / DEG, lw=0.8, label=system)
    axes[0, 0].set(
        xlabel="t (s)",
        ylabel="LOS angle error (deg)",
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
    u, f = sway["unfiltered"], sway["filtered"]
    still_base = sway["filtered, still-base angle noise"]
    note = (
        f"detrended: {u['detrended_variance_deg2']:.3g} vs {f['detrended_variance_deg2']:.3g}"
        f" deg²; the unfiltered platform turns at {u['drift_rate_deg_per_s']:.3g} deg/s "
        "(the raw gyro's drift, uncorrected); with the still-base angle noise the Kalman "
        f"gives {still_base['angle_error_variance_deg2']:.3g} deg² (θ_acc corrupted by the "
        "carrier's acceleration); the paper's disturbance amplitude is lost, so the "
        "magnitudes are not comparable"
    )
    holds = f["angle_error_variance_deg2"] < u["angle_error_variance_deg2"]
    result.add(
        Comparison(
            "exp.disturbance.unfiltered_variance",
            u["angle_error_variance_deg2"],
            "filtered < unfiltered",
            holds,
            note,
        ),
        Comparison(
            "exp.disturbance.filtered_variance",
            f["angle_error_variance_deg2"],
            "filtered < unfiltered",
            holds,
            note,
        ),
    )
    for name, v in isolation.items():
        result.add(
            Comparison(
                f"beyond.isolation.{name}",
                v["worst_deviation_db"],
                "stepped-sine isolation within 2 dB of the linear model (f ≤ 30 Hz)",
                v["worst_deviation_db"] <= 2.0,
                "largest |simulated − linear| (dB)",
            )
        )
    return result


def _isolation(ctx: StudyContext, noise_of, ax, angle_noise: float) -> dict:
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
        axis = linear.AxisModel.of_plant(loop.plant, "elevation", loop.dt)
        spec = loops.gains(scn)
        kp, ki = spec.kp[ELEVATION], spec.ki[ELEVATION]
        dense = np.geomspace(frequency[0], frequency[-1], 200)
        if name == "flp":
            weights = loop.filter.weights[:, ELEVATION]
            predicted = np.array(
                [
                    20
                    * np.log10(
                        abs(
                            linear.isolation(
                                axis,
                                kp,
                                ki,
                                linear.fir_row(w, np.array([f]), loop.dt),
                                np.array([f]),
                            )[0]
                        )
                    )
                    for w, f in zip(weights, frequency, strict=True)
                ]
            )
            curve = None
        else:
            row = linear.filter_row(loop.filter, ELEVATION, dense, loop.dt)
            curve = 20 * np.log10(np.abs(linear.isolation(axis, kp, ki, row, dense)))
            predicted = np.interp(np.log(frequency), np.log(dense), curve)
        low = frequency <= 30.0
        out[name] = {
            "frequency_hz": frequency,
            "simulated_db": simulated,
            "linear_db": predicted,
            "worst_deviation_db": float(np.max(np.abs(simulated - predicted)[low])),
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
