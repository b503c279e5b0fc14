"""A reinforcement-learning baseline: PPO on ``TorqueStabilize`` against the rate loops.

The agent commands both motor torques itself (torque mode: the rate
controller is replaced; the Kalman filter still runs and is observed) against
a 1 Hz carrier sway plus broadband vibration. It trains through
:class:`gimbal_sim.sb3.GimbalVecEnv` (one batch-first loop, not one process per
environment) for ``--steps`` environment steps, then is evaluated, beside the
scenario's PI rate loop and PI+DOB (the same scenario in rate mode with the
zero action, i.e. the built-in controller), on evaluation seeds that training
never saw:

* the mean episode return (the environment's reward);
* the line-of-sight rate RMS per axis (°/s), from ``info["los_rate_error"]``;
* the elevation isolation, 20·log10(LOS rate RMS / carrier pitch-rate RMS), a
  small-angle reading (the carrier's pitch rate stands for its rate about the
  elevation axis, exact at zero gimbal angles).

Writes ``rl.json`` (the settings, the training wall time, every number) and
``rl.png`` (returns and LOS rate RMS per controller) into ``--out``.

Needs the ``rl`` extra (Stable-Baselines3, with torch).

Run: ``python experiments/rl_torque_stabilize.py --out runs/rl [--steps 200000] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import gymnasium
import numpy as np

import gimbal_sim  # noqa: F401  (registers the ids)
from gimbal_sim.outputs import atomic_output_dir, check_output_dir

ENV_ID = "gimbal_sim/TorqueStabilize-v0"
DEG = math.pi / 180.0


def evaluate(policy, controller: str | None, seeds: list[int], steps: int) -> dict:
    """Episodes on ``seeds``: torque mode with ``policy``, or rate mode with ``controller``."""
    if controller is None:
        env = gymnasium.make(ENV_ID, max_episode_steps=steps)
    else:
        env = gymnasium.make(
            ENV_ID, max_episode_steps=steps, action_mode="rate", controller=controller
        )
    returns, errors, carrier = [], [], []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            action = policy(obs) if controller is None else np.zeros(2, dtype=np.float32)
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            errors.append(info["los_rate_error"])
            carrier.append(info["carrier_velocity"][4])
            done = terminated or truncated
        returns.append(total)
    env.close()
    errors, carrier = np.array(errors), np.array(carrier)
    rms = np.sqrt(np.mean(errors**2, axis=0))
    return {
        "mean_return": float(np.mean(returns)),
        "returns": [float(r) for r in returns],
        "los_rate_rms_deg_per_s": {"azimuth": rms[0] / DEG, "elevation": rms[1] / DEG},
        "isolation_db_elevation": float(20 * np.log10(rms[1] / np.sqrt(np.mean(carrier**2)))),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--steps", type=int, default=200_000, help="training env steps")
    parser.add_argument("--envs", type=int, default=8, help="gimbals trained side by side")
    parser.add_argument("--episode-steps", type=int, default=1000, help="steps per episode")
    parser.add_argument("--eval-seeds", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="a few thousand steps")
    args = parser.parse_args(argv)
    if args.quick:
        args.steps, args.envs, args.episode_steps, args.eval_seeds = 2048, 4, 200, 2
    check_output_dir(args.out)
    from stable_baselines3 import PPO

    from gimbal_sim.sb3 import GimbalVecEnv

    train = GimbalVecEnv(
        num_envs=args.envs, scenario="torque-stabilize", max_episode_steps=args.episode_steps
    )
    train.seed(args.seed)
    model = PPO(
        "MlpPolicy",
        train,
        n_steps=max(64, 2048 // args.envs),
        batch_size=256 if not args.quick else 64,
        seed=args.seed,
        verbose=0,
        device="cpu",
    )
    start = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    wall = time.perf_counter() - start
    train.close()
    # evaluation seeds start past every seed training used
    seeds = [10_000 + i for i in range(args.eval_seeds)]

    def policy(obs: np.ndarray) -> np.ndarray:
        return model.predict(obs, deterministic=True)[0]

    results = {
        "ppo": evaluate(policy, None, seeds, args.episode_steps),
        "pi": evaluate(None, "pi", seeds, args.episode_steps),
        "pi_dob": evaluate(None, "pi_dob", seeds, args.episode_steps),
    }
    summary = {
        "env_id": ENV_ID,
        "training_steps": args.steps,
        "training_wall_s": wall,
        "envs": args.envs,
        "episode_steps": args.episode_steps,
        "evaluation_seeds": seeds,
        "seed": args.seed,
        "quick": args.quick,
        "results": results,
    }
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results)
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.5), constrained_layout=True)
    left.bar(names, [results[n]["mean_return"] for n in names], color=["C3", "C0", "C2"])
    left.set_ylabel("mean episode return")
    for i, axis in enumerate(("azimuth", "elevation")):
        right.bar(
            np.arange(3) + 0.4 * i - 0.2,
            [results[n]["los_rate_rms_deg_per_s"][axis] for n in names],
            width=0.4,
            label=axis,
        )
    right.set_xticks(range(3), names)
    right.set_ylabel("line-of-sight rate RMS (°/s)")
    right.set_yscale("log")
    right.legend()
    fig.suptitle(f"TorqueStabilize: PPO after {args.steps} steps ({wall:.0f} s) vs rate loops")
    with atomic_output_dir(args.out) as work:
        (work / "rl.json").write_text(json.dumps(summary, indent=2) + "\n")
        fig.savefig(work / "rl.png", dpi=100)
    plt.close(fig)
    for name, r in results.items():
        rms = r["los_rate_rms_deg_per_s"]
        print(
            f"{name:7s} return {r['mean_return']:12.1f}  LOS rate RMS az {rms['azimuth']:.3g} "
            f"el {rms['elevation']:.3g} °/s  isolation el {r['isolation_db_elevation']:.1f} dB"
        )
    print(f"wrote {args.out}/rl.json, rl.png ({wall:.0f} s of training)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
