"""Compare the shipped rate-loop compositions on `Sway` and `Vibration` (hand-set parameters).

For each scenario and controller: the elevation line-of-sight rate RMS, the
pointing-error variance per axis and the elevation isolation (gimbal_sim.analysis.metrics,
settle 0.5 s), and the peak torque command, one gimbal, seed 0. The scenario's
own sensors (MPU-6050) and filter (Kalman) are kept; only the controller is
replaced, with the scenarios' PI gains.

    python experiments/controller_comparison.py [--duration 5] [--out DIR]

writes ``controller_comparison.json`` into DIR (default: the working directory)
and prints the table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gimbal_sim.analysis.metrics import loop_metrics
from gimbal_sim.scenario.loader import load_scenario

RATE_LOOP = {"kp": [1.74, 0.454], "ki": [54.7, 14.3]}
CONTROLLERS = {
    "PI": {"type": "pi"},
    "PI+FF": {"type": "pi_ff"},
    "PI+DOB 80 Hz": {"type": "pi_dob"},
    "PI+DOB 120 Hz": {"type": "pi_dob", "dob": {"bandwidth_hz": 120.0}},
    "PI+DOB+FF 120 Hz": {"type": "pi_dob_ff", "dob": {"bandwidth_hz": 120.0}},
    "PI+DOB 120 Hz+pointing": {
        "type": "pi_dob",
        "dob": {"bandwidth_hz": 120.0},
        "pointing": {},
    },
}
SCENARIOS = ("sway", "vibration")


def measure(scenario: str, controller: dict, duration: float) -> dict:
    """The figures of merit of one run."""
    loop = load_scenario(scenario).with_stages(controller={**RATE_LOOP, **controller}).build()
    record = loop.run(duration, 1, np.random.default_rng(0))
    m = loop_metrics(record)
    return {
        "los_rate_rms_elevation_deg_per_s": m["los_rate_rms_deg_per_s"]["elevation"],
        "angle_error_variance_deg2": m["angle_error_variance_deg2"],
        "isolation_elevation_db": m["isolation_db"]["elevation"],
        "peak_torque_n_m": float(np.abs(record.arrays["torque_command"]).max()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="s per run (default 5)")
    parser.add_argument("--out", type=Path, default=Path("."), help="output folder")
    args = parser.parse_args()
    results = {
        s: {name: measure(s, c, args.duration) for name, c in CONTROLLERS.items()}
        for s in SCENARIOS
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "controller_comparison.json").write_text(json.dumps(results, indent=2))
    print(
        f"{'scenario':10} {'controller':24} {'el rate RMS °/s':>15} {'var el deg²':>12} "
        f"{'var az deg²':>12} {'isolation el dB':>15} {'peak N·m':>9}"
    )
    for scenario, rows in results.items():
        for name, r in rows.items():
            var = r["angle_error_variance_deg2"]
            print(
                f"{scenario:10} {name:24} {r['los_rate_rms_elevation_deg_per_s']:15.3f} "
                f"{var['elevation']:12.2e} {var['azimuth']:12.2e} "
                f"{r['isolation_elevation_db']:15.1f} {r['peak_torque_n_m']:9.3f}"
            )


if __name__ == "__main__":
    main()
