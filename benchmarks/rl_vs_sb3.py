"""RL learners against stable-baselines3 (and sb3-contrib's TRPO) on CartPole-v1, same run.

For each algorithm both libraries train with the same hyperparameters (apprentice's defaults,
translated field by field; the table below lists the mapping) for the same number of env steps.
Every ``--eval-every`` steps the clock stops and the policy plays 20 deterministic episodes, so
"time to 475" is training time only. Figures per algorithm: env steps/s (training), wall time to
a mean return >= 475, and the final mean return over 20 episodes. apprentice steps Gymnasium's
native CartPole vector env (what it picks for an env id); stable-baselines3 its DummyVecEnv.
ACKTR has no stable-baselines3 counterpart (it was dropped after SB2), so it runs alone.
Both libraries run on one torch thread (faster than two for these small networks on a 2-core
machine, for both).

    pip install -e ".[bench]" && python benchmarks/rl_vs_sb3.py [--algos ppo,a2c] [--seeds 0,1]

Prints a table with ratios and writes benchmarks/results/rl_vs_sb3.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import stable_baselines3
import torch
from rich.console import Console
from rich.table import Table
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

import apprentice.rl  # noqa: F401  (registers the learners)
from apprentice import registry
from apprentice.envs import make_vec
from apprentice.eval import evaluate

ENV_ID = "CartPole-v1"
TARGET = 475.0
BUDGET = {"ppo": 100_000, "a2c": 400_000, "dqn": 60_000, "trpo": 100_000, "acktr": 200_000}


class Clock:
    """Training time with evaluation pauses taken out; records the first time to TARGET."""

    def __init__(self, eval_every: int, evaluate_fn: Callable[[], float]) -> None:
        self.eval_every = eval_every
        self.evaluate_fn = evaluate_fn
        self.next_eval = eval_every
        self.start = time.perf_counter()
        self.paused = 0.0
        self.time_to_target: float | None = None
        self.steps_to_target: int | None = None
        self.curve: list[tuple[int, float, float]] = []

    def elapsed(self) -> float:
        return time.perf_counter() - self.start - self.paused

    def maybe_eval(self, steps: int) -> None:
        if steps < self.next_eval:
            return
        self.next_eval = steps + self.eval_every
        now = self.elapsed()
        t0 = time.perf_counter()
        ret = self.evaluate_fn()
        self.paused += time.perf_counter() - t0
        self.curve.append((steps, now, ret))
        if ret >= TARGET and self.time_to_target is None:
            self.time_to_target, self.steps_to_target = now, steps


def eval_apprentice(policy: Any, seed: int) -> float:
    env = make_vec(ENV_ID, 4)
    try:
        return evaluate(policy, env, 20, seed=seed, deterministic=True, progress=False).mean_return
    finally:
        env.close()


def eval_sb3(model: Any, seed: int) -> float:
    from stable_baselines3.common.evaluation import evaluate_policy

    env = make_vec_env(ENV_ID, n_envs=4, seed=seed)
    try:
        mean, _ = evaluate_policy(model, env, n_eval_episodes=20, deterministic=True)
        return float(mean)
    finally:
        env.close()


def run_apprentice(algo: str, steps: int, seed: int, eval_every: int) -> dict[str, Any]:
    learner = registry.learner(algo)(seed=seed)
    learner.setup(ENV_ID)  # build networks and optimizers outside the clock, as for the peer
    clock = Clock(eval_every, lambda: eval_apprentice(learner.policy, seed + 1000))
    learner.learn(
        ENV_ID, steps, callback=lambda lrn, m: clock.maybe_eval(lrn.env_steps), progress=False
    )
    train_s = clock.elapsed()
    return {
        "config": asdict(learner.config),
        "steps": learner.env_steps,
        "train_s": train_s,
        "steps_per_s": learner.env_steps / train_s,
        "time_to_target_s": clock.time_to_target,
        "steps_to_target": clock.steps_to_target,
        "final_return": eval_apprentice(learner.policy, seed + 2000),
        "curve": clock.curve,
    }


def sb3_model(algo: str, cfg: Any, seed: int) -> Any:
    """The stable-baselines3 learner with apprentice's hyperparameters ``cfg``."""
    from stable_baselines3 import A2C, DQN, PPO

    def lr(value: float, kind: str) -> Any:
        return (lambda f: f * value) if kind == "linear" else value

    if algo in ("ppo", "a2c", "trpo"):
        env = make_vec_env(ENV_ID, n_envs=cfg.n_envs, seed=seed)
        net = {
            "net_arch": {"pi": list(cfg.hidden_sizes), "vf": list(cfg.hidden_sizes)},
            "activation_fn": {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[cfg.activation],
        }
        common = {
            "n_steps": cfg.n_steps,
            "gamma": cfg.gamma,
            "gae_lambda": cfg.gae_lambda,
            "normalize_advantage": cfg.normalize_advantage,
            "seed": seed,
            "device": "cpu",
            "learning_rate": lr(cfg.learning_rate, cfg.lr_schedule),
        }
        if algo == "ppo":
            return PPO(
                "MlpPolicy",
                env,
                batch_size=cfg.batch_size,
                n_epochs=cfg.n_epochs,
                clip_range=lr(cfg.clip_range, cfg.clip_schedule),
                ent_coef=cfg.ent_coef,
                vf_coef=cfg.vf_coef,
                max_grad_norm=cfg.max_grad_norm,
                target_kl=cfg.target_kl or None,
                policy_kwargs=net,
                **common,
            )
        if algo == "a2c":
            return A2C(
                "MlpPolicy",
                env,
                ent_coef=cfg.ent_coef,
                vf_coef=cfg.vf_coef,
                max_grad_norm=cfg.max_grad_norm,
                rms_prop_eps=cfg.rms_eps,
                policy_kwargs={
                    **net,
                    "optimizer_kwargs": {"alpha": cfg.rms_alpha, "eps": cfg.rms_eps},
                },
                **common,
            )
        from sb3_contrib import TRPO

        return TRPO(
            "MlpPolicy",
            env,
            batch_size=cfg.critic_batch_size,
            n_critic_updates=cfg.n_critic_updates,
            cg_max_steps=cfg.cg_iters,
            cg_damping=cfg.cg_damping,
            line_search_shrinking_factor=cfg.line_search_shrink,
            line_search_max_iter=cfg.line_search_steps,
            target_kl=cfg.max_kl,
            policy_kwargs=net,
            **common,
        )
    if algo == "dqn":
        env = make_vec_env(ENV_ID, n_envs=cfg.n_envs, seed=seed)
        return DQN(
            "MlpPolicy",
            env,
            learning_rate=cfg.learning_rate,
            buffer_size=cfg.buffer_size,
            learning_starts=cfg.learning_starts,
            batch_size=cfg.batch_size,
            gamma=cfg.gamma,
            train_freq=cfg.train_freq,
            gradient_steps=cfg.gradient_steps,
            target_update_interval=cfg.target_update_interval,
            tau=cfg.tau,
            exploration_fraction=cfg.exploration_fraction,
            exploration_initial_eps=cfg.exploration_initial_eps,
            exploration_final_eps=cfg.exploration_final_eps,
            max_grad_norm=cfg.max_grad_norm or 1e9,
            policy_kwargs={"net_arch": list(cfg.hidden_sizes)},
            seed=seed,
            device="cpu",
        )
    raise KeyError(algo)


def run_sb3(algo: str, steps: int, seed: int, eval_every: int) -> dict[str, Any]:
    cfg = registry.learner(algo).config_class()
    model = sb3_model(algo, cfg, seed)

    class Hook(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            clock.maybe_eval(self.num_timesteps)

    clock = Clock(eval_every, lambda: eval_sb3(model, seed + 1000))
    model.learn(steps, callback=Hook())
    train_s = clock.elapsed()
    return {
        "steps": int(model.num_timesteps),
        "train_s": train_s,
        "steps_per_s": model.num_timesteps / train_s,
        "time_to_target_s": clock.time_to_target,
        "steps_to_target": clock.steps_to_target,
        "final_return": eval_sb3(model, seed + 2000),
        "curve": clock.curve,
    }


def fmt(x: float | None, digits: int = 1) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--algos", default="ppo,a2c,trpo,acktr,dqn")
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--eval-every", type=int, default=10_000)
    parser.add_argument("--steps", type=int, default=0, help="override every budget (smoke runs)")
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "rl_vs_sb3.json"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    seeds = [int(s) for s in args.seeds.split(",")]
    records: list[dict[str, Any]] = []
    budget = {a: args.steps or n for a, n in BUDGET.items()}
    for algo in args.algos.split(","):
        for seed in seeds:
            ours = run_apprentice(algo, budget[algo], seed, args.eval_every)
            peer = None if algo == "acktr" else run_sb3(algo, budget[algo], seed, args.eval_every)
            records.append({"algo": algo, "seed": seed, "apprentice": ours, "sb3": peer})
            Console().print(
                f"{algo} seed {seed}: ours {ours['steps_per_s']:.0f} steps/s, "
                f"final {ours['final_return']:.1f}"
                + (
                    f"; sb3 {peer['steps_per_s']:.0f} steps/s, final {peer['final_return']:.1f}"
                    if peer
                    else ""
                )
            )
    table = Table(
        title=f"RL learners on {ENV_ID}: apprentice vs stable-baselines3 {stable_baselines3.__version__}"
    )
    for col in (
        "algo",
        "seed",
        "steps",
        "steps/s ours",
        "steps/s sb3",
        "ratio",
        "s to 475 ours",
        "s to 475 sb3",
        "final ours",
        "final sb3",
    ):
        table.add_column(col, justify="right")
    for r in records:
        o, p = r["apprentice"], r["sb3"]
        table.add_row(
            r["algo"],
            str(r["seed"]),
            str(o["steps"]),
            f"{o['steps_per_s']:.0f}",
            fmt(p and p["steps_per_s"], 0),
            fmt(p and o["steps_per_s"] / p["steps_per_s"], 2),
            fmt(o["time_to_target_s"]),
            fmt(p and p["time_to_target_s"]),
            fmt(o["final_return"]),
            fmt(p and p["final_return"]),
        )
    Console().print(table)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "sb3": stable_baselines3.__version__,
        "threads": 1,
        "numpy": np.__version__,
        "target": TARGET,
        "budget": BUDGET,
    }
    args.out.write_text(
        json.dumps({"meta": meta, "records": records}, indent=2, default=str) + "\n"
    )
    Console().print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
