"""NEAT-IRL on the self-driving IRL survey's grid worlds: one goal and two, 4 demonstrations each.

Protocol (the self-driving IRL survey, after Budhraja & Oates 2016): a 5 x 5 ``apprentice/GridWorld-v0`` with 5
actions (stay included), no slip, discount 0.9, goal reward 1. The expert is ``optimal_policy``
of the true reward (ties: the first best action). For each seed, 4 demonstrations of ``length``
steps are recorded from uniformly random start cells (``collect(..., seed=seed)``, most likely
actions); ``neat_irl`` runs with ``NEATIRLConfig()`` defaults (the task's ``features`` aside) and
the same seed. Its greedy policy is scored on every state, tie-aware: a state counts when the
learned action is among the expert's optimal actions (``optimal_actions`` of the true ``Q``).

Tasks: the one-goal grid (goal at row 1, column 3: an inner cell, so ``V`` must peak there) and
the two-goal grid (goals in the top-right and bottom-left corners, two of the self-driving IRL survey's three), each
with ``goal-distance`` features (the distances to the goal cells) and ``coords`` (row and
column), and on the two-goal grid demonstrations of length 2 and 4 and an ablation without the
margin and tie terms of the fitness. ``goals demonstrated`` counts the goals the 4
demonstrations head to (the goal the expert reaches from each start): from demonstrations that
all head to one goal, no learner can tell where the other is.

No peer library implements NEAT-IRL (imitation, irl-imitation, AIRL and the like have none), so
there is no peer row; the reference is the expert's own optimal actions, which score 1.

    python benchmarks/irl_neat.py [--seeds 0,1,2,3,4] [--quick]

Prints a table (mean and per-seed agreement, generations, seconds per run) and writes
benchmarks/results/irl_neat.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import neat
import numpy as np
from rich.console import Console
from rich.table import Table

from apprentice.data import Dataset, collect
from apprentice.envs.tabular import GridWorldConfig, GridWorldEnv
from apprentice.irl.neat_irl import NEATIRLConfig, neat_irl
from apprentice.rl.planning import optimal_actions, optimal_policy, value_iteration

ONE_GOAL = ((1, 3),)
TWO_GOALS = ((0, 4), (4, 0))
N_DEMOS = 4

TASKS: dict[str, dict[str, Any]] = {
    "one-goal/goal-distance/len2": {"goals": ONE_GOAL, "features": "goal-distance", "length": 2},
    "one-goal/coords/len2": {"goals": ONE_GOAL, "features": "coords", "length": 2},
    "two-goal/goal-distance/len2": {"goals": TWO_GOALS, "features": "goal-distance", "length": 2},
    "two-goal/goal-distance/len2/no-bonus": {
        "goals": TWO_GOALS,
        "features": "goal-distance",
        "length": 2,
        "config": {"margin_weight": 0.0, "tie_weight": 0.0},
    },
    "two-goal/goal-distance/len4": {"goals": TWO_GOALS, "features": "goal-distance", "length": 4},
    "two-goal/coords/len2": {"goals": TWO_GOALS, "features": "coords", "length": 2},
    "two-goal/coords/len4": {"goals": TWO_GOALS, "features": "coords", "length": 4},
}


def grid(goals: tuple[tuple[int, int], ...], features: str, length: int) -> GridWorldConfig:
    """The task's grid world, its episodes ``length`` steps long."""
    return GridWorldConfig(size=5, actions=5, goals=goals, features=features, horizon=length)


def demonstrations(config: GridWorldConfig, seed: int) -> tuple[GridWorldEnv, Dataset]:
    """The env and ``N_DEMOS`` episodes of the expert (its optimal policy, most likely actions)."""
    env = GridWorldEnv(config)
    expert = optimal_policy(env.mdp)
    episodes = collect(expert, env, n_episodes=N_DEMOS, seed=seed, deterministic=True)
    return env, Dataset.from_trajectories(episodes, env=env, expert="optimal")


def state_agreement(env: GridWorldEnv, table: np.ndarray) -> float:
    """Fraction of states whose learned action is among the expert's optimal actions."""
    mdp = env.mdp
    assert mdp.reward is not None
    _, Q = value_iteration(mdp.transitions, mdp.reward, mdp.discount)
    chosen = table.argmax(axis=1)
    return float(optimal_actions(Q)[np.arange(mdp.n_states), chosen].mean())


def goals_demonstrated(env: GridWorldEnv, demos: Dataset) -> int:
    """How many goals the demonstrations head to (where the expert ends from each start)."""
    mdp, n = env.mdp, env.config.size
    goal_states = {r * n + c for r, c in env.config.goal_cells()}
    expert = optimal_policy(mdp).table.argmax(axis=1)
    reached = set()
    for traj in demos:
        s = int(traj.obs[0])
        for _ in range(2 * n):
            if s in goal_states:
                break
            s = int(mdp.transitions[s, expert[s]].argmax())
        reached.add(s)
    return len(reached & goal_states)


def run(seeds: tuple[int, ...] = (0, 1, 2, 3, 4), quick: bool = False) -> dict[str, Any]:
    """Run every task on every seed; ``quick``: tiny searches (a smoke run, not a measurement)."""
    tasks: dict[str, Any] = {}
    for name, task in TASKS.items():
        overrides = dict(task.get("config", {}))
        if quick:
            overrides.update(population_size=20, generations=5)
        config = NEATIRLConfig(**overrides)
        rows = []
        for seed in seeds:
            env, demos = demonstrations(grid(task["goals"], task["features"], task["length"]), seed)
            result = neat_irl(env, demos, config, seed=seed)
            rows.append(
                {
                    "seed": seed,
                    "agreement": state_agreement(env, result.policy.table),
                    "demo_agreement": result.agreement,
                    "goals_demonstrated": goals_demonstrated(env, demos),
                    "generations": result.generations,
                    "train_s": result.train_s,
                    "nodes": result.nodes,
                    "connections": result.connections,
                }
            )
        agreement = [r["agreement"] for r in rows]
        tasks[name] = {
            "goals": [list(g) for g in task["goals"]],
            "features": task["features"],
            "demo_length": task["length"],
            "config": overrides,
            "agreement_mean": float(np.mean(agreement)),
            "agreement": agreement,
            "generations_mean": float(np.mean([r["generations"] for r in rows])),
            "train_s_mean": float(np.mean([r["train_s"] for r in rows])),
            "runs": rows,
        }
    return {
        "protocol": (
            f"5x5 GridWorld, 5 actions, {N_DEMOS} demonstrations of the optimal policy from "
            "random starts; agreement over all states, tie-aware"
        ),
        "seeds": list(seeds),
        "quick": quick,
        "neat_python": neat.__version__,
        "machine": platform.platform(),
        "python": platform.python_version(),
        "tasks": tasks,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--quick", action="store_true", help="tiny searches: a smoke run")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/irl_neat.json"))
    args = parser.parse_args()
    seeds = tuple(int(s) for s in args.seeds.split(","))
    start = time.perf_counter()
    results = run(seeds, quick=args.quick)
    results["total_seconds"] = time.perf_counter() - start
    print_table(results, args.seeds)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out} ({results['total_seconds']:.0f} s)")


def print_table(results: dict[str, Any], seeds: str) -> None:
    table = Table(title=f"NEAT-IRL, agreement with the expert over all states (seeds {seeds})")
    for column in ("task", "mean", "per seed", "goals demonstrated", "generations", "s / run"):
        table.add_column(column, justify="left" if column == "task" else "right")
    for name, task in results["tasks"].items():
        table.add_row(
            name,
            f"{task['agreement_mean']:.3f}",
            " ".join(f"{a:.2f}" for a in task["agreement"]),
            " ".join(str(r["goals_demonstrated"]) for r in task["runs"]),
            f"{task['generations_mean']:.0f}",
            f"{task['train_s_mean']:.2f}",
        )
    Console(width=120).print(table)


if __name__ == "__main__":
    main()
