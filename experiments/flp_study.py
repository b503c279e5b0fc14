"""Choose the forward linear predictor's default order K and step μ (the paper's are lost).

Data: the paper's simulation noise (section 3.3) on one gyro axis at 1 kHz,
white with variance 1 (deg/s)² and mean 0.5 deg/s (the drift), in three cases:

* static: true rate 0 (the paper's static test);
* dynamic: true rate 2 deg/s · sin(2π·1 Hz·t) (the paper's dynamic test);
* random: a broadband random rate, white noise through a 4th-order 10 Hz
  Butterworth low-pass, scaled to 2 deg/s rms (the paper's hand-driven
  random motion; carrier vibration is similar). It keeps the criterion honest:
  at rest and on a pure tone a long, slowly adapted predictor wins (it
  averages, or locks onto the line as an adaptive line enhancer), but on
  broadband motion its lag costs more than it averages away.

Each case is a record of ``--seconds`` (60 s, as the paper, by default), four
independent seeds side by side as the batch. A configuration's *noise
variance* is the variance of (output − true rate) over the second half of the
record (the first half is left for convergence), averaged over the seeds and
the two axes, and divided by the raw noise variance: 1 means no reduction.

Criterion: the mean over the cases of log10(ratio), the geometric mean of the
variance ratios, so that a configuration must reduce the noise at rest *and*
follow a moving platform; a tie (within 2 %) goes to the smaller K. The
choice is limited to K ≤ 64 by cost: the noise keeps falling with K on these
cases (K = 256 is best), but a step costs about 0.41 µs per gimbal at batch
256 with K = 64, 0.88 µs with K = 128 and 2.0 µs with K = 256 (numpy 2.4, one
core), and the filter stage's budget is 0.5 µs. The study records its own
cost measurement per K (informative; the cap is fixed so that the choice does
not depend on the machine).

Grid: the NLMS variant (scale-free step, stable for 0 < μ < 2), average
initial weights, K ∈ {2, 4, …, 256}, μ ∈ {0.001 … 0.5}. ``--quick`` runs a
3 × 4 grid on 3 s records (a smoke test, not a basis for the defaults).

Writes ``flp_study.json`` (every configuration's ratios and the choice) and
``flp_study.png`` (the two ratios and the score over the grid) into ``--out``.

Run: ``python experiments/flp_study.py --out runs/flp-study [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy import signal

from gimbal_sim.filters import ForwardLinearPredictor, ForwardLinearPredictorSpec, measurement_at
from gimbal_sim.signals import Measurement

DEG = math.pi / 180.0
RATE_HZ = 1000.0
SEEDS = 4
ORDERS = (2, 4, 8, 16, 32, 64, 128, 256)
STEPS = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
QUICK_ORDERS = (4, 16, 64)
QUICK_STEPS = (0.003, 0.01, 0.03, 0.1)
TIE = 0.02 / math.log(10.0)  # 2 % in the geometric mean, as log10
MAX_ORDER = 64  # cost cap, see the module docstring


def random_rate(ticks: int, rng: np.random.Generator) -> np.ndarray:
    """Broadband rate: white noise low-passed (4th-order Butterworth, 10 Hz), 2 deg/s rms."""
    sos = signal.butter(4, 10.0, fs=RATE_HZ, output="sos")
    rate = signal.sosfilt(sos, rng.standard_normal(ticks))
    return 2.0 * DEG * rate / np.std(rate)


def case_record(truth: np.ndarray, rng: np.random.Generator, batch: int = SEEDS) -> Measurement:
    """A record of ``batch`` gimbals: gyro z and y = truth + 0.5 deg/s + white N(0, (1 deg/s)²)."""
    ticks = truth.size
    noise = DEG * rng.standard_normal((batch, ticks, 2))
    gyro = np.zeros((batch, ticks, 3))
    gyro[:, :, 1:] = truth[None, :, None] + 0.5 * DEG + noise
    return Measurement(
        time=np.tile(np.arange(ticks) / RATE_HZ, (batch, 1)),
        gyro=gyro,
        accel_pairs=np.zeros((batch, ticks, 2, 2)),
        encoder=np.zeros((batch, ticks, 2)),
    )


def noise_ratio(order: int, step: float, record: Measurement, truth: np.ndarray) -> float:
    """Variance of (output − truth) over the second half / raw noise variance (1 (deg/s)²)."""
    flp = ForwardLinearPredictor(ForwardLinearPredictorSpec(order=order, step_size=step))
    flp.reset(SEEDS, 1.0 / RATE_HZ)
    rate = flp.run(record).rate
    half = truth.size // 2
    error = rate[:, half:, :] - truth[None, half:, None]
    return float(np.var(error, axis=1).mean() / DEG**2)


def step_cost(order: int, batch: int = 256, ticks: int = 500) -> float:
    """µs per gimbal-tick of one predictor step at ``batch`` (best of three blocks)."""
    flp = ForwardLinearPredictor(ForwardLinearPredictorSpec(order=order))
    flp.reset(batch, 1.0 / RATE_HZ)
    record = case_record(np.zeros(ticks), np.random.default_rng(0), batch)
    ticks_at = [measurement_at(record, k) for k in range(ticks)]
    best = math.inf
    for _ in range(3):
        start = time.perf_counter()
        for m in ticks_at:
            flp.step(m)
        best = min(best, (time.perf_counter() - start) / ticks)
    return best * 1e6 / batch


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--quick", action="store_true", help="3 × 4 grid, 3 s records")
    parser.add_argument("--seconds", type=float, help="record length (default 60, quick 3)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    seconds = args.seconds or (3.0 if args.quick else 60.0)
    orders, steps = (QUICK_ORDERS, QUICK_STEPS) if args.quick else (ORDERS, STEPS)
    rng = np.random.default_rng(args.seed)
    t = np.arange(int(seconds * RATE_HZ)) / RATE_HZ
    cases = {
        "static": np.zeros_like(t),
        "dynamic": 2.0 * DEG * np.sin(2.0 * math.pi * t),
        "random": random_rate(t.size, rng),
    }
    records = {name: case_record(truth, rng) for name, truth in cases.items()}
    results = []
    start = time.perf_counter()
    for order in orders:
        for step in steps:
            ratios = {name: noise_ratio(order, step, records[name], cases[name]) for name in cases}
            score = sum(math.log10(v) for v in ratios.values()) / len(ratios)
            results.append({"order": order, "step_size": step, **ratios, "score_log10": score})
            shown = " ".join(f"{name} {value:.4f}" for name, value in ratios.items())
            print(f"K={order:4d} mu={step:<6g} {shown} score {score:+.3f}", flush=True)
    allowed = [r for r in results if r["order"] <= MAX_ORDER]
    best = min(r["score_log10"] for r in allowed)
    choice = min(
        (r for r in allowed if r["score_log10"] <= best + TIE),
        key=lambda r: (r["order"], r["score_log10"]),
    )
    summary = {
        "criterion": (
            f"min mean over cases of log10 variance ratio, K <= {MAX_ORDER}; "
            "ties (2 %) to smaller K"
        ),
        "us_per_gimbal_tick_batch_256": {str(k): step_cost(k) for k in orders},
        "variant": "nlms",
        "initial_weights": "average",
        "seconds": seconds,
        "seeds": SEEDS,
        "rate_hz": RATE_HZ,
        "quick": args.quick,
        "elapsed_s": time.perf_counter() - start,
        "choice": choice,
        "best_score_log10": best,
        "results": results,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "flp_study.json").write_text(json.dumps(summary, indent=2) + "\n")
    plot(results, orders, steps, choice, args.out / "flp_study.png")
    shown = ", ".join(f"{name} {choice[name]:.4f}" for name in cases)
    print(
        f"choice: K = {choice['order']}, mu = {choice['step_size']} ({shown}); wrote {args.out}",
        file=sys.stderr,
    )
    return 0


def plot(results: list[dict], orders, steps, choice: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = {
        "static": "static: var ratio",
        "dynamic": "dynamic (2 °/s, 1 Hz): var ratio",
        "random": "random (2 °/s rms, 0–10 Hz): var ratio",
        "score_log10": "score: mean log10 ratio",
    }
    fig, axes = plt.subplots(1, len(panels), figsize=(17, 4), constrained_layout=True)
    for ax, (key, title) in zip(axes, panels.items(), strict=True):
        grid = np.array(
            [
                [
                    next(r[key] for r in results if r["order"] == k and r["step_size"] == m)
                    for m in steps
                ]
                for k in orders
            ]
        )
        shown = grid if key == "score_log10" else np.log10(grid)
        image = ax.imshow(shown, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(steps)), [f"{m:g}" for m in steps], rotation=45)
        ax.set_yticks(range(len(orders)), [str(k) for k in orders])
        ax.set_xlabel("step size μ (NLMS)")
        ax.set_ylabel("order K")
        ax.set_title(title if key == "score_log10" else f"log10 {title}")
        ax.plot(steps.index(choice["step_size"]), orders.index(choice["order"]), "r*", ms=12)
        fig.colorbar(image, ax=ax)
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
