"""The density reward (:mod:`apprentice.irl.density`, :mod:`apprentice.rewards.density`)."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from apprentice.data import Dataset, collect
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.eval.evaluate import References, evaluate
from apprentice.experts import resolve_expert
from apprentice.irl.density import DensityConfig, density, density_reward
from apprentice.rewards.density import DensityReward, encode, log_density
from apprentice.rewards.learned import load_reward

LOG_2PI = math.log(2 * math.pi)


def test_the_kernel_density_matches_the_hand_computed_one() -> None:
    points = torch.tensor([[0.0], [2.0]], dtype=torch.float64)
    # halfway between two points, unit bandwidth: both kernels give exp(-1/2) / sqrt(2 pi)
    at_one = log_density(points, torch.tensor([[1.0]], dtype=torch.float64), 1.0)
    assert float(at_one[0]) == pytest.approx(-0.5 - 0.5 * LOG_2PI, abs=1e-12)
    # bandwidth 2 in two dimensions, one point at the origin, queried at (2, 0):
    # log N = -|x|^2 / (2 h^2) - log(2 pi h^2) = -0.5 - log(8 pi)
    one = torch.zeros((1, 2), dtype=torch.float64)
    value = log_density(one, torch.tensor([[2.0, 0.0]], dtype=torch.float64), 2.0)
    assert float(value[0]) == pytest.approx(-0.5 - math.log(8 * math.pi), abs=1e-12)


def test_the_offset_is_a_quantile_of_each_point_scored_without_itself() -> None:
    space = gym.spaces.Box(-10, 10, (1,), np.float32)
    reward = DensityReward(
        space,
        gym.spaces.Discrete(2),
        np.array([[0.0], [2.0]]),
        reads="state",
        bandwidth=1.0,
        standardise=False,
        quantile=0.5,
    )
    # each point under the other alone: log N(2; 0, 1) = -2 - log(2 pi) / 2
    assert reward.offset == pytest.approx(-2.0 - 0.5 * LOG_2PI, abs=1e-9)
    obs = np.array([[0.0], [1.0], [9.0]], dtype=np.float32)
    r = reward(obs, np.zeros(3, np.int64), obs, np.zeros(3, bool))
    # at a point: log(N(0;0,1) + N(0;2,1)) / 2 above the offset; far away: 0, never below
    at_point = math.log((1 + math.exp(-2)) / 2) - 0.5 * LOG_2PI - reward.offset
    assert r[0] == pytest.approx(at_point, abs=1e-5) and r[1] > 0 and r[2] == 0.0


def test_inputs_are_encoded_with_one_hot_actions_and_refused_without_their_parts() -> None:
    obs_space, act_space = gym.spaces.Box(-1, 1, (2,), np.float32), gym.spaces.Discrete(3)
    obs = np.array([[0.1, 0.2]], dtype=np.float32)
    x = encode(obs_space, act_space, "state-action", obs, np.array([2]), None)
    np.testing.assert_allclose(x, [[0.1, 0.2, 0.0, 0.0, 1.0]], rtol=1e-6)
    x = encode(obs_space, act_space, "transition", obs, None, obs + 1)
    np.testing.assert_allclose(x, [[0.1, 0.2, 1.1, 1.2]], rtol=1e-6)
    with pytest.raises(UserError, match="needs actions"):
        encode(obs_space, act_space, "state-action", obs, None, None)
    with pytest.raises(UserError, match="quantile"):
        DensityConfig(quantile=1.0)


def _cartpole_demos(episodes: int) -> Dataset:
    env = make_vec("CartPole-v1", 1)
    expert = resolve_expert(
        "scripted:cartpole", env.single_observation_space, env.single_action_space
    )
    trajs = collect(expert, env, n_episodes=episodes, seed=0, deterministic=True)
    return Dataset.from_trajectories(
        trajs, env=env, env_id="CartPole-v1", expert="scripted:cartpole"
    )


def test_the_density_reward_pays_the_experts_steps_more_than_a_random_policys(
    tmp_path: Path,
) -> None:
    demos = _cartpole_demos(2)
    reward = density_reward(demos)
    env = make_vec("CartPole-v1", 4)
    random = resolve_expert("random", env.single_observation_space, env.single_action_space, seed=0)
    played = Dataset.from_trajectories(collect(random, env, n_episodes=8, seed=5), env=env)
    mine, theirs = played.transitions(), _cartpole_demos(3).transitions()
    r_random = reward(mine.obs, mine.actions, mine.next_obs, mine.terminated).mean()
    r_expert = reward(theirs.obs, theirs.actions, theirs.next_obs, theirs.terminated).mean()
    assert r_expert > 2 * r_random >= 0
    loaded = load_reward(reward.save(tmp_path / "reward"))
    np.testing.assert_array_equal(
        loaded(mine.obs, mine.actions, mine.next_obs, mine.terminated),
        reward(mine.obs, mine.actions, mine.next_obs, mine.terminated),
    )


def test_density_learns_cartpole_from_four_demonstrations() -> None:
    result = density("CartPole-v1", _cartpole_demos(4), STEPS, seed=0, progress=False)
    env = gym.make_vec("CartPole-v1", num_envs=8)
    score = evaluate(
        result.policy, env, 20, seed=1, deterministic=True, references=References(22.0, 500.0)
    ).normalized
    assert score is not None and score >= 0.95


STEPS = 100_000
"""PPO's env steps in the learning test (the default is twice that)."""
