"""Evaluation throughput: apprentice.evaluate against stable-baselines3's evaluate_policy.

Both run the same policy for the same number of CartPole-v1 episodes with 8 env copies and the
same per-copy episode quotas. Two policies: the scripted controller (so the loop and the env
dominate) and a 64x64 tanh MLP (so the forward pass counts too). apprentice runs on Gymnasium's
native CartPole vector env (what `apprentice.envs.make_vec` picks) and, to separate the loop from
the env, on a SyncVectorEnv of single envs; stable-baselines3 runs on its DummyVecEnv.

    pip install -e ".[bench]" && python benchmarks/eval_vs_sb3.py [--episodes 200] [--repeats 3]

Prints a table of episodes/s and ratios and writes benchmarks/results/eval_vs_sb3.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from rich.console import Console
from rich.table import Table
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from apprentice import evaluate
from apprentice.envs import make_vec
from apprentice.experts import scripted_expert
from apprentice.nn import TorchPolicy

N_ENVS = 8


class ScriptedForSB3:
    """The scripted controller behind stable-baselines3's ``predict`` interface."""

    def __init__(self) -> None:
        self.expert = scripted_expert("cartpole")

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        return self.expert.act(obs), None


def timed(fn, repeats):
    best = float("inf")
    out = None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "eval_vs_sb3.json"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)

    native = make_vec("CartPole-v1", N_ENVS)
    sync = gym.make_vec("CartPole-v1", num_envs=N_ENVS, vectorization_mode="sync")
    sb3_env = make_vec_env("CartPole-v1", n_envs=N_ENVS, seed=0)

    ppo = PPO("MlpPolicy", sb3_env, seed=0, device="cpu")  # 64x64 tanh actor, like TorchPolicy's
    ours_mlp = TorchPolicy(native.single_observation_space, native.single_action_space, seed=0)
    policies = {
        "scripted": (scripted_expert("cartpole"), ScriptedForSB3()),
        "mlp 64x64": (ours_mlp, ppo),
    }
    rows = []
    for name, (ours, theirs) in policies.items():
        n = args.episodes if name == "scripted" else args.episodes * 4  # MLP episodes are short
        t_native, r_native = timed(
            lambda ours=ours, n=n: evaluate(ours, native, n, seed=0, deterministic=True),
            args.repeats,
        )
        t_sync, r_sync = timed(
            lambda ours=ours, n=n: evaluate(ours, sync, n, seed=0, deterministic=True), args.repeats
        )
        t_sb3, (sb3_returns, sb3_lengths) = timed(
            lambda theirs=theirs, n=n: evaluate_policy(
                theirs, sb3_env, n_eval_episodes=n, deterministic=True, return_episode_rewards=True
            ),
            args.repeats,
        )
        steps = {
            "native": sum(r_native.lengths),
            "sync": sum(r_sync.lengths),
            "sb3": int(np.sum(sb3_lengths)),
        }
        rows.append(
            {
                "policy": name,
                "episodes": n,
                "apprentice_native_eps_per_s": n / t_native,
                "apprentice_sync_eps_per_s": n / t_sync,
                "sb3_eps_per_s": n / t_sb3,
                "apprentice_native_steps_per_s": steps["native"] / t_native,
                "apprentice_sync_steps_per_s": steps["sync"] / t_sync,
                "sb3_steps_per_s": steps["sb3"] / t_sb3,
                "speedup_native_vs_sb3_steps": (steps["native"] / t_native)
                / (steps["sb3"] / t_sb3),
                "speedup_sync_vs_sb3_steps": (steps["sync"] / t_sync) / (steps["sb3"] / t_sb3),
                "mean_return": {
                    "apprentice_native": r_native.mean_return,
                    "apprentice_sync": r_sync.mean_return,
                    "sb3": float(np.mean(sb3_returns)),
                },
            }
        )

    table = Table(title=f"evaluation on CartPole-v1, {N_ENVS} env copies, best of {args.repeats}")
    for col in (
        "policy",
        "episodes",
        "apprentice native steps/s",
        "apprentice sync steps/s",
        "sb3 steps/s",
        "native / sb3",
        "sync / sb3",
    ):
        table.add_column(col, justify="left" if col == "policy" else "right")
    for r in rows:
        table.add_row(
            r["policy"],
            str(r["episodes"]),
            f"{r['apprentice_native_steps_per_s']:,.0f}",
            f"{r['apprentice_sync_steps_per_s']:,.0f}",
            f"{r['sb3_steps_per_s']:,.0f}",
            f"{r['speedup_native_vs_sb3_steps']:.2f}x",
            f"{r['speedup_sync_vs_sb3_steps']:.2f}x",
        )
    Console().print(table)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "benchmark": "eval_vs_sb3",
        "python": platform.python_version(),
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gym.__version__,
        "n_envs": N_ENVS,
        "repeats": args.repeats,
        "rows": rows,
    }
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
