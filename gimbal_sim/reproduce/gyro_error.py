"""Study 7, gyro error through the loop (§2.2): simulated rate error against eq. (7).

The paper's eq. (7): the line-of-sight rate error variance the gyro error
causes is ∫ S_n(f)·|T_n(f)|² df, S_n the gyro error's PSD and T_n the
closed loop's noise-to-output response. Here the loop runs the linear plant
(``LINEAR``: no Coulomb friction, no imbalance, which would make it
nonlinear), a still carrier and a zero command, with the paper-experiment
gyro's white noise alone (one-sided PSD 2N², N its angle random walk) and
noise-free accelerometers; the variance of the true elevation rate is
compared with :func:`gimbal_sim.analysis.linear.noise_to_output` integrated over
[0, fs/2] for each filter: the raw gyro, the 20 Hz low-pass (exact), the
Kalman at its steady-state gain (its noise levels those of paper-experiment)
and the FLP at its weights. The FLP's weights adapt slowly (time constant
≈ K/μ samples), so its formula is averaged over snapshots of each gimbal's
weights during the measured window (quasi-static: they move far slower
than the loop).
"""

from __future__ import annotations

import math

import numpy as np

from gimbal_sim.analysis import linear
from gimbal_sim.reproduce import loops
from gimbal_sim.reproduce.context import StudyContext
from gimbal_sim.reproduce.records import ELEVATION
from gimbal_sim.reproduce.results import Comparison, StudyResult, figure
from gimbal_sim.sensors import AccelerometerSpec, SensorSuiteSpec, load_preset
from gimbal_sim.units import DEG

NAME = "gyro_error"
TITLE = "Gyro error through the loop (§2.2)"
FILTERS = ("passthrough", "lowpass", "flp", "kalman")
TOLERANCE = 0.10
SNAPSHOT_EVERY = 250
"""Ticks between snapshots of the FLP's weights."""


def run(ctx: StudyContext) -> StudyResult:
    """The study: the LOS rate variance of each filter's loop under gyro white noise alone,
    simulated on the linear plant and predicted by eq. (7) from the loop's response."""
    duration = ctx.pick(quick=4.0, full=30.0)
    settle, batch = 1.0, ctx.pick(quick=6, full=6)
    noise_of = load_preset("paper-experiment")
    sensors = SensorSuiteSpec(
        gyro=noise_of.gyro.white_noise_only(),
        accelerometer=AccelerometerSpec(),
        pair_distance=noise_of.pair_distance,
        description="paper-experiment gyro white noise only, ideal accelerometers",
    )
    result = StudyResult(NAME)
    result.parameters = {
        "duration_s": duration,
        "settle_s": settle,
        "batch": batch,
        "plant": "LINEAR (friction 0, imbalance 0)",
        "sensors": sensors.description,
    }
    frequency = np.linspace(0.0, 500.0, 4001)[1:]
    fs = 1000.0
    psd = np.full_like(frequency, 2.0 * noise_of.gyro.angle_random_walk**2)
    fig, axes = figure(1, 2, (10.0, 4.0))
    rows = {}
    for name in FILTERS:
        start = int(settle * fs)
        loop, kp, ki, record, snapshots = _simulate(
            ctx, name, sensors, noise_of, duration, batch, start
        )
        rate = record.arrays["true_rate"][:, start:, 1]
        simulated = float(np.var(rate, axis=1).mean())
        formula, response = _eq7(name, loop, kp, ki, snapshots, frequency, psd)
        ratio = simulated / formula
        rows[name] = {
            "simulated_deg2_per_s2": simulated / DEG**2,
            "formula_deg2_per_s2": formula / DEG**2,
            "ratio": ratio,
            "kp": kp,
            "ki": ki,
        }
        result.add(
            Comparison(
                f"beyond.gyro_error.{name}",
                simulated / DEG**2,
                f"simulated within {TOLERANCE:.0%} of eq. (7) ({formula / DEG**2:.4g} (deg/s)²)",
                abs(ratio - 1.0) <= TOLERANCE,
                f"simulated/formula = {ratio:.3f}",
            )
        )
        _plot_filter(axes, name, frequency, response, simulated, formula)
    axes[0, 0].set(
        xlabel="frequency (Hz)", ylabel="|ω / n|", title="noise-to-output response (elevation)"
    )
    axes[0, 0].legend(fontsize=8)
    axes[0, 1].set(
        ylabel="LOS rate variance ((deg/s)²)", title="gyro noise alone: simulation vs eq. (7)"
    )
    axes[0, 1].legend(fontsize=8)
    result.save(fig, ctx.out, "gyro_error.png")
    result.data = {
        "filters": rows,
        "gyro_noise_std_deg_per_s": noise_of.gyro.angle_random_walk * math.sqrt(fs) / DEG,
    }
    return result


def _simulate(
    ctx: StudyContext,
    name: str,
    sensors: SensorSuiteSpec,
    noise_of: SensorSuiteSpec,
    duration: float,
    batch: int,
    start: int,
) -> tuple:
    """Filter ``name``'s loop on the linear plant, run for ``duration`` s: the loop, its
    elevation kp and ki, the record and (FLP) the weights every SNAPSHOT_EVERY ticks from
    tick ``start`` on."""
    scn = loops.scenario(
        "static", sensors, "passthrough" if name == "kalman" else name, parameters=loops.LINEAR
    )
    spec = loops.gains(scn)
    kp, ki = spec.kp[ELEVATION], spec.ki[ELEVATION]
    loop = scn.build()
    if name == "kalman":
        loops.with_filter(loop, "kalman", noise_of)
    snapshots: list[np.ndarray] = []

    def observe(k: int, lp) -> None:
        if k >= start and k % SNAPSHOT_EVERY == 0:
            snapshots.append(lp.filter.weights[:, ELEVATION])

    record = loops.run(
        loop,
        duration,
        batch,
        ctx.rng(name),
        progress=ctx.progress,
        label=f"{NAME} {name}",
        observe=observe if name == "flp" else None,
    )
    return loop, kp, ki, record, snapshots


def _eq7(
    name: str,
    loop,
    kp: float,
    ki: float,
    snapshots: list[np.ndarray],
    frequency: np.ndarray,
    psd: np.ndarray,
) -> tuple[float, np.ndarray]:
    """Eq. (7): the LOS rate variance (rad²/s²) ∫ S_n |T_n→ω|² df and the noise-to-output
    response |T| over ``frequency``; for the FLP, whose FIR adapts, the mean over the
    weight snapshots (and the rms response)."""
    axis = linear.AxisModel.of_plant(loop.plant, "elevation", loop.dt)
    if name == "flp":
        weights = np.concatenate(snapshots)  # (snapshots·B, K)
        responses = [
            linear.noise_to_output(axis, kp, ki, linear.fir_row(w, frequency, loop.dt), frequency)
            for w in weights
        ]
        formula = float(np.mean([linear.output_variance(frequency, psd, t) for t in responses]))
        return formula, np.sqrt(np.mean(np.abs(responses) ** 2, axis=0))
    row = linear.filter_row(loop.filter, ELEVATION, frequency, loop.dt)
    response = linear.noise_to_output(axis, kp, ki, row, frequency)
    return linear.output_variance(frequency, psd, response), response


def _plot_filter(
    axes, name: str, frequency: np.ndarray, response: np.ndarray, simulated: float, formula: float
) -> None:
    """Filter ``name``'s response curve and its simulated and predicted variance bars."""
    axes[0, 0].loglog(frequency, np.abs(response), label=name)
    axes[0, 1].bar(
        name,
        simulated / DEG**2,
        color="C0",
        alpha=0.6,
        label="simulated" if name == FILTERS[0] else None,
    )
    axes[0, 1].plot(
        name,
        formula / DEG**2,
        "k_",
        ms=30,
        mew=2,
        label="eq. (7)" if name == FILTERS[0] else None,
    )
