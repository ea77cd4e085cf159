"""Continuing-physics fixed horizons (seals' MuJoCo kind): no termination, 1,000 steps, x observed."""

import gymnasium as gym
import numpy as np
import pytest

import apprentice  # noqa: F401  (registers the variants)
from apprentice.envs import make
from apprentice.envs.continuing import HORIZON, TASKS, continuing_id


def _episode(env_id: str, seed: int = 0) -> tuple[int, bool, bool, np.ndarray]:
    """Steps, terminated, truncated and the first observation of one random-action episode."""
    env = make(env_id)
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    first, steps, terminated, truncated = obs, 0, False, False
    while not (terminated or truncated):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
    env.close()
    return steps, terminated, truncated, first


def test_hopper_falls_and_the_physics_runs_on_to_the_horizon():
    plain = _episode("Hopper-v5")
    assert plain[1] and plain[0] < 100  # random actions topple the plain task early
    steps, terminated, truncated, obs = _episode(continuing_id("Hopper-v5"))
    assert (steps, terminated, truncated) == (HORIZON, False, True)
    assert obs.shape == (12,)  # the torso's x first, then the plain task's 11


@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_variant_observes_the_position(task: str):
    plain, variant = gym.make(task), gym.make(continuing_id(task))
    try:
        assert variant.spec is not None and variant.spec.max_episode_steps == HORIZON
        assert variant.observation_space.shape[0] == plain.observation_space.shape[0] + (
            2 if task in ("Ant-v5", "Humanoid-v5", "Swimmer-v5") else 1
        )
    finally:
        plain.close()
        variant.close()
