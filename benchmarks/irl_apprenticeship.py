"""Apprenticeship learning (Abbeel & Ng 2004) on the self-driving IRL survey's three-sensor car.

Protocol: ``apprentice/SensorCar-v0`` (fixed start, 1000-step episodes, the 8 features of the
observation as ``phi``). ``mu_E`` is estimated from ``DEMOS`` (20) episodes of the scripted
expert ``scripted:sensor-car`` with ``gamma = 0.99``. Each method (projection, then max-margin)
runs from ``pi_0`` = uniformly random actions; every RL step trains a fresh PPO (``PPO_CONFIG``)
for ``RL_STEPS`` env steps on ``w / ||w||`` and measures ``mu_i`` from ``MC_EPISODES`` seeded
rollouts with most likely actions; at most ``ITERATIONS`` RL steps, or until ``t <= EPSILON``.

Reported per method: the RL steps run, the margin ``t_i`` of every iteration, the final margin,
``||mu_E - mu_mix||`` of the mixture (the QP's lambda), wall time, and the *true* reward (the
env's, ``w* . phi(s')`` with the default ``w*``, undiscounted over the episode) and survival
(episodes not ended by a crash) of the best single policy and of the mixed policy (one
``pi_i`` per episode, drawn with lambda), against the expert's: on the fixed start (``EVAL``
episodes, deterministic env, so these repeat) and from jittered starts
(``SensorCarConfig(random_start=True)``, ``EVAL`` episodes; the first reset seeded 1000). Per RL
step also its *gain* ``w_i . (mu_i - mu_E) / ||w_i||``, >= 0 when the RL step is good enough for
the algorithm's guarantee.

No peer library is measured: there is no maintained apprenticeship-learning implementation to
install here (the known ones are unmaintained notebooks and course code), so the expert and the
random start policy are the references.

    python benchmarks/irl_apprenticeship.py [--quick] [--seed 0]

Prints a table and writes benchmarks/results/irl_apprenticeship.json. One torch thread; the
full run takes about 5 minutes of one core (338 s alone, 548 s with the machine's 2 cores shared).

What it showed (seed 0): projection brings ``t`` from 71.8 to 2.4 (``||mu_E - mu_mix|| = 0.36``)
but its best policy still crashes after 543 steps: at ``gamma = 0.99`` the features after step
~300 weigh under 5% in ``mu`` (``gamma^543 = 0.004``), so matching ``mu`` does not see a late
crash. Max-margin stalls at ``t = 15.1`` from the third RL step on: every PPO run there has a
negative gain (it does not beat the expert under its own ``w``), so the new constraints do not
cut; its mixture of ``pi_1`` and ``pi_2`` survives 60% of fixed-start episodes.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from rich.console import Console
from rich.table import Table

import apprentice  # noqa: F401  (registers the envs)
from apprentice.data import Trajectory, collect
from apprentice.envs.sensor_car import FEATURES, SensorCarConfig
from apprentice.experts import resolve_expert
from apprentice.irl import ApprenticeshipConfig, apprenticeship
from apprentice.irl.apprenticeship import EpisodeMixture, Iteration
from apprentice.nn import Policy
from apprentice.rewards import LinearReward
from apprentice.rl import PPOConfig

ENV = "apprentice/SensorCar-v0"
GAMMA = 0.99
DEMOS = 20
RL_STEPS = 50_000
MC_EPISODES = 5
ITERATIONS = 10
EPSILON = 1.0
"""In units of mu, which sums to about 1 / (1 - gamma) = 100 per unit feature: 1% of that."""
EVAL = 20
PPO_CONFIG = PPOConfig(n_envs=8, n_steps=128, batch_size=256, gamma=GAMMA)
"""PPO with a 1024-step rollout; on the true reward it survives the whole episode (fixed start,
most likely actions) after 50k steps on this machine."""
QUICK = {"rl_steps": 4096, "mc_episodes": 1, "iterations": 2, "eval": 2, "demos": 2}


def _summary(trajs: list[Trajectory]) -> dict[str, float]:
    return {
        "return": float(np.mean([t.ret for t in trajs])),
        "length": float(np.mean([len(t) for t in trajs])),
        "survival": float(np.mean([not t.terminated for t in trajs])),
    }


def _play(actor: Policy | EpisodeMixture, n: int) -> dict[str, Any]:
    """True-reward return and survival, fixed start and jittered starts (most likely actions)."""
    out: dict[str, Any] = {}
    for name, env in (
        ("fixed", gym.make(ENV)),
        ("jittered", gym.make(ENV, config=SensorCarConfig(random_start=True))),
    ):
        if isinstance(actor, EpisodeMixture):
            trajs = actor.collect(env, n, seed=1000, deterministic=True)
        else:
            trajs = collect(actor, env, n_episodes=n, seed=1000, deterministic=True)
        out[name] = _summary(trajs)
        env.close()
    return out


def run(seed: int = 0, quick: bool = False) -> dict[str, Any]:
    """Both methods on SensorCar; returns the figures described in the module docstring."""
    torch.set_num_threads(1)
    q = QUICK if quick else {}
    rl_steps = q.get("rl_steps", RL_STEPS)
    mc_episodes = q.get("mc_episodes", MC_EPISODES)
    iterations = q.get("iterations", ITERATIONS)
    n_eval = q.get("eval", EVAL)
    n_demos = q.get("demos", DEMOS)

    env = gym.make(ENV)
    scripted = resolve_expert("scripted:sensor-car", env.observation_space, env.action_space)
    demos = collect(scripted, env, n_episodes=n_demos, seed=seed, deterministic=True)
    env.close()
    out: dict[str, Any] = {
        "env": ENV,
        "features": list(FEATURES),
        "seed": seed,
        "quick": quick,
        "settings": {
            "gamma": GAMMA,
            "demos": n_demos,
            "rl_steps": rl_steps,
            "mc_episodes": mc_episodes,
            "max_iterations": iterations,
            "epsilon": EPSILON,
            "learner": "ppo",
            "ppo": {"n_envs": 8, "n_steps": 128, "batch_size": 256, "gamma": GAMMA},
        },
        "expert": _play(scripted, n_eval),
        "methods": {},
        "machine": platform.platform(),
        "torch_threads": torch.get_num_threads(),
    }
    for method in ("projection", "max-margin"):
        config = ApprenticeshipConfig(
            method=method,
            epsilon=EPSILON,
            max_iterations=iterations,
            rl_steps=rl_steps,
            mc_episodes=mc_episodes,
            discount=GAMMA,
        )

        def report(it: Iteration, method: str = method) -> None:
            print(
                f"  {method} i={it.index} t={it.margin:.3f} ||mu_i - mu_E||={it.distance:.3f} "
                f"gain={it.gain:.3f} ({it.train_s:.0f} s)",
                flush=True,
            )

        result = apprenticeship(
            ENV, demos, config, learner=PPO_CONFIG, seed=seed, callback=report, progress=False
        )
        seconds = result.train_s
        out["methods"][method] = {
            "rl_steps_run": len(result.policies) - 1,
            "converged": result.converged,
            "margins": result.margins.tolist(),
            "final_margin": float(result.margins[-1]),
            "mixture_distance": result.mixture_distance,
            "distances": result.distances.tolist(),
            "gains": result.gains.tolist(),
            "weights": result.weights.tolist(),
            "features": result.features.tolist(),
            "mixture_weights": result.mixture_weights.tolist(),
            "best_index": result.best_index,
            "reward_weights": (
                result.reward.weights.tolist() if isinstance(result.reward, LinearReward) else None
            ),
            "seconds": seconds,
            "best": _play(result.best_policy, n_eval),
            "mixture": _play(result.mixture, n_eval),
            "random_pi0": _play(result.policies[0], n_eval),
        }
    out["expert_features"] = result.expert_features.tolist()
    return out


def print_table(out: dict[str, Any]) -> None:
    console = Console(width=150)
    table = Table(title=f"apprenticeship learning on {out['env']} (true reward, fixed start)")
    for col in ("method", "RL steps", "final t", "||mu_E - mu_mix||", "seconds"):
        table.add_column(col, justify="right")
    for col in ("policy", "return", "length", "survival", "jittered survival"):
        table.add_column(col, justify="right")

    def row(lead: list[str], name: str, r: dict[str, Any]) -> None:
        f, j = r["fixed"], r["jittered"]
        table.add_row(
            *lead,
            name,
            f"{f['return']:.1f}",
            f"{f['length']:.0f}",
            f"{f['survival']:.2f}",
            f"{j['survival']:.2f}",
        )

    row(["expert", "", "", "", ""], "scripted:sensor-car", out["expert"])
    for method, m in out["methods"].items():
        lead = [
            method,
            str(m["rl_steps_run"]),
            f"{m['final_margin']:.2f}",
            f"{m['mixture_distance']:.2f}",
            f"{m['seconds']:.0f}",
        ]
        row(lead, f"best (pi_{m['best_index']})", m["best"])
        row([""] * 5, "mixture", m["mixture"])
        row([""] * 5, "pi_0 (random)", m["random_pi0"])
    console.print(table)
    for method, m in out["methods"].items():
        console.print(f"{method} margins t_i: " + ", ".join(f"{t:.2f}" for t in m["margins"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="a smoke run of a minute")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).parent / "results" / "irl_apprenticeship.json",
    )
    args = parser.parse_args()
    start = time.perf_counter()
    out = run(args.seed, args.quick)
    out["total_seconds"] = time.perf_counter() - start
    print_table(out)
    print(f"total {out['total_seconds']:.0f} s")
    if not args.quick:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
