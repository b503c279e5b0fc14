"""A reinforcement-learning baseline on ``TorqueStabilize``: PPO against the rate loops.

The scenario: a 1 Hz carrier sway plus broadband vibration, MPU-6050 class
sensors, the Kalman filter. By default (``--action-mode rate``) the policy is
a *residual* on top of the scenario's PI rate loop: its action, held for
``--action-repeat`` control ticks (100 Hz at the default 10), adds up to
± ``--max-rate`` to the PI's rate command, so the zero action is the PI
itself. ``--action-mode torque`` gives the policy the motor torques instead
(the PI replaced), the harder case.

Training runs N gimbals through :class:`gimbal_sim.env.sb3.GimbalVecEnv` (one
batch-first loop, compiled ticks with ``fused=True``) under SB3's
``VecMonitor`` (episode statistics) and ``VecNormalize`` (observations and
rewards scaled by running statistics), with one torch thread. The policy is
then evaluated, beside the scenario's PI and PI + DOB (the same scenario in
rate mode with the zero action: the built-in controller), on evaluation
seeds training never saw, every control tick observed (the policy queried
every ``action_repeat`` ticks and its action held, which is exactly the
training environment's step):

* the mean reward per control tick (the environment's reward);
* the line-of-sight rate RMS per axis (°/s), from ``info["los_rate_error"]``;
* the elevation isolation, 20·log10(LOS rate RMS / carrier pitch-rate RMS), a
  small-angle reading (the carrier's pitch rate stands for its rate about the
  elevation axis, exact at zero gimbal angles).

``--compare [LABEL=]FILE`` adds rows: other scenario files (a tuned one,
``gimbal-sim tune ... --out DIR`` → ``DIR/tuned.toml``) run the same way as
the PI row, rate mode with the zero action, on the same seeds (the label
defaults to the file's stem, or its folder's name for ``tuned.toml``).
``--policy DIR`` evaluates the policy a previous run saved in ``DIR`` (its
``ppo.zip``, ``vecnormalize.pkl`` and the task settings in its ``rl.json``)
instead of training one.

Writes ``rl.json`` (the settings, the training wall time, every number),
``rl.png`` (reward and LOS rate RMS per controller), and the policy
(``ppo.zip``) with its ``VecNormalize`` statistics (``vecnormalize.pkl``) into
``--out``.

Needs the ``rl`` extra (Stable-Baselines3, with torch).

Run: ``python experiments/rl_torque_stabilize.py --out runs/rl [--steps 600000] [--quick]
[--policy DIR] [--compare [LABEL=]FILE ...]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

import gimbal_sim  # noqa: F401  (registers the ids)
from gimbal_sim.outputs import atomic_output_dir, check_output_dir

ENV_ID = "gimbal_sim/TorqueStabilize-v0"
DEG = math.pi / 180.0


def evaluate(
    policy, seeds: list[int], ticks: int, repeat: int, scenario="torque-stabilize", **kwargs
) -> dict:
    """One episode per seed (a batch, every control tick) of ``scenario``: ``policy``
    (batched observations → actions) queried every ``repeat`` ticks and held, or the zero
    action (None)."""
    from gimbal_sim.env import GimbalVectorEnv

    # one tick a step whatever the policy's repeat: the holding is done here
    kwargs = {**kwargs, "action_repeat": 1}
    env = GimbalVectorEnv(
        num_envs=len(seeds), max_episode_steps=ticks, scenario=scenario, **kwargs
    )
    obs, info = env.reset(seed=seeds)
    start = info["time"][0]
    action = np.zeros((len(seeds), 2), dtype=np.float32)
    rewards, errors, carrier = [], [], []
    for k in range(ticks):
        if policy is not None and k % repeat == 0:
            action = policy(obs)
        obs, reward, terminated, _, info = env.step(action)
        rewards.append(reward)
        errors.append(info["los_rate_error"])
        carrier.append(info["carrier_velocity"][:, 4])
        if terminated.any():
            break
    env.close()
    errors, carrier = np.array(errors), np.array(carrier)  # (T, B, 2), (T, B)
    rms = np.sqrt(np.mean(errors**2, axis=(0, 1)))
    return {
        "mean_reward_per_tick": float(np.mean(rewards)),
        "ticks": len(rewards),
        "simulated_s": float(info["time"][0] - start),
        "terminated": bool(terminated.any()),
        "los_rate_rms_deg_per_s": {"azimuth": rms[0] / DEG, "elevation": rms[1] / DEG},
        "isolation_db_elevation": float(20 * np.log10(rms[1] / np.sqrt(np.mean(carrier**2)))),
    }


def compare_entry(text: str) -> tuple[str, Path]:
    """``LABEL=FILE`` or ``FILE`` → (label, path); the label defaults to the file's stem, or
    its folder's name for a tuner's ``tuned.toml``."""
    label, sep, file = text.rpartition("=")
    path = Path(file)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"--compare {text!r}: {file!r} is not a file")
    if not sep:
        label = path.parent.name if path.stem == "tuned" else path.stem
    if not label:
        raise argparse.ArgumentTypeError(f"--compare {text!r}: the label is empty")
    return label, path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--steps", type=int, default=600_000, help="training env steps")
    parser.add_argument("--envs", type=int, default=32, help="gimbals trained side by side")
    parser.add_argument("--action-mode", choices=("rate", "torque"), default="rate")
    parser.add_argument(
        "--action-repeat", type=int, default=10, help="control ticks each action is held"
    )
    parser.add_argument(
        "--max-rate", type=float, default=2.0, help="rate mode: °/s an action of ±1 adds"
    )
    parser.add_argument("--eval-seeds", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="a few thousand steps, short runs")
    parser.add_argument(
        "--policy",
        type=Path,
        help="evaluate the policy saved in this folder by a previous run (no training); "
        "its rl.json's task settings replace --action-mode, --action-repeat, --max-rate",
    )
    parser.add_argument(
        "--compare",
        type=compare_entry,
        nargs="+",
        default=[],
        metavar="[LABEL=]FILE",
        help="scenario files also evaluated (rate mode, zero action), e.g. a tuned.toml",
    )
    args = parser.parse_args(argv)
    check_output_dir(args.out)
    trained = None
    if args.policy is not None:
        files = [args.policy / name for name in ("ppo.zip", "vecnormalize.pkl", "rl.json")]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            parser.error(f"--policy {args.policy}: missing {', '.join(missing)}")
        trained = json.loads(files[2].read_text())
        args.action_mode = trained["action_mode"]
        args.action_repeat = trained["action_repeat"]
        args.max_rate = trained["max_rate_deg_per_s"]
    labels = [label for label, _ in args.compare]
    if len(set(labels)) < len(labels) or set(labels) & {"ppo", "pi", "pi_dob"}:
        parser.error(f"--compare labels {labels}: each once, none of ppo, pi, pi_dob")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from gimbal_sim.env.sb3 import GimbalVecEnv

    # the machine's cores are the gimbals' (and other people's): one thread for torch
    torch.set_num_threads(1)
    envs, steps, eval_seeds = args.envs, args.steps, args.eval_seeds
    episode_steps = None  # the scenario's 2 s
    if args.quick:
        envs, steps, eval_seeds, episode_steps = 4, 1024, 2, 50
    task = {"action_mode": args.action_mode, "action_repeat": args.action_repeat}
    if args.action_mode == "rate":
        task["max_rate"] = args.max_rate * DEG
    base = GimbalVecEnv(ENV_ID, num_envs=envs, max_episode_steps=episode_steps, fused=True, **task)
    base.seed(args.seed)
    if trained is not None:
        train = VecNormalize.load(str(args.policy / "vecnormalize.pkl"), VecMonitor(base))
        model = PPO.load(args.policy / "ppo.zip", env=train, device="cpu")
        wall, training_return = trained["training_wall_s"], trained["training_ep_rew_mean"]
        steps = trained["training_steps"]
    else:
        train = VecNormalize(VecMonitor(base), gamma=0.99)
        n_steps = 128 if not args.quick else 64
        model = PPO(
            "MlpPolicy",
            train,
            n_steps=n_steps,
            batch_size=min(512, n_steps * envs),
            n_epochs=5,
            gamma=0.99,
            gae_lambda=0.95,
            learning_rate=3e-4,
            # start near the zero action (the PI itself, in rate mode), exploring gently
            policy_kwargs={"log_std_init": -1.0, "net_arch": [64, 64]},
            seed=args.seed,
            verbose=0,
            device="cpu",
        )
        start = time.perf_counter()
        model.learn(total_timesteps=steps)
        wall = time.perf_counter() - start
        # episodes of the last rollouts, as VecMonitor logged them (SB3's ep_rew_mean)
        training_return = float(np.mean([e["r"] for e in model.ep_info_buffer] or [np.nan]))
    train.training = False
    train.close()
    # evaluation seeds start past every seed training used
    seeds = [10_000 + i for i in range(eval_seeds)]
    ticks = (episode_steps or base.max_episode_steps) * args.action_repeat

    def policy(obs: np.ndarray) -> np.ndarray:
        return model.predict(train.normalize_obs(obs), deterministic=True)[0]

    results = {
        "ppo": evaluate(policy, seeds, ticks, args.action_repeat, fused=True, **task),
        "pi": evaluate(None, seeds, ticks, 1, fused=True, action_mode="rate"),
        # the fused tick has no disturbance observer: the general path
        "pi_dob": evaluate(None, seeds, ticks, 1, action_mode="rate", controller="pi_dob"),
    }
    for label, path in args.compare:
        # the general path: a compared file may hold a controller the fused tick lacks
        results[label] = evaluate(None, seeds, ticks, 1, scenario=path, action_mode="rate")
    summary = {
        "env_id": ENV_ID,
        "action_mode": args.action_mode,
        "action_repeat": args.action_repeat,
        "max_rate_deg_per_s": args.max_rate if args.action_mode == "rate" else None,
        "training_steps": steps,
        "training_ticks": steps * args.action_repeat,
        "training_wall_s": wall,
        "training_ep_rew_mean": training_return,
        "envs": trained["envs"] if trained is not None else envs,
        "policy_from": None if args.policy is None else str(args.policy),
        "compared": {label: str(path) for label, path in args.compare},
        "evaluation_seeds": seeds,
        "evaluation_ticks": ticks,
        "seed": args.seed,
        "quick": args.quick,
        "results": results,
    }
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results)
    fig, (left, right) = plt.subplots(
        1, 2, figsize=(9 + 0.8 * len(args.compare), 3.5), constrained_layout=True
    )
    left.bar(
        names,
        [results[n]["mean_reward_per_tick"] for n in names],
        color=[f"C{i}" for i in range(len(names))],
    )
    left.set_ylabel("mean reward per control tick")
    for i, axis in enumerate(("azimuth", "elevation")):
        right.bar(
            np.arange(len(names)) + 0.4 * i - 0.2,
            [results[n]["los_rate_rms_deg_per_s"][axis] for n in names],
            width=0.4,
            label=axis,
        )
    right.set_xticks(range(len(names)), names, rotation=20)
    right.set_ylabel("line-of-sight rate RMS (°/s)")
    right.set_yscale("log")
    right.legend()
    what = "residual on the PI" if args.action_mode == "rate" else "torque"
    fig.suptitle(f"TorqueStabilize: PPO ({what}) after {steps} steps ({wall:.0f} s) vs rate loops")
    with atomic_output_dir(args.out) as work:
        (work / "rl.json").write_text(json.dumps(summary, indent=2) + "\n")
        # the policy and the observation statistics it was trained with
        model.save(work / "ppo.zip")
        train.save(str(work / "vecnormalize.pkl"))
        fig.savefig(work / "rl.png", dpi=100)
    plt.close(fig)
    width = max(map(len, names))
    for name, r in results.items():
        rms = r["los_rate_rms_deg_per_s"]
        print(
            f"{name:{width}s} reward/tick {r['mean_reward_per_tick']:9.4f}  LOS rate RMS az "
            f"{rms['azimuth']:.3g} el {rms['elevation']:.3g} °/s  isolation el "
            f"{r['isolation_db_elevation']:.1f} dB"
        )
    print(f"wrote {args.out}/rl.json, rl.png ({wall:.0f} s of training)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
