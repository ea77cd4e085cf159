"""IRL runs for ``apprentice train``: each algorithm called on an env id and a dataset.

:func:`fit` returns the policy and reward to save and the figures for ``train.json``, and
writes the run's plots into the run folder: ``reward.png`` (grid worlds: true reward, learned
reward, value map with the policy's arrows) and ``curve.png`` (EVD, margin, fitness or feature
gap per iteration). GCL, which needs an RL learner and env steps, runs with GAIL and AIRL in
:mod:`apprentice.il.train`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from apprentice.errors import UserError

TABULAR = ("maxent", "deep-maxent", "neat-irl")
"""IRL algorithms that need an env with known dynamics (a TabularMDP); apprenticeship
learning is exact with one and samples without."""
IRL = (*TABULAR, "apprenticeship", "feature-maxent")
"""The IRL algorithms :func:`fit` runs."""
PLOTS = ("reward.png", "curve.png")
"""What :func:`fit` may write into the run folder besides the policy and reward."""


def expert_agreement(mdp: Any, policy: Any) -> float:
    """Share of states where ``policy``'s action is one of the true reward's optimal actions."""
    from apprentice.rl.planning import optimal_actions, value_iteration

    _, Q = value_iteration(mdp.transitions, mdp.reward, mdp.discount)
    best = optimal_actions(Q)
    chosen = policy.act(np.arange(mdp.n_states), deterministic=True)
    return float(best[np.arange(mdp.n_states), chosen].mean())


@dataclass(frozen=True)
class IRLRun:
    """What :func:`fit` returns."""

    policy: Any
    reward: Any
    record: dict[str, Any]
    """Figures for ``train.json``."""


def fit(
    algo: str,
    config: Any,
    env_id: str,
    dataset: Any,
    *,
    seed: int,
    folder: Path,
    progress: bool,
) -> IRLRun:
    """Run ``algo`` on ``dataset`` in ``env_id``; write the plots into ``folder``."""
    from apprentice.envs import make
    from apprentice.envs.tabular import tabular_mdp
    from apprentice.eval.plots import curve, grid_maps

    env = make(env_id)
    mdp: Any
    try:
        mdp = tabular_mdp(env) if algo in TABULAR else getattr(env.unwrapped, "mdp", None)
    finally:
        env.close()
    record: dict[str, Any] = {}
    policy: Any
    reward: Any
    table: np.ndarray | None
    if algo in ("maxent", "deep-maxent"):
        from apprentice.irl.maxent import expected_value_difference, maxent_irl, optimal_value

        result = maxent_irl(mdp, dataset, config, seed=seed, progress=progress)
        policy, reward = result.policy, result.reward
        record["iterations"] = len(result.history)
        record["irl_s"] = result.train_s
        if mdp.reward is not None:
            record["expert_agreement"] = expert_agreement(mdp, policy)
            evd = expected_value_difference(mdp, reward.table)
            record["evd"] = evd
            record["optimal_value"] = optimal_value(mdp)
            rows = [(i, h["evd"]) for i, h in enumerate(result.history) if "evd" in h]
            record["evd_history"] = [{"iteration": i, "evd": e} for i, e in rows]
            curve(
                [e for _, e in rows],
                folder / "curve.png",
                ylabel="expected value difference",
                steps=[i for i, _ in rows],
                title=f"{algo} on {env_id}",
            )
        table = reward.table
    elif algo == "neat-irl":
        from apprentice.irl.neat_irl import neat_irl

        found = neat_irl(mdp, dataset, config, seed=seed, progress=progress)
        policy, reward = found.policy, found.reward
        record.update(
            {
                "iterations": int(found.generations),
                "fitness": float(found.fitness),
                "agreement": float(found.agreement),
                "best_fitness": [float(f) for f in found.best_fitness],
                "nodes": int(found.nodes),
                "connections": int(found.connections),
                "irl_s": float(found.wall_time),
            }
        )
        if mdp.reward is not None:
            record["expert_agreement"] = expert_agreement(mdp, policy)
        curve(
            record["best_fitness"],
            folder / "curve.png",
            ylabel="best fitness",
            xlabel="generation",
            title=f"NEAT-IRL on {env_id}",
        )
        table = reward.table
    elif algo == "apprenticeship":
        from apprentice.irl.apprenticeship import apprenticeship

        res = apprenticeship(env_id, dataset, config, seed=seed, progress=progress)
        # the stationary policy has the mixture's feature expectations exactly (tabular
        # worlds); elsewhere the mixture picks a policy per episode, which no saved policy
        # does, so the policy saved is the single one closest to the expert
        policy = res.stationary_policy if res.stationary_policy is not None else res.best_policy
        reward = res.reward
        record.update(
            {
                "iterations": len(res.margins) - 1,
                "converged": bool(res.converged),
                "margins": [float(t) for t in res.margins],
                "mixture_weights": [float(x) for x in res.mixture_weights],
                "mixture_distance": float(res.mixture_distance),
                "best_index": int(res.best_index),
                "best_distance": float(res.distances[res.best_index]),
                "saved_policy": "stationary mixture"
                if res.stationary_policy is not None
                else "best",
                "irl_s": float(res.seconds),
            }
        )
        curve(
            record["margins"],
            folder / "curve.png",
            ylabel="margin t(i)",
            title=f"apprenticeship ({config.method}) on {env_id}",
        )
        table = getattr(reward, "table", None)
    elif algo == "feature-maxent":
        from apprentice.irl.feature_maxent import feature_maxent

        fm = feature_maxent(env_id, dataset, config, seed=seed, progress=progress)
        policy, reward = fm.policy, fm.reward
        names = reward.names or tuple(str(i) for i in range(len(fm.weights)))
        record.update(
            {
                "iterations": len(fm.gaps),
                "weights": dict(zip(names, fm.weights.tolist(), strict=True)),
                "expert_features": dict(zip(names, fm.expert_features.tolist(), strict=True)),
                "learner_features": dict(zip(names, fm.features[-1].tolist(), strict=True)),
                "gaps": fm.gaps.tolist(),
                "env_returns": fm.env_returns.tolist(),
                "env_steps": fm.env_steps,
                "irl_s": fm.seconds,
            }
        )
        curve(
            record["gaps"],
            folder / "curve.png",
            ylabel="feature gap ||mu_E - mu_i||",
            title=f"feature MaxEnt IRL on {env_id}",
        )
        table = None
    else:
        raise UserError(f"unknown IRL algorithm {algo!r}; choose one of {', '.join(IRL)}")
    if mdp is not None and mdp.grid_shape is not None and table is not None:
        grid_maps(mdp, np.asarray(table), folder / "reward.png", title=f"{algo} on {env_id}")
    return IRLRun(policy=policy, reward=reward, record=record)
