"""Study 3, dynamic filtering (§3.3.2, §4.1.2): a moving platform, error against the true rate.

The verdicts on the sine cases' variances are taken in the closed loop of
the paper's Fig. 4 (:mod:`~gimbal_sim.reproduce.in_loop`, the
``paper-dynamic`` scenario: each filter in the rate loop, its output about
the sine command); the open-loop values below are the named variant
``beyond.open_loop.*``. The random motion (the paper moved its platform by
hand) stays open loop.

Cases: the 2 °/s, 1 Hz sine rate on ``paper-sim`` and on ``paper-experiment``,
and a random motion on ``paper-experiment`` (the paper's hand-driven
platform; chosen here as white noise through a 4th-order 10 Hz Butterworth,
2 °/s rms, as in ``experiments/flp_study.py``). For each filter: the error
variance var(output − true rate) over the second half of the record.

Convergence (§3.3.2, "Kalman converges faster"): an ensemble of
``convergence_runs`` (≥ 32; 64) runs of the paper-sim sine, each filter from
its reset. The error power P(t) = ⟨e²⟩ over the ensemble, averaged over a
200 ms window, is divided by its steady-state value at the same phase of the sine
(the same window over the second half of the record, period by period); the
convergence time is the first time after which that ratio stays within 1.5
(:func:`convergence_time`). The FLP starts from zero weights, as the paper's
"begins with an initial value" says; its averaging start (weights 1/K, which
skips the start-up transient) is the named variant ``flp (average start)``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy import ndimage

from gimbal_sim.filters import ForwardLinearPredictor
from gimbal_sim.filters.prediction import DEFAULT_ORDER, DEFAULT_STEP_SIZE
from gimbal_sim.reproduce import in_loop
from gimbal_sim.reproduce.context import StudyContext
from gimbal_sim.reproduce.records import (
    ELEVATION,
    Motion,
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
from gimbal_sim.validation import require_int

NAME = "dynamic"
TITLE = "Dynamic filtering (§3.3.2, §4.1.2)"
DT = 1e-3
SINE = (2.0, 1.0)  # deg/s, Hz: the paper's command
RANDOM = (2.0, 10.0)  # deg/s rms, Hz bandwidth: chosen
WINDOW = 0.25  # s, the plotted error power's window
BATCH = 2
CONVERGENCE_WINDOW = 0.2  # s: the Kalman's error is correlated over tens of ms, and a
# 50 ms window of 32 runs left its steady-state ratio crossing 1.5 by chance
CONVERGENCE_BAND = 1.5  # × steady state
MIN_RUNS = 32
LOOP_SECONDS = (2.0, 10.0)  # quick, full: each filter's closed-loop run
PAPER_RATIOS = {"sim": (0.02 / 1.0, 0.093 / 1.0), "exp": (0.11 / 0.56, 0.31 / 0.56)}


def convergence_time(
    error: np.ndarray, dt: float, period: float | None = None, window: float = CONVERGENCE_WINDOW
) -> float:
    """First time (s) after which the ensemble error power stays within 1.5× its steady state.

    ``error`` (runs, T): P(t) = mean over runs of e², moving-averaged over
    ``window``; its steady state S(φ) is P over the second half of the
    record averaged period by period at each phase φ = t mod ``period``
    (None: one value, no phase). The answer is the first t with
    P(t')/S(φ(t')) ≤ 1.5 for every t' ≥ t (0 if it always is).
    """
    ticks = error.shape[1]
    width = max(1, round(window / dt))
    power = ndimage.uniform_filter1d(np.mean(error**2, axis=0), width, mode="nearest")
    length = 1 if period is None else round(period / dt)
    half = ticks // 2
    start = half + (-half) % length  # whole periods from a phase-0 tick
    periods = (ticks - start) // length
    if periods < 1:
        raise ValueError(f"a record of {ticks} ticks has no whole period of {length} in its half")
    late = power[start : start + periods * length].reshape(periods, length).mean(axis=0)
    steady = late[np.arange(ticks) % length]
    outside = np.flatnonzero(power > CONVERGENCE_BAND * steady)
    return float((outside[-1] + 1) * dt) if outside.size else 0.0


def convergence_ensemble(ctx: StudyContext, runs: int, flp_order: int, flp_step: float) -> dict:
    """Convergence time (s) of each filter on ``runs`` paper-sim sine runs, and P(t)."""
    ticks = int(ctx.pick(quick=4.0, full=12.0) / DT)
    sensors = load_preset("paper-sim")
    motion = sine_rate(runs, ticks, DT, SINE[0] * DEG, SINE[1])
    record = sensor_record(sensors, motion, ctx.rng("convergence"))
    filters = make_filters(sensors, flp_order, flp_step)
    zero = replace(filters["flp"].spec, initial_weights="zero")
    filters = {
        "kalman": filters["kalman"],
        "flp": ForwardLinearPredictor(zero),
        "flp (average start)": filters["flp"],
        "lowpass": filters["lowpass"],
    }
    out = {"runs": runs, "seconds": ticks * DT, "convergence_s": {}, "_power": {}}
    for name, e in filtered(filters, record, DT).items():
        error = e.rate[:, :, ELEVATION] - motion.rate
        out["convergence_s"][name] = convergence_time(error, DT, 1.0 / SINE[1])
        out["_power"][name] = ndimage.uniform_filter1d(
            np.mean(error**2, axis=0), round(CONVERGENCE_WINDOW / DT), mode="nearest"
        )
    out["_time"] = motion.time
    return out


def run(
    ctx: StudyContext,
    flp_order: int = DEFAULT_ORDER,
    flp_step: float = DEFAULT_STEP_SIZE,
    convergence_runs: int = 2 * MIN_RUNS,
) -> StudyResult:
    """The study; ``convergence_runs`` (≥ 32, 64 by default) is the convergence ensemble."""
    runs = require_int("dynamic.convergence_runs", convergence_runs, MIN_RUNS, 4096)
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
        "convergence_runs": runs,
        "convergence_window_s": CONVERGENCE_WINDOW,
        "convergence_band": CONVERGENCE_BAND,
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
        data[key] = _filter_case(ctx, key, preset, motion, flp_order, flp_step, axes[row])
    result.save(fig, ctx.out, "dynamic.png")
    seconds = ctx.pick(quick=LOOP_SECONDS[0], full=LOOP_SECONDS[1])
    for key in ("sim", "exp"):
        data[key]["closed_loop"] = in_loop.filters_in_loop(
            ctx, f"loop {key}", cases[key][0], "paper-dynamic", seconds, flp_order, flp_step
        )
    ensemble = convergence_ensemble(ctx, runs, flp_order, flp_step)
    _plot_convergence(result, ctx, ensemble)
    data["convergence"] = {k: v for k, v in ensemble.items() if not k.startswith("_")}
    result.data = data
    result.add(*_comparisons(data))
    return result


def _filter_case(
    ctx: StudyContext,
    key: str,
    preset: str,
    motion: Motion,
    flp_order: int,
    flp_step: float,
    axes_row,
) -> dict:
    """Case ``key``: the ``preset`` sensors' record of ``motion`` through every filter, its
    error variances (deg²/s², second half) and its row of the figure (the rates over the
    first 2 s, the error power over a sliding window)."""
    ticks = len(motion.time)
    sensors = load_preset(preset)
    record = sensor_record(sensors, motion, ctx.rng(key))
    outputs = filtered(make_filters(sensors, flp_order, flp_step), record, DT)
    half = ticks // 2
    raw = record.gyro[:, :, 1]
    case = {
        "preset": preset,
        "variance_deg2_per_s2": {"raw": error_variance(raw, motion.rate, half) / DEG**2},
    }
    show = motion.time <= 2.0
    axes_row[0].plot(motion.time[show], raw[0, show] / DEG, color="0.75", lw=0.5, label="raw gyro")
    for name, e in outputs.items():
        rate = e.rate[:, :, ELEVATION]
        case["variance_deg2_per_s2"][name] = error_variance(rate, motion.rate, half) / DEG**2
        axes_row[0].plot(motion.time[show], rate[0, show] / DEG, lw=0.8, label=name)
        power = (
            ndimage.uniform_filter1d(np.mean((rate - motion.rate) ** 2, axis=0), int(WINDOW / DT))
            / DEG**2
        )
        axes_row[1].semilogy(motion.time, power, lw=0.8, label=name)
    axes_row[0].plot(motion.time[show], motion.rate[0, show] / DEG, "k", lw=1, label="true rate")
    axes_row[0].set(xlabel="t (s)", ylabel="deg/s", title=f"{key}: {preset}")
    axes_row[1].set(
        xlabel="t (s)", ylabel="error power ((deg/s)², 250 ms window)", title="error power"
    )
    axes_row[0].legend(fontsize=6, loc="upper right")
    axes_row[1].legend(fontsize=6)
    return case


def _plot_convergence(result: StudyResult, ctx: StudyContext, ensemble: dict) -> None:
    fig, axes = figure(1, 1, (8.0, 4.0))
    ax = axes[0, 0]
    t = ensemble["_time"]
    period = round(1.0 / SINE[1] / DT)
    for name, power in ensemble["_power"].items():
        half = t.size // 2
        start = half + (-half) % period
        periods = (t.size - start) // period
        late = power[start : start + periods * period].reshape(periods, period).mean(axis=0)
        ratio = power / late[np.arange(t.size) % period]
        ax.semilogy(t, ratio, lw=0.8, label=f"{name}: {ensemble['convergence_s'][name]:.3g} s")
    ax.axhline(CONVERGENCE_BAND, color="0.4", ls="--", label=f"{CONVERGENCE_BAND}× steady state")
    ax.set(
        xlabel="t (s)",
        ylabel="error power / steady state (same phase)",
        title=f"paper-sim sine, {ensemble['runs']} runs, {CONVERGENCE_WINDOW * 1e3:g} ms window",
        xlim=(0, min(3.0, t[-1])),
    )
    ax.legend(fontsize=7)
    result.save(fig, ctx.out, "dynamic_convergence.png")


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
        v = data[key]["variance_deg2_per_s2"]
        loop = data[key]["closed_loop"]
        lv = loop["variance"]
        holds = lv["kalman"] < lv["flp"] < lv["raw"]
        open_holds = v["kalman"] < v["flp"] < v["raw"]
        paper = PAPER_RATIOS[key]
        closed = in_loop.summary(loop) + ". Open loop (variant, beyond.open_loop.*): "
        note = (
            f"ratios to raw: Kalman {v['kalman'] / v['raw']:.3g} (paper {paper[0]:.3g}), "
            f"FLP {v['flp'] / v['raw']:.3g} (paper {paper[1]:.3g}); 20 Hz low-pass "
            f"{v['lowpass']:.3g}; the FLP (K = 64) lags the moving rate, the Kalman follows "
            "it through α_acc"
        )
        out += [
            Comparison(
                f"{key}.dynamic.raw_variance",
                lv["raw"],
                "Kalman < FLP < raw",
                holds,
                "the unfiltered loop's gyro about the command; the paper's 0.56 in the experiment "
                "exceeds its static 0.323 (its gyro noise grew in motion; ours does not)"
                if key == "exp"
                else "the unfiltered loop's gyro about the command",
            ),
        ]
        for name in ("kalman", "flp"):
            out += [
                Comparison(
                    f"{key}.dynamic.{name}_variance",
                    lv[name],
                    "Kalman < FLP < raw",
                    holds,
                    closed + note,
                ),
                Comparison(
                    f"beyond.open_loop.{key}.dynamic.{name}_variance",
                    v[name],
                    "Kalman < FLP < raw (open loop: a prescribed sine)",
                    open_holds,
                    f"raw {v['raw']:.3g}; " + note,
                ),
            ]
        if key == "sim":
            c = data["convergence"]["convergence_s"]
            out.append(
                Comparison(
                    "sim.dynamic.kalman_converges_faster",
                    f"Kalman {c['kalman']:.3g} s, FLP {c['flp']:.3g} s",
                    "Kalman converges faster than FLP",
                    c["kalman"] < c["flp"],
                    f"first time the ensemble error power ({data['convergence']['runs']} runs, "
                    f"{CONVERGENCE_WINDOW * 1e3:g} ms window) stays within "
                    f"{CONVERGENCE_BAND}× its steady state at the same phase; FLP from zero "
                    "weights (the paper's initial value); variant, FLP from averaging weights "
                    f"1/K: {c['flp (average start)']:.3g} s; 20 Hz low-pass {c['lowpass']:.3g} s "
                    "(dynamic_convergence.png)",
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
