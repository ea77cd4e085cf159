"""What the reward learners that train an RL learner on their reward share.

Preference comparisons, T-REX, D-REX and the density reward each learn a reward and then train
one RL learner on it: the one a task's safe default picks (SAC for bounded continuous actions,
PPO for every other) unless ``learner`` names another, for twice the env steps ``apprentice
expert train`` gives that learner on the task unless ``--steps`` says otherwise.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym

from apprentice import registry
from apprentice.envs import make_vec
from apprentice.nn.policy import Policy
from apprentice.rl.common import RewardFn
from apprentice.rl.learner import Callback, Learner
from apprentice.rl.presets import resolve, safe_algo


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
