"""Feature-based maximum-entropy IRL, sampled: a linear reward over features the simulator reports.

MaxEnt IRL (Ziebart et al. 2008) models the demonstrations as ``p(tau) ∝ exp(w . mu(tau))``, with
``mu(tau) = sum_t gamma^t phi(s_t+1)`` the discounted features of an episode, and fits ``w`` by
maximum likelihood with a Gaussian prior of precision ``l2``. The log-likelihood is concave in
``w`` and its gradient is the gap in feature expectations (:func:`maxent_gradient`)::

    grad = mu_E - E_{p_w}[mu] - l2 w

``E_{p_w}[mu]`` is the feature expectation of the soft-optimal policy for ``w``. Without known
dynamics it is estimated by rollouts of a policy trained on ``w . phi``, as in sample-based MaxEnt
IRL and guided cost learning (Finn et al. 2016): one RL learner (PPO by default) keeps training
as ``w`` moves, so each iteration starts from the last one's policy (the "guided" part). Each
iteration

1. sets the env's reward to ``w_i . phi`` (every copy's :class:`~apprentice.rewards.features.
   FeatureReward`, through ``VectorEnv.call``) and trains the learner ``rl_steps`` env steps;
2. estimates ``mu_i`` from ``mc_episodes`` rollouts of its policy, sampling its actions as the
   MaxEnt model does (:func:`~apprentice.rewards.features.feature_counts`);
3. takes an Adam ascent step on ``w`` along ``mu_E - mu_i - l2 w``.

``mu_E`` comes from demonstrations recorded in the same wrapped env with their infos. The features
are interpretable (on highway-env, :func:`~apprentice.envs.highway.driving_features`: speed, lane,
headway, crashed, on the merge lane), so ``w`` says what the demonstrator trades off: a negative
``crashed`` weight, a preferred speed. PPO's policy is not the exact soft-optimal one (its entropy
bonus is small), so ``mu_i`` is an estimate; the gap ``||mu_E - mu_i||`` per iteration
(:attr:`FeatureMaxEntResult.gaps`) shows how close it came.

The result is the last learner policy and the weights ``w`` it was trained on, as a
:class:`~apprentice.rewards.features.LinearFeatureReward` that saves, loads and wraps an env to
pay ``w . phi`` (``apprentice expert train --reward`` trains any learner on it).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar, cast

import numpy as np
import torch

from apprentice import registry
from apprentice.data.dataset import Dataset
from apprentice.data.rollout import collect
from apprentice.data.types import Trajectory
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.il.bc import BCConfig, check_bc, warm_start
from apprentice.nn.policy import Policy
from apprentice.progress import Progress
from apprentice.registry import Curve, Example, Kind, Task, Trained, register
from apprentice.rewards.features import (
    FEATURES_KEY,
    EnvFeatures,
    FeatureReward,
    LinearFeatureReward,
    env_features,
    feature_counts,
    features_spec,
)
from apprentice.rl.learner import Learner

VECTORIZATION = ("sync", "async")


@dataclasses.dataclass(frozen=True, kw_only=True)
class FeatureMaxEntConfig:
    """Settings of :func:`feature_maxent`; the RL learner's own settings are its config."""

    algo: ClassVar[str] = "feature-maxent"
    kind: ClassVar[Kind] = "reward"

    features: str = "driving"
    """``phi``: a name of :data:`~apprentice.rewards.features.ENV_FEATURES` (``driving``:
    highway-env's speed, lane, headway, crashed, on the merge lane) or ``module:function``."""

    iterations: int = 10
    """Reward updates, each after ``rl_steps`` of RL on the current reward."""

    rl_steps: int = 2048
    """Env steps (all copies together) the learner trains on each iteration's reward."""

    mc_episodes: int = 16
    """Rollouts of the learner's policy estimating its feature expectations each iteration."""

    learning_rate: float = 0.2
    """Adam step size on ``w``: about how far each weight moves per iteration."""

    l2: float = 0.01
    """Precision of the Gaussian prior on ``w`` (pulls unused weights back to 0)."""

    learner: str = "ppo"
    """The RL learner built when none is given (its defaults)."""

    bc: BCConfig | None = None
    """Clone the demonstrations into the learner's policy before the first iteration."""

    n_envs: int = 8
    """Env copies the learner steps (its own ``n_envs`` is not used) and the rollouts use."""

    vectorization: str = "sync"
    """How the env copies run: ``sync`` (one process) or ``async`` (one process each)."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        for field in ("iterations", "rl_steps", "mc_episodes", "n_envs"):
            value = getattr(self, field)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise UserError(f"{name}.{field} must be a positive integer, got {value!r}")
        if not (isinstance(self.learning_rate, int | float) and self.learning_rate > 0):
            raise UserError(f"{name}.learning_rate must be positive, got {self.learning_rate!r}")
        if not (isinstance(self.l2, int | float) and self.l2 >= 0):
            raise UserError(f"{name}.l2 must be non-negative, got {self.l2!r}")
        if self.learner not in registry.names("learner"):
            raise UserError(
                f"{name}.learner: {self.learner!r} is not one of "
                f"{', '.join(registry.names('learner'))}"
            )
        if self.vectorization not in VECTORIZATION:
            raise UserError(
                f"{name}.vectorization must be sync or async, got {self.vectorization!r}"
            )


def maxent_gradient(
    expert: np.ndarray, learner: np.ndarray, weights: np.ndarray, l2: float
) -> np.ndarray:
    """``mu_E - mu_w - l2 w``: the gradient of the MaxEnt log-likelihood, with its prior, in ``w``.

    Args:
        expert: ``mu_E``, shape (k,).
        learner: ``mu_w``, the feature expectations under the model for ``w``, shape (k,).
        weights: ``w``, shape (k,).
        l2: the prior's precision.
    """
    out: np.ndarray = (
        np.asarray(expert, float) - np.asarray(learner, float) - l2 * np.asarray(weights, float)
    )
    return out


@dataclasses.dataclass(frozen=True)
class FeatureMaxEntResult:
    """What :func:`feature_maxent` returns. Row ``i`` of the histories is iteration ``i``."""

    policy: Policy
    """The learner's policy after the last iteration, trained on :attr:`weights`."""
    reward: LinearFeatureReward
    """The recovered reward ``w . phi`` with ``w`` = :attr:`weights`."""
    weights: np.ndarray
    """``w`` the last iteration trained on, shape (k,)."""
    expert_features: np.ndarray
    """``mu_E``, shape (k,)."""
    weight_history: np.ndarray
    """``w_i`` each iteration trained on, shape (iterations, k)."""
    features: np.ndarray
    """``mu_i`` of the policy after iteration ``i``, shape (iterations, k)."""
    env_returns: np.ndarray
    """Mean undiscounted env return of the ``mu_i`` rollouts, shape (iterations,)."""
    env_steps: int
    """Env steps of the learner's training (the rollouts estimating ``mu_i`` not included)."""
    train_s: float
    """Wall time of the run."""
    learner: Any = None
    """The RL learner's config (its ``algo`` names it)."""

    @property
    def gaps(self) -> np.ndarray:
        """``||mu_E - mu_i||_2`` per iteration, shape (iterations,)."""
        out: np.ndarray = np.linalg.norm(self.features - self.expert_features, axis=1)
        return out


IterationCallback = Callable[[int, np.ndarray, np.ndarray], bool | None]
"""Called after each iteration with ``i``, ``w_i`` and ``mu_i``; returning False stops the run."""


def feature_maxent(
    env_id: str,
    demos: Dataset | Sequence[Trajectory],
    config: FeatureMaxEntConfig | None = None,
    *,
    features: EnvFeatures | None = None,
    learner: Learner | Any = None,
    env_kwargs: Mapping[str, Any] | None = None,
    seed: int = 0,
    callback: IterationCallback | None = None,
    progress: bool = True,
) -> FeatureMaxEntResult:
    """Run feature-based MaxEnt IRL (see the module docs).

    Args:
        env_id: the env; ``config.n_envs`` copies are made, each wrapped in
            :class:`~apprentice.rewards.features.FeatureReward` with ``phi``.
        demos: the demonstrations, recorded in such a wrapped env with their infos (a
            :class:`~apprentice.data.Dataset` or trajectories; ``apprentice demos collect
            --features driving``).
        config: the algorithm's settings.
        features: ``phi``, read from the env, in place of the one ``config.features`` names (a
            module-level function, so that ``async`` copies can be sent it and the reward saved).
        learner: the RL learner, untrained (a :class:`~apprentice.rl.learner.Learner`) or its
            config (``PPOConfig(...)``); None: ``config.learner`` with its defaults.
        env_kwargs: keyword arguments of every env copy (``--env-set``).
        seed: seeds a built learner, the BC warm start and the rollouts: the same seed, the
            same result.
        callback: called after each iteration (see :data:`IterationCallback`).
        progress: show a progress bar over the iterations on a terminal.
    """
    cfg = config or FeatureMaxEntConfig()
    start = time.perf_counter()
    if cfg.bc is not None and not isinstance(demos, Dataset):
        raise UserError("feature_maxent: a BC warm start needs the demos as a Dataset")
    phi = env_features(cfg.features) if features is None else features
    rl = _learner(learner, cfg, seed)
    gamma = rl.config.gamma
    mu_e = feature_counts(demos, gamma)
    wrap = functools.partial(FeatureReward, features=phi, weights=np.zeros(len(mu_e)))
    venv = make_vec(
        env_id,
        cfg.n_envs,
        vectorization_mode=cfg.vectorization,
        wrappers=[wrap],
        **dict(env_kwargs or {}),
    )
    rng = np.random.default_rng(seed)
    w = torch.zeros(len(mu_e), dtype=torch.float64, requires_grad=True)
    optimizer = torch.optim.Adam([w], lr=cfg.learning_rate)
    weights: list[np.ndarray] = []
    mus: list[np.ndarray] = []
    returns: list[float] = []
    try:
        rl.setup(venv)
        if cfg.bc is not None:
            assert isinstance(demos, Dataset)  # checked above
            warm_start(rl.policy, demos, cfg.bc, seed=seed, who="feature_maxent")
        with Progress(
            cfg.iterations, "feature MaxEnt IRL", unit="iterations", disable=not progress
        ) as bar:
            for i in range(cfg.iterations):
                current = w.detach().numpy().copy()
                cast(Any, venv).call("set_reward_weights", current)  # Sync or Async: both call
                rl.learn(venv, cfg.rl_steps, progress=False)
                episodes = collect(
                    rl.policy,
                    venv,
                    n_episodes=cfg.mc_episodes,
                    seed=int(rng.integers(2**31)),
                    record_infos=True,
                )
                mu = feature_counts(episodes, gamma)
                weights.append(current)
                mus.append(mu)
                returns.append(
                    float(
                        np.mean(
                            [sum(info["env_reward"] for info in t.infos or ()) for t in episodes]
                        )
                    )
                )
                optimizer.zero_grad()
                w.grad = -torch.from_numpy(maxent_gradient(mu_e, mu, current, cfg.l2))
                optimizer.step()
                bar.advance()
                if callback is not None and callback(i, current, mu) is False:
                    break
        spaces = venv.single_observation_space, venv.single_action_space
    finally:
        venv.close()
    return FeatureMaxEntResult(
        policy=rl.policy,
        reward=LinearFeatureReward(
            weights[-1],
            features_spec(phi),
            *spaces,
            names=_names(phi),
            source=FeatureMaxEntConfig.algo,
        ),
        weights=weights[-1],
        expert_features=mu_e,
        weight_history=np.stack(weights),
        features=np.stack(mus),
        env_returns=np.asarray(returns),
        env_steps=rl.env_steps,
        train_s=time.perf_counter() - start,
        learner=rl.config,
    )


def _names(phi: EnvFeatures) -> tuple[str, ...]:
    """The features' names: highway-env's for its driving features, else none."""
    if features_spec(phi) == "driving":
        from apprentice.envs.highway import FEATURE_NAMES

        return FEATURE_NAMES
    return ()


def _learner(learner: Any, cfg: FeatureMaxEntConfig, seed: int) -> Learner:
    """The RL learner: as given, built from a config, or ``cfg.learner``'s defaults."""
    if isinstance(learner, Learner):
        if learner.env_steps:
            raise UserError("feature_maxent: pass an untrained learner (or its config)")
        return learner
    if learner is None:
        return registry.learner(cfg.learner)(seed=seed)
    matches = [
        registry.learner(a.name)
        for a in registry.algorithms("learner")
        if type(learner) is a.config
    ]
    if not matches:
        raise UserError(
            "feature_maxent: learner must be a Learner or a learner config (PPOConfig, ...), "
            f"got {type(learner).__name__}"
        )
    return matches[0](learner, seed=seed)


__all__ = [
    "FEATURES_KEY",
    "FeatureMaxEntConfig",
    "FeatureMaxEntResult",
    "IterationCallback",
    "feature_maxent",
    "maxent_gradient",
]


def check(
    config: FeatureMaxEntConfig, env_id: str, demos: Dataset, env_kwargs: Mapping[str, Any]
) -> None:
    """The run contract's ``check``: the demonstrations carry features; a BC warm start fits.

    Record the features with ``apprentice demos collect --features``.
    """
    feature_counts(demos, 1.0)
    if config.bc is not None:
        check_bc(config.bc, demos.metadata)


def rl_learner(
    config: FeatureMaxEntConfig,
    seed: int,
    observation_space: Any = None,
    action_space: Any = None,
) -> Learner:
    """The learner in the loop: ``config.learner`` with its defaults.

    Its registration's ``learner``: ``apprentice train`` builds it and sets its fields from
    ``--set learner.FIELD=VALUE`` (its ``n_envs`` is not used: ``config.n_envs`` is).
    """
    return registry.learner(config.learner)(seed=seed)


def train(config: FeatureMaxEntConfig, task: Task) -> Trained:
    """The run contract's ``make``: feature MaxEnt IRL in the task's env, with its settings."""
    fm = feature_maxent(
        task.env_id,
        task.demonstrations(),
        config,
        learner=task.learner,
        env_kwargs=task.env_kwargs,
        seed=task.seed,
        progress=task.progress,
    )
    names = fm.reward.names or tuple(str(i) for i in range(len(fm.weights)))
    figures = {
        "iterations": len(fm.gaps),
        "weights": dict(zip(names, fm.weights.tolist(), strict=True)),
        "expert_features": dict(zip(names, fm.expert_features.tolist(), strict=True)),
        "learner_features": dict(zip(names, fm.features[-1].tolist(), strict=True)),
        "gaps": fm.gaps.tolist(),
        "env_returns": fm.env_returns.tolist(),
        "learner": {"algo": fm.learner.algo, **dataclasses.asdict(fm.learner)},
    }
    return Trained(
        policy=fm.policy,
        reward=fm.reward,
        env_steps=fm.env_steps,
        figures=figures,
        headline=f"{len(fm.gaps)} iterations, {fm.env_steps} env steps",
        curve=Curve(values=figures["gaps"], ylabel="feature gap ||mu_E - mu_i||"),
    )


register(
    FeatureMaxEntConfig,
    make=train,
    summary="Feature-based MaxEnt IRL with an RL learner (PPO) in the loop: a reward linear in "
    "features the simulator reports (--set features=driving: highway-env's speed, lane, "
    "headway, crashed); record the demonstrations with `demos collect --features driving`; "
    "--set learner.FIELD=V sets the RL learner in the loop. "
    "The reward lands in OUT/reward, ready for `apprentice expert train ENV --reward OUT/reward`.",
    check=check,
    learner=rl_learner,
    example=Example(
        env="merge-v0",
        expert="scripted:idm-mobil",
        demos=1,
        steps=None,
        settings=("iterations=1", "rl_steps=32", "mc_episodes=1", "n_envs=1"),
        features="driving",
    ),
)
