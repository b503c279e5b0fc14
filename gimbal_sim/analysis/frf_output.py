"""What a frequency-response measurement writes: ``frf.json`` (:func:`frf_document`),
the Bode plot with the coherence and the margins, and the Nyquist plot of the open loop."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from gimbal_sim.analysis.frf import FrequencyResponse
from gimbal_sim.outputs import atomic_output_dir, check_output_dir

AMPLITUDE_NOTE = (
    "friction, saturation and anti-windup make the loop nonlinear: an FRF measured with "
    "friction holds for this excitation amplitude only"
)


def _db(h: np.ndarray) -> list[float]:
    return (20 * np.log10(np.abs(h))).tolist()


def _deg(h: np.ndarray) -> list[float]:
    return np.rad2deg(np.angle(h)).tolist()


def frf_document(result: FrequencyResponse) -> dict[str, Any]:
    """The JSON document of ``frf.json``."""
    spec = result.spec
    doc: dict[str, Any] = {
        "scenario": result.description,
        "axis": spec.axis,
        "injection": spec.injection,
        "output": spec.response_output,
        "method": spec.method,
        "estimator": spec.estimator,
        "amplitude": spec.peak,
        "amplitude_unit": "N·m" if spec.injection in ("torque", "controller") else "rad/s",
        "note": AMPLITUDE_NOTE,
        "saturated": result.saturated,
        "wall_time_s": result.wall_time_s,
        "settings": dataclasses.asdict(spec),
        "frequency_hz": result.frequency_hz.tolist(),
        "magnitude_db": _db(result.response),
        "phase_deg": _deg(result.response),
        "coherence": result.coherence.tolist(),
        "linear": None
        if result.linear is None
        else {"magnitude_db": _db(result.linear), "phase_deg": _deg(result.linear)},
        "margins": result.margins,
    }
    return doc


def write_frf(result: FrequencyResponse, out: str | os.PathLike[str]) -> Path:
    """``frf.json``, ``bode.png`` and (when L was measured) ``nyquist.png`` in ``out``."""
    check_output_dir(out)
    with atomic_output_dir(out) as work:
        text = json.dumps(frf_document(result), indent=2, allow_nan=False)
        (work / "frf.json").write_text(text + "\n", encoding="utf-8")
        plot_bode(result, work / "bode.png")
        if result.open_loop is not None:
            plot_nyquist(result, work / "nyquist.png")
    return Path(out)


def _margin_text(margins: dict[str, dict[str, float | None]]) -> str:
    def show(v: float | None) -> str:
        return "—" if v is None else f"{v:.3g}"

    return "\n".join(
        f"{name}: {show(v['measured'])} measured, {show(v['linear'])} linear"
        for name, v in margins.items()
    )


def plot_bode(result: FrequencyResponse, path: Path) -> None:
    """Magnitude, phase and coherence of the measured FRF over the linear model's."""
    import matplotlib.pyplot as plt

    spec = result.spec
    fig, (mag, ph, coh) = plt.subplots(
        3, 1, figsize=(8, 8), sharex=True, height_ratios=[3, 3, 1.3], constrained_layout=True
    )
    f = result.frequency_hz
    style = "o" if spec.method == "sine" else "."
    for h, label, fmt in ((result.response, "measured", style), (result.linear, "linear", "-")):
        if h is None:
            continue
        mag.semilogx(f, 20 * np.log10(np.abs(h)), fmt, label=label, ms=4)
        ph.semilogx(f, np.rad2deg(np.unwrap(np.angle(h))), fmt, label=label, ms=4)
    coh.semilogx(f, result.coherence, style, ms=3)
    mag.set_ylabel("magnitude (dB)")
    ph.set_ylabel("phase (°)")
    coh.set_ylabel("coherence γ²")
    coh.set_ylim(0, 1.05)
    coh.set_xlabel("frequency (Hz)")
    for ax in (mag, ph, coh):
        ax.grid(True, which="both", alpha=0.3)
    mag.legend()
    if any(v["measured"] is not None or v["linear"] is not None for v in result.margins.values()):
        mag.text(
            0.01, 0.02, _margin_text(result.margins), transform=mag.transAxes, fontsize=7,
            va="bottom", family="monospace",
        )  # fmt: skip
    fig.suptitle(
        f"{result.description}\n{spec.axis}: {spec.injection} → {spec.response_output}, "
        f"{spec.method}, peak {spec.peak:g}",
        fontsize=9,
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_nyquist(result: FrequencyResponse, path: Path) -> None:
    """The measured open loop L in the complex plane, the linear model's beside it."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6), constrained_layout=True)
    circle = np.exp(1j * np.linspace(0, 2 * np.pi, 200))
    ax.plot(circle.real, circle.imag, ":", color="0.6", lw=1, label="|L| = 1")
    ax.plot(result.open_loop.real, result.open_loop.imag, ".", ms=4, label="measured L")
    model = result.linear_open_loop
    if model is not None:
        ax.plot(model.real, model.imag, "-", lw=1, label="linear L")
    ax.plot([-1], [0], "r+", ms=12, label="−1")
    ax.set_xlim(-3, 1.5)
    ax.set_ylim(-3, 1.5)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.legend(fontsize=8)
    ax.set_title(f"{result.description}\n{result.spec.axis} open loop", fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
