"""The density reward (imitation's density baseline): being where the expert was pays.

The demonstrations' kernel density (:mod:`apprentice.rewards.density`) over ``(s, a)``, ``(s,
s')`` or ``s`` is the reward, measured from a low quantile of the demonstrations' own, and any RL
learner trains on it (:mod:`apprentice.irl.on_reward`). Nothing is learned in a loop: the
reward is fixed before the learner starts, so it is as good as the demonstrations cover the
states the learner will visit.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from apprentice.config import check_fields
from apprentice.data.dataset import Dataset
from apprentice.errors import UserError
from apprentice.irl.on_reward import build_learner, default_steps, fit_on_task, train_on_reward
from apprentice.nn.policy import Policy
from apprentice.registry import Example, Kind, Task, Trained, register
from apprentice.rewards.density import DensityReward, encode
from apprentice.rewards.discriminator import INPUTS
from apprentice.rl.learner import Callback, Learner


@dataclass(frozen=True, kw_only=True)
class DensityConfig:
    """Density reward settings; the RL learner's own are its config (``learner.*``)."""

    algo: ClassVar[str] = "density"
    kind: ClassVar[Kind] = "reward"

    reads: str = "state-action"
    """What the density is of: state-action, transition (``(s, s')``) or state."""

    bandwidth: float = 0.5
    """The Gaussian kernel's width (in standard deviations, with ``standardise``)."""

    standardise: bool = True
    """Scale every input by the demonstrations' mean and standard deviation first."""

    quantile: float = 0.05
    """The demonstrations' own quantile of log-density that pays 0 (see the module docs)."""

    learner: str = "auto"
    """The RL learner trained on the reward; auto: SAC for bounded continuous actions, else PPO."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        check_fields(self, positive=("bandwidth",), unit=("quantile",))
        if not 0 < self.quantile < 1:
            raise UserError(f"{name}.quantile must be in (0, 1), got {self.quantile}")
        if self.reads not in INPUTS:
            raise UserError(f"{name}.reads: {self.reads!r} is not one of {', '.join(INPUTS)}")


def density_reward(demos: Dataset, config: DensityConfig | None = None) -> DensityReward:
    """The density reward of ``demos``' transitions."""
    config = config if config is not None else DensityConfig()
    meta = demos.metadata
    t = demos.transitions()
    points = encode(
        meta.observation_space, meta.action_space, config.reads, t.obs, t.actions, t.next_obs
    )
    return DensityReward(
        meta.observation_space,
        meta.action_space,
        points,
        reads=config.reads,
        bandwidth=config.bandwidth,
        standardise=config.standardise,
        quantile=config.quantile,
        source=config.algo,
    )


@dataclass(frozen=True)
class DensityResult:
    """What :func:`density` produces."""

    policy: Policy
    reward: DensityReward
    env_steps: int
    train_s: float


def density(
    env_id: str,
    demos: Dataset,
    total_steps: int,
    config: DensityConfig | None = None,
    *,
    learner: Learner | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    seed: int = 0,
    callback: Callback | None = None,
    log_dir: str | None = None,
    progress: bool = True,
) -> DensityResult:
    """The density reward of ``demos``, and a learner trained on it for ``total_steps``."""
    start = time.perf_counter()
    config = config if config is not None else DensityConfig()
    meta = demos.metadata
    reward = density_reward(demos, config)
    learner = learner or build_learner(config, seed, meta.observation_space, meta.action_space)
    policy = train_on_reward(
        reward,
        env_id,
        learner,
        total_steps,
        env_kwargs=env_kwargs,
        callback=callback,
        log_dir=log_dir,
        progress=progress,
    )
    return DensityResult(
        policy=policy,
        reward=reward,
        env_steps=learner.env_steps,
        train_s=time.perf_counter() - start,
    )


def _train(config: DensityConfig, task: Task) -> Trained:
    """The run contract's ``make(config, task)``."""
    result, learner = fit_on_task(density, config, task)
    return Trained(
        policy=result.policy,
        reward=result.reward,
        env_steps=result.env_steps,
        figures={
            "learner": {"algo": learner.algo, **dataclasses.asdict(learner.config)},
            "offset": result.reward.offset,
            "points": len(result.reward.points),
        },
        headline=f"{result.env_steps} env steps of {learner.algo.upper()} on their density",
    )


def _check(config: DensityConfig, env_id: str, demos: Any, env_kwargs: Mapping[str, Any]) -> None:
    """The demonstrations' spaces are ones the density reads (vectors and discrete actions)."""
    meta, first = demos.metadata, demos.trajectories[0]
    encode(
        meta.observation_space,
        meta.action_space,
        config.reads,
        first.obs[:1],
        first.actions[:1],
        first.obs[1:2],
    )


register(
    DensityConfig,
    make=_train,
    check=_check,
    summary="Density reward (imitation's density baseline): the demonstrations' Gaussian kernel "
    "density of (s, a) as the reward of an RL learner (PPO, or SAC for continuous actions); "
    "the reward lands in OUT/reward.",
    learner=build_learner,
    learner_steps=default_steps,
    example=Example(
        env="CartPole-v1",
        expert="scripted:cartpole",
        demos=2,
        steps=512,
        settings=(
            "learner.n_envs=4",
            "learner.n_steps=32",
            "learner.batch_size=64",
            "learner.n_epochs=2",
        ),
    ),
)
