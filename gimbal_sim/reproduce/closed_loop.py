"""Study 5, closed loop (§4.2): the filter inside the rate loop, same gains, then retuned.

``paper-experiment`` sensors on the shipped gimbal (friction, cable,
imbalance), still carrier. Two systems: raw gyro feedback ("unfiltered",
pass-through) and the Kalman's rate ("filtered").

1. Same PI gains (the scenarios' defaults, kp = J·2π·25 Hz, ki = kp·ωc/5; the
   paper's are lost), zero rate command: the measured gyro rate's variance
   (what the paper looked at), the true rate's, and the angular acceleration
   as the accelerometer pair measures it, α_acc, with its Welch spectrum read
   at 250 Hz (and the true one's, from the differenced true rate).
2. Gains retuned for each system on the ``track`` scenario (5 °/s, 1 Hz
   square-wave command) by :func:`gimbal_sim.tuning.tune`
   (:func:`~gimbal_sim.reproduce.loops.retuned_gains`: CMA-ES over the
   elevation kp and ki, ``tuning_budget`` candidates, the environment's cost
   of rate error and effort). The paper's reason to retune is the noise
   (§2.2: with a noisy gyro "the controller parameters are often not further
   optimized"): the rate-error cost holds both the tracking and the
   noise-driven jitter. Each system's step response with its gains gives rise
   time (10–90 %), overshoot and 5 % settling time, averaged over its edges.
"""

from __future__ import annotations

import numpy as np

from gimbal_sim.reproduce import loops
from gimbal_sim.reproduce.context import StudyContext
from gimbal_sim.reproduce.records import ELEVATION
from gimbal_sim.reproduce.results import Comparison, StudyResult, figure
from gimbal_sim.reproduce.spectra import db_at, welch_db
from gimbal_sim.reproduce.timing import rise_to
from gimbal_sim.sensors import SensorSuiteSpec, load_preset
from gimbal_sim.signals import NOMINAL_GEOMETRY
from gimbal_sim.units import DEG
from gimbal_sim.validation import require_int

NAME = "closed_loop"
TITLE = "Closed loop (§4.2)"
SETTLE = 0.5
BAND = 0.05


def step_metrics(record, gimbal: int) -> dict:
    """Rise (10–90 %), overshoot and 5 % settling of gimbal's response, mean over edges."""
    a = record.arrays
    dt = float(a["time"][0, 1] - a["time"][0, 0])
    command = a["command"][gimbal, :, ELEVATION]
    rate = a["true_rate"][gimbal, :, 1]
    edges = np.flatnonzero(np.diff(np.sign(command)) != 0) + 1
    edges = edges[a["time"][0, edges] >= SETTLE]
    length = int(np.min(np.diff(edges))) if edges.size > 1 else command.size - edges[0]
    curves = []
    for e in edges:
        if e + length > command.size:
            continue
        before, after = command[e - 1], command[e]
        curves.append((rate[e : e + length] - before) / (after - before))
    y = np.mean(curves, axis=0)
    outside = np.flatnonzero(np.abs(y - 1.0) > BAND)
    return {
        "rise_s": rise_to(y, dt, 0.9) - rise_to(y, dt, 0.1),
        "overshoot": float(y.max() - 1.0),
        "settling_s": float((outside[-1] + 1) * dt) if outside.size else 0.0,
        "edges": len(curves),
        "_curve": y,
    }


def run(ctx: StudyContext, tuning_budget: int = 30) -> StudyResult:
    """The study; ``tuning_budget`` candidates per system for the retuned gains (CMA-ES;
    a quick run a third of it, at least 12: two CMA generations)."""
    require_int("closed_loop.tuning_budget", tuning_budget, 12, 10_000)
    budget = ctx.pick(quick=max(12, tuning_budget // 3), full=tuning_budget)
    sensors = load_preset("paper-experiment")
    result = StudyResult(NAME)
    duration = ctx.pick(quick=2.0, full=10.0)
    same = _same_gains(ctx, sensors, duration)
    tuned = _retune(ctx, sensors, budget)
    _plot(result, ctx, same, tuned)
    result.parameters = {
        "same_gains_seconds": duration,
        "tuning_budget": budget,
        "tuning": "gimbal_sim.tuning.tune, CMA-ES over kp_elevation, ki_elevation, 2 seeds, "
        "angle_weight 0",
        "settling_band": BAND,
    }
    result.chosen = {
        "same gains": "the paper's are lost: the shipped defaults, crossover 25 Hz",
        "retuned gains": (
            "the paper's are lost: found by gimbal_sim.tuning (CMA-ES) on the track scenario's "
            "rate-error cost"
        ),
    }
    for record in (same, tuned):
        for v in record.values():
            v.pop("_plot", None)
            v.pop("_curve", None)
    result.data = {"same_gains": same, "retuned": tuned}
    result.add(*_comparisons(same, tuned))
    return result


def _same_gains(ctx: StudyContext, sensors: SensorSuiteSpec, duration: float) -> dict:
    """Both systems (unfiltered, filtered) at the shipped gains on a still platform:
    rate variances (deg²/s²), α_acc's and the true α's PSD at 250 Hz (dB), the gains."""
    same = {}
    for system, filt in loops.SYSTEMS.items():
        scn = loops.scenario("static", sensors, filt)
        record = loops.run(
            scn.build(),
            duration,
            2,
            ctx.rng(f"same {system}"),
            progress=ctx.progress,
            label=f"{NAME} {system}",
        )
        a = record.arrays
        keep = a["time"][0] >= SETTLE
        true = a["true_rate"][:, keep, 1]
        pairs = a["accel_pairs"][:, keep, ELEVATION]
        alpha = (pairs[:, :, 0] - pairs[:, :, 1]) / (2 * NOMINAL_GEOMETRY.pair_distance[1])
        f, alpha_db = welch_db(alpha / DEG, 1000.0)
        _, true_alpha_db = welch_db(np.diff(true, axis=1) * 1000.0 / DEG, 1000.0)
        same[system] = {
            "measured_rate_variance": float(
                np.var(a["measured_rate"][:, keep, 1], 1).mean() / DEG**2
            ),
            "true_rate_variance": float(np.var(true, axis=1).mean() / DEG**2),
            "alpha_db_250": db_at(f, alpha_db, 250.0),
            "true_alpha_db_250": db_at(f, true_alpha_db, 250.0),
            "gains": {"kp": loops.gains(scn).kp[1], "ki": loops.gains(scn).ki[1]},
            "_plot": (a["time"][0, keep], true[0] / DEG, f, alpha_db, true_alpha_db),
        }
    return same


def _comparisons(same: dict, tuned: dict) -> list[Comparison]:
    """The paper's §4.2 claims: little rate difference and a lower α PSD at the same
    gains, and the retuned filtered system's faster step."""
    u, fl = same["unfiltered"], same["filtered"]
    reduction = u["alpha_db_250"] - fl["alpha_db_250"]
    ratio = u["measured_rate_variance"] / fl["measured_rate_variance"]
    tu, tf = tuned["unfiltered"], tuned["filtered"]
    return [
        Comparison(
            "exp.loop.rate_difference",
            f"gyro rate variance {u['measured_rate_variance']:.3g} vs "
            f"{fl['measured_rate_variance']:.3g} (deg/s)²",
            "little difference in the (measured) rate",
            0.5 < ratio < 2.0,
            "the gyro's own noise dominates what it reads; the true rate differs more: "
            f"{u['true_rate_variance']:.3g} vs {fl['true_rate_variance']:.3g} (deg/s)²",
        ),
        Comparison(
            "exp.loop.accel_psd_reduction_250hz",
            reduction,
            "filtered α PSD lower at 250 Hz",
            reduction > 0,
            "α_acc as the pair measures it (its own noise included); the true α: "
            f"{u['true_alpha_db_250'] - fl['true_alpha_db_250']:.3g} dB",
        ),
        Comparison(
            "exp.track.command",
            5.0,
            "5 deg/s, 1 Hz square wave (used as given)",
            None,
            "the track scenario's command",
        ),
        Comparison(
            "exp.track.filtered_faster",
            f"rise {tf['rise_s'] * 1e3:.3g} ms vs {tu['rise_s'] * 1e3:.3g} ms",
            "retuned filtered system steps faster",
            tf["rise_s"] < tu["rise_s"],
            f"tuned kp/J = 2π·{tf['crossover_hz']:.3g} Hz (filtered) vs "
            f"2π·{tu['crossover_hz']:.3g} Hz (unfiltered); overshoot {tf['overshoot']:.1%} vs "
            f"{tu['overshoot']:.1%}, settling {tf['settling_s'] * 1e3:.3g} vs "
            f"{tu['settling_s'] * 1e3:.3g} ms",
        ),
    ]


def _retune(ctx: StudyContext, sensors, budget: int) -> dict:
    duration = ctx.pick(quick=1.6, full=4.0)
    out = {}
    for system, filt in loops.SYSTEMS.items():
        scn = loops.scenario("track", sensors, filt)
        gains = loops.retuned_gains(scn, ctx.quick, budget, ctx.seed)
        loop = scn.build(on_divergence="flag")
        record = loops.run(
            loop,
            duration,
            1,
            ctx.rng(f"tune {system}"),
            kp=np.array([gains["kp"]]),
            ki=np.array([gains["ki"]]),
            progress=ctx.progress,
            label=f"tuned {system}",
        )
        inertia = loop.plant.effective_inertia[ELEVATION]
        out[system] = {
            **gains,
            "crossover_hz": gains["kp"] / (2.0 * np.pi * inertia),
            "diverged": bool(loop.diverged[0]),
            **step_metrics(record, 0),
        }
    return out


def _plot(result: StudyResult, ctx: StudyContext, same: dict, tuned: dict) -> None:
    fig, axes = figure(1, 2, (11.0, 4.0))
    for system, v in same.items():
        t, rate, f, alpha_db, true_db = v["_plot"]
        axes[0, 0].plot(t, rate, lw=0.6, label=f"{system}: true rate")
        axes[0, 1].plot(f, alpha_db, lw=1, label=f"{system}: α_acc (measured)")
        axes[0, 1].plot(f, true_db, lw=1, ls="--", label=f"{system}: true α")
    axes[0, 0].set(xlabel="t (s)", ylabel="deg/s", title="same PI gains, zero command")
    axes[0, 1].axvline(250.0, color="0.5", ls=":")
    axes[0, 1].set(xlabel="f (Hz)", ylabel="PSD (dB (deg/s²)²/Hz)", title="angular acceleration")
    for ax in axes[0]:
        ax.legend(fontsize=7)
    result.save(fig, ctx.out, "closed_loop_same_gains.png")
    fig, axes = figure(1, 1, (6.0, 4.0))
    for system, v in tuned.items():
        y = v["_curve"]
        axes[0, 0].plot(
            np.arange(y.size) * 1e-3 * 1e3,
            y,
            label=f"{system}: kp {v['kp']:.3g}, ki {v['ki']:.3g}",
        )
    axes[0, 0].set(
        xlabel="t after edge (ms)",
        ylabel="normalized true rate",
        title="step response, gains retuned by gimbal_sim.tuning",
        xlim=(0, 100),
    )
    axes[0, 0].legend(fontsize=7)
    result.save(fig, ctx.out, "closed_loop_track.png")
