"""Evaluation: returns, lengths, success rates and expert-normalized scores."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorEnv

from apprentice.data.rollout import SupportsAct, collect
from apprentice.data.types import Trajectory
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.eval.metrics import Measured, register_metric
from apprentice.nn.policy import RandomPolicy

SUCCESS_KEYS = ("is_success", "success", "win", "won")
"""Keys of an episode's last ``info`` read as success (the first one present is used)."""


@dataclass(frozen=True)
class References:
    """Reference returns for normalization: a random policy's and the expert's."""

    random: float
    expert: float


def normalized_score(ret: float, references: References) -> float:
    """Expert-normalized score ``(R - R_random) / (R_expert - R_random)``: 0 random, 1 expert."""
    gap = references.expert - references.random
    if gap == 0:
        raise UserError(
            f"normalized score: the expert's return equals the random policy's ({references.expert}); "
            "the score is undefined"
        )
    return (ret - references.random) / gap


@dataclass(frozen=True)
class EvalResult:
    """What :func:`evaluate` measured over ``n_episodes`` episodes."""

    n_episodes: int
    mean_return: float
    std_return: float
    median_return: float
    min_return: float
    max_return: float
    mean_length: float
    success_rate: float | None
    """Fraction of episodes whose last ``info`` reported success; None if the env reports none."""
    terminated_rate: float
    """Fraction of episodes that ended by termination (a crash, a goal reached), not by a time
    limit or the end of the collection."""
    normalized: float | None
    """Expert-normalized mean return, when references were given."""
    returns: tuple[float, ...]
    lengths: tuple[int, ...]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict."""
        return asdict(self)


def _success(traj: Trajectory) -> bool | None:
    if not traj.infos:
        return None
    last = traj.infos[-1]
    for key in SUCCESS_KEYS:
        if key in last:
            return bool(np.asarray(last[key]).any())
    return None


def summarize(
    trajectories: Sequence[Trajectory], references: References | None = None
) -> EvalResult:
    """Statistics of finished episodes (their rewards must be recorded)."""
    if not trajectories:
        raise UserError("evaluate: no episodes to summarize")
    returns = np.array([t.ret for t in trajectories])
    lengths = np.array([len(t) for t in trajectories])
    flags = [_success(t) for t in trajectories]
    success = None
    if any(f is not None for f in flags):
        success = float(np.mean([bool(f) for f in flags]))
    mean = float(returns.mean())
    return EvalResult(
        n_episodes=len(trajectories),
        mean_return=mean,
        std_return=float(returns.std()),
        median_return=float(np.median(returns)),
        min_return=float(returns.min()),
        max_return=float(returns.max()),
        mean_length=float(lengths.mean()),
        success_rate=success,
        terminated_rate=float(np.mean([t.terminated for t in trajectories])),
        normalized=None if references is None else normalized_score(mean, references),
        returns=tuple(float(r) for r in returns),
        lengths=tuple(int(n) for n in lengths),
    )


def evaluate(
    policy: SupportsAct,
    env: gym.Env[Any, Any] | VectorEnv,
    n_episodes: int = 20,
    *,
    seed: int | None = 0,
    deterministic: bool = False,
    references: References | Mapping[str, float] | None = None,
    progress: bool = False,
) -> EvalResult:
    """Run ``n_episodes`` episodes and summarize them.

    Args:
        policy: the policy to evaluate.
        env: a vector env (faster) or a single env.
        n_episodes: number of episodes; with an ``N``-copy vector env each copy runs its share.
        seed: seeds the env resets and the policy.
        deterministic: act with the most likely action instead of sampling.
        references: random and expert returns (``References`` or ``{"random": .., "expert": ..}``)
            for the normalized score.
        progress: show a progress bar.
    """
    if isinstance(references, Mapping):
        if set(references) != {"random", "expert"}:
            raise UserError(
                f"evaluate: references must have keys 'random' and 'expert', got {sorted(references)}"
            )
        references = References(
            random=float(references["random"]), expert=float(references["expert"])
        )
    trajectories = collect(
        policy,
        env,
        n_episodes=n_episodes,
        seed=seed,
        deterministic=deterministic,
        record_infos=True,
        progress=progress,
    )
    return summarize(trajectories, references)


def recorded(
    policy: SupportsAct,
    env_id: str,
    episodes: int,
    *,
    recorder: Callable[[gym.Env[Any, Any]], gym.Env[Any, Any]],
    key: str,
    n_envs: int = 4,
    seed: int = 0,
    deterministic: bool = True,
    progress: bool = False,
    **env_kwargs: Any,
) -> list[Any]:
    """``info[key]`` of the last step of each of ``episodes`` episodes of ``policy``.

    Every copy of ``env_id`` (``n_envs``, at most ``episodes``, in a
    :class:`~gymnasium.vector.SyncVectorEnv`, so that a simulator expert can drive them) is
    wrapped in ``recorder``, which puts the episode's record there; ``env_kwargs`` go to
    ``gymnasium.make``. Episodes are seeded as :func:`apprentice.data.collect` seeds them.
    """
    if episodes < 1:
        raise UserError(f"evaluate: episodes must be at least 1, got {episodes}")
    venv = make_vec(
        env_id,
        min(n_envs, episodes),
        vectorization_mode="sync",
        wrappers=[recorder],
        **env_kwargs,
    )
    try:
        trajs = collect(
            policy,
            venv,
            n_episodes=episodes,
            seed=seed,
            deterministic=deterministic,
            record_infos=True,
            progress=progress,
        )
    finally:
        venv.close()
    return [(traj.infos or ({},))[-1][key] for traj in trajs]


def measure_references(
    env: gym.Env[Any, Any] | VectorEnv,
    expert: SupportsAct,
    n_episodes: int = 20,
    *,
    seed: int | None = 0,
    deterministic: bool = False,
) -> References:
    """Mean returns of a uniformly random policy and of ``expert`` in ``env``.

    ``deterministic``: the expert takes its most likely actions (the random policy samples).
    """
    if isinstance(env, VectorEnv):
        obs_space, act_space = env.single_observation_space, env.single_action_space
    else:
        obs_space, act_space = env.observation_space, env.action_space
    random = evaluate(RandomPolicy(obs_space, act_space, seed=seed), env, n_episodes, seed=seed)
    expert_result = evaluate(expert, env, n_episodes, seed=seed, deterministic=deterministic)
    return References(random=random.mean_return, expert=expert_result.mean_return)


def _returns(
    policy: SupportsAct,
    env_id: str,
    episodes: int,
    *,
    n_envs: int,
    seed: int,
    deterministic: bool,
    progress: bool = False,
    **env_kwargs: Any,
) -> Measured:
    """The ``returns`` metric: :func:`evaluate` in ``n_envs`` copies of ``env_id``."""
    venv = make_vec(env_id, n_envs, **env_kwargs)
    try:
        result = evaluate(
            policy, venv, episodes, seed=seed, deterministic=deterministic, progress=progress
        )
    finally:
        venv.close()
    figures = {
        "return": result.mean_return,
        "std_return": result.std_return,
        "median_return": result.median_return,
        "mean_length": result.mean_length,
        "terminated_rate": result.terminated_rate,
    }
    if result.success_rate is not None:
        figures["success_rate"] = result.success_rate
    rows: list[dict[str, Any]] = [
        {"metric": "episodes", "value": result.n_episodes},
        {"metric": "mean_return", "value": result.mean_return},
        {"metric": "std_return", "value": result.std_return},
        {"metric": "median_return", "value": result.median_return},
        {"metric": "mean_length", "value": result.mean_length},
        {"metric": "terminated_rate", "value": result.terminated_rate},
        {"metric": "success_rate", "value": result.success_rate},
    ]
    return Measured(figures=figures, rows=rows, data=result.to_dict(), episodes=[result])


register_metric(
    "returns",
    summary="returns, lengths, termination and success rates, expert-normalized score",
    headline="return",
    measure=_returns,
    most_envs=25,
)
