"""Peer runner: a stable-baselines3 expert (TD3, SAC; sb3-contrib's CrossQ) with rl-zoo's settings.

Runs in any Python with stable-baselines3, sb3-contrib and Gymnasium's MuJoCo tasks (apprentice's
``[bench]`` extra installs them next to apprentice, so ``--peer stable-baselines3=$(which
python)`` will do) and never imports apprentice.

Settings: rl_zoo3 2.9.2's ``hyperparams/{td3,sac,crossq}.yml`` for the MuJoCo tasks (their
``mujoco-defaults``, the same for Hopper, HalfCheetah, Walker2d and Ant): TD3 learning rate
1e-3, batch 256, 10k random steps, normal action noise 0.1, nets [400, 300]; SAC its defaults
with 10k random steps; CrossQ learning rate 1e-3, 5k random steps, policy delay 3, the actor
[256, 256], and the critics (256, 256) where the zoo has (2048, 2048) (as apprentice's CrossQ
has on CPUs: the zoo's critics cost about 40x the arithmetic of a step). Elsewhere (Pendulum-v1
and the other tasks without a MuJoCo entry) each learner's stable-baselines3 defaults.

The protocol is apprentice's ``expert`` cells': the clock starts with training; every
``--eval-every`` env steps the policy plays ``--check-episodes`` episodes (most likely actions,
episode i from ``reset(seed=SEED + i)``; their time counts); training stops when that mean
reaches ``--target`` or after ``--time-s`` seconds or ``--steps`` steps; then ``--eval-episodes``
episodes, episode i from ``reset(seed=EVAL_SEED + i)`` (``--eval-seed``, 1000), score the policy. Writes one JSON record.

    python sb3_expert.py --env Hopper-v5 --algo td3 --seed 0 --steps 300000 \\
        --time-s 3600 --target 3245.8 --out peer.json
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from stable_baselines3.common.callbacks import BaseCallback

EVAL_SEED = 1000
MUJOCO = ("Hopper", "HalfCheetah", "Walker2d", "Ant", "Humanoid")
ZOO: dict[str, dict[str, Any]] = {
    "td3": {
        "learning_starts": 10_000,
        "learning_rate": 1e-3,
        "batch_size": 256,
        "train_freq": 1,
        "gradient_steps": 1,
        "noise_std": 0.1,
        "policy_kwargs": {"net_arch": [400, 300]},
    },
    "sac": {"learning_starts": 10_000},
    "crossq": {
        "learning_starts": 5_000,
        "learning_rate": 1e-3,
        "buffer_size": 1_000_000,
        "policy_delay": 3,
        "policy_kwargs": {"net_arch": {"pi": [256, 256], "qf": [256, 256]}},
    },
}
"""rl-zoo's MuJoCo settings per learner (CrossQ's critics narrowed: see the module docs)."""


def settings(algo: str, env_id: str) -> dict[str, Any]:
    """The learner's keyword arguments on ``env_id``: rl-zoo's on MuJoCo, its defaults elsewhere."""
    if env_id.split("-")[0] in MUJOCO:
        return dict(ZOO[algo])
    return {}


def build(algo: str, env: gym.Env, seed: int, given: dict[str, Any]) -> Any:
    """The stable-baselines3 learner ``algo`` with ``given`` settings."""
    given = dict(given)
    std = given.pop("noise_std", None)
    if std is not None:
        from stable_baselines3.common.noise import NormalActionNoise

        n = int(np.prod(env.action_space.shape))
        given["action_noise"] = NormalActionNoise(np.zeros(n), std * np.ones(n))
    if algo == "crossq":
        from sb3_contrib import CrossQ

        cls: Any = CrossQ
    else:
        cls = {"td3": stable_baselines3.TD3, "sac": stable_baselines3.SAC}[algo]
    return cls("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **given)


def mean_return(model: Any, env_id: str, episodes: int, seed: int) -> float:
    """Mean return of the most likely actions, episode i from ``reset(seed=seed + i)``."""
    env = gym.make(env_id)
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--env", required=True)
    p.add_argument("--algo", required=True, choices=sorted(ZOO))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=300_000)
    p.add_argument("--time-s", type=float, default=None)
    p.add_argument("--target", type=float, default=None)
    p.add_argument("--eval-every", type=int, default=10_000)
    p.add_argument("--check-episodes", type=int, default=10)
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--eval-seed", type=int, default=EVAL_SEED)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    # the threads apprentice's learner of the same cell may take (APPRENTICE_THREADS, which the
    # bench's workers set to their share of the cores)
    torch.set_num_threads(int(os.environ.get("APPRENTICE_THREADS", "1")))

    env = gym.make(args.env)
    given = settings(args.algo, args.env)
    model = build(args.algo, env, args.seed, given)
    state: dict[str, Any] = {"stopped": "budget", "next": args.eval_every, "evaluations": []}

    class Watch(BaseCallback):
        def _on_training_start(self) -> None:
            state["start"] = time.perf_counter()

        def _on_step(self) -> bool:
            elapsed = time.perf_counter() - state["start"]
            if args.time_s is not None and elapsed >= args.time_s:
                state["stopped"] = "time"
                return False
            if args.target is not None and self.num_timesteps >= state["next"]:
                state["next"] = self.num_timesteps + args.eval_every
                ret = mean_return(self.model, args.env, args.check_episodes, args.seed)
                state["evaluations"].append(
                    {"env_steps": self.num_timesteps, "train_s": elapsed, "mean_return": ret}
                )
                if ret >= args.target:
                    state["stopped"] = "target"
                    return False
            return True

    model.learn(total_timesteps=args.steps, callback=Watch())
    train_s = time.perf_counter() - state["start"]
    env_steps = int(model.num_timesteps)
    final = mean_return(model, args.env, args.eval_episodes, args.eval_seed)
    record = {
        "lib": "stable-baselines3",
        "version": stable_baselines3.__version__,
        "algo": args.algo,
        "env": args.env,
        "seed": args.seed,
        "return": final,
        "env_steps": env_steps,
        "train_s": train_s,
        "steps_per_second": env_steps / train_s if train_s > 0 else None,
        "stopped": state["stopped"],
        "target": args.target,
        "target_evaluations": state["evaluations"],
        "settings": json.dumps(given, sort_keys=True) if given else "its defaults",
        "threads": torch.get_num_threads(),
    }
    args.out.write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
