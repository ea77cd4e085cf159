"""What the reward learners that train an RL learner on their reward share.

Preference comparisons, T-REX, D-REX and the density reward each learn a reward and then train
one RL learner on it: the one a task's safe default picks (SAC for bounded continuous actions,
PPO for every other) unless ``learner`` names another, for twice the env steps ``apprentice
expert train`` gives that learner on the task unless ``--steps`` says otherwise.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import gymnasium as gym

from apprentice import registry
from apprentice.config import check_fields
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.nn.networks import check_network_fields
from apprentice.nn.policy import Policy
from apprentice.registry import Task
from apprentice.rewards.discriminator import INPUTS
from apprentice.rl.common import RewardFn
from apprentice.rl.learner import Callback, Learner
from apprentice.rl.presets import resolve, safe_algo

R = TypeVar("R")


@dataclass(frozen=True, kw_only=True)
class RewardFitConfig:
    """What every reward fitted by the Bradley–Terry model shares (preferences, T-REX, D-REX).

    Its fragments, its ensemble of networks, their fit, and the RL learner trained on it.
    """

    fragment_length: int = 50
    """Steps per fragment."""

    ensemble: int = 3
    """Reward networks fitted side by side; the learner's reward is their mean."""

    epochs: int = 3
    """Passes over the pairs, each time the reward is fitted."""

    batch_size: int = 32
    """Pairs per Adam step of the reward."""

    learning_rate: float = 1e-3
    """Adam step size of the reward."""

    reads: str = "state-action"
    """What the reward reads: state-action, transition (``(s, s')``) or state."""

    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden widths of each reward network's MLP."""

    activation: str = "tanh"
    """Their activation."""

    learner: str = "auto"
    """The RL learner (``apprentice expert config --help`` lists them); auto: SAC for bounded
    continuous actions, PPO for every other (the safe defaults of ``apprentice expert``)."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        check_network_fields(self)
        check_fields(
            self,
            positive=("fragment_length", "ensemble", "epochs", "batch_size", "learning_rate"),
        )
        if self.reads not in INPUTS:
            raise UserError(f"{name}.reads: {self.reads!r} is not one of {', '.join(INPUTS)}")
        learners = registry.names("learner")
        if self.learner != "auto" and self.learner not in learners:
            raise UserError(
                f"{name}.learner: {self.learner!r} is not auto or one of {', '.join(learners)}"
            )


def build_learner(config: Any, seed: int, observation_space: Any, action_space: Any) -> Learner:
    """The learner ``config.learner`` names (auto: SAC for bounded boxes, else PPO), its defaults."""
    name = safe_algo(action_space) if config.learner == "auto" else config.learner
    cls = registry.learner(name)
    return cls(cls.config_class(), seed=seed)


def default_steps(env_id: str, learner: Learner) -> int:
    """Twice the env steps ``apprentice expert train`` gives this learner on ``env_id``.

    A reward still being learned, or learned from less than the task's own, needs longer.
    """
    try:
        horizon = gym.spec(env_id).max_episode_steps
    except gym.error.Error:
        horizon = None
    return 2 * resolve(env_id, learner.algo, "auto", action_space=None, horizon=horizon).steps


def train_on_reward(
    reward: RewardFn,
    env_id: str,
    learner: Learner,
    total_steps: int,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    callback: Callback | None = None,
    log_dir: str | None = None,
    progress: bool = True,
) -> Policy:
    """Train ``learner`` on ``reward`` in ``env_id`` for ``total_steps`` env steps."""
    env = make_vec(env_id, learner.config.n_envs, **dict(env_kwargs or {}))
    try:
        return learner.learn(
            env,
            total_steps,
            reward_fn=reward,
            callback=callback,
            log_dir=log_dir,
            progress=progress,
        )
    finally:
        env.close()


def fit_on_task(fn: Callable[..., R], config: Any, task: Task) -> tuple[R, Learner]:
    """``fn(env_id, demos, steps, config, learner=, ...)`` on the run's task; and its learner.

    The learner is the run's (``--set learner.*``), else :func:`build_learner`'s; the steps are
    ``--steps``, else :func:`default_steps`.
    """
    demos = task.demonstrations()
    meta = demos.metadata
    learner = task.learner or build_learner(
        config, task.seed, meta.observation_space, meta.action_space
    )
    log_dir = None if task.log is None or task.log.log_dir is None else str(task.log.log_dir)
    result = fn(
        task.env_id,
        demos,
        task.steps or default_steps(task.env_id, learner),
        config,
        learner=learner,
        env_kwargs=task.env_kwargs,
        seed=task.seed,
        callback=task.callback,
        log_dir=log_dir,
        progress=task.progress,
    )
    return result, learner
