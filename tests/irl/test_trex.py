"""T-REX and D-REX (:mod:`apprentice.irl.trex`): rewards from ranked demonstrations."""

from __future__ import annotations

import math
from functools import cache

import gymnasium as gym
import numpy as np
import pytest
import torch

from apprentice.data import Dataset, collect
from apprentice.data.types import Trajectory
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.eval.evaluate import References, evaluate
from apprentice.experts import resolve_expert
from apprentice.irl.trex import (
    DREXConfig,
    TREXConfig,
    episode_ranks,
    noise_rollouts,
    ranked_pairs,
    trex,
)
from apprentice.nn.policy import NoisyPolicy
from apprentice.rewards.preference import RewardEnsemble, network_returns, preference_loss

CARTPOLE = References(22.0, 500.0)


@cache
def _noisy_cartpole(*epsilons: float, per: int = 2) -> Dataset:
    """The scripted CartPole controller's episodes, a random action with each probability."""
    env = make_vec("CartPole-v1", 1)
    expert = resolve_expert(
        "scripted:cartpole", env.single_observation_space, env.single_action_space
    )
    trajs: list[Trajectory] = []
    for i, eps in enumerate(epsilons):
        trajs += collect(NoisyPolicy(expert, eps, seed=i), env, n_episodes=per, seed=10 * i)
    return Dataset.from_trajectories(trajs, env=env, env_id="CartPole-v1", expert="noisy")


def _score(policy: object) -> float:
    env = gym.make_vec("CartPole-v1", num_envs=8)
    score = evaluate(policy, env, 20, seed=1, deterministic=True, references=CARTPOLE).normalized  # type: ignore[arg-type]
    assert score is not None
    return score


def _episode(n: int, *, reward: float = 1.0, terminated: bool = True) -> Trajectory:
    return Trajectory(
        obs=np.arange(n + 1, dtype=np.float32)[:, None],
        actions=np.zeros(n, dtype=np.int64),
        rewards=np.full(n, reward, dtype=np.float32),
        terminated=terminated,
        truncated=not terminated,
    )


def test_episodes_rank_by_return_by_order_or_as_given() -> None:
    demos = Dataset.from_trajectories(
        [_episode(5), _episode(3), _episode(8)],
        observation_space=gym.spaces.Box(-100, 100, (1,), np.float32),
        action_space=gym.spaces.Discrete(2),
    )
    np.testing.assert_array_equal(episode_ranks(TREXConfig(), demos), [5.0, 3.0, 8.0])
    np.testing.assert_array_equal(episode_ranks(TREXConfig(ranking="order"), demos), [0, 1, 2])
    given = TREXConfig(ranking="given", ranks=(2.0, 0.0, 1.0))
    np.testing.assert_array_equal(episode_ranks(given, demos), [2.0, 0.0, 1.0])
    with pytest.raises(UserError, match="one per episode"):
        episode_ranks(TREXConfig(ranking="given", ranks=(1.0, 2.0)), demos)
    with pytest.raises(UserError, match="give both or neither"):
        TREXConfig(ranks=(1.0,))
    same = Dataset.from_trajectories(
        [_episode(4), _episode(4)],
        observation_space=gym.spaces.Box(-100, 100, (1,), np.float32),
        action_space=gym.spaces.Discrete(2),
    )
    with pytest.raises(UserError, match="at least two different ranks"):
        episode_ranks(TREXConfig(), same)


def test_pairs_start_at_the_same_step_of_both_episodes_and_name_the_better() -> None:
    worse, better = _episode(3), _episode(7)
    a, b, labels = ranked_pairs(
        [worse, better], np.array([0.0, 1.0]), 400, 4, np.random.default_rng(0)
    )
    assert 0.4 < labels.mean() < 0.6  # which side holds the better one is a coin's toss
    for i in range(400):
        assert a.obs[i, 0, 0] == b.obs[i, 0, 0]  # the same start step (observation = step)
        assert a.obs[i, 0, 0] < 3  # a step both episodes reach
        real_a, real_b = int(a.mask[i].sum()), int(b.mask[i].sum())
        # the better (7-step) episode's fragment holds all 4 steps; the worse one's is cut by
        # its terminal state and padded
        better_real, worse_real = (real_a, real_b) if labels[i] == 1.0 else (real_b, real_a)
        assert better_real == 4 and worse_real == 3 - int(a.obs[i, 0, 0])


def test_the_ranking_loss_of_a_constant_reward_matches_the_hand_computed_one() -> None:
    # a member paying 0.5 on every real step: a fragment's return is 0.5 x its real steps
    space = gym.spaces.Box(-100, 100, (1,), np.float32)
    member = RewardEnsemble(space, gym.spaces.Discrete(2), members=1, reads="state").networks()[0]
    with torch.no_grad():
        for p in member.head.parameters():
            p.zero_()
        list(member.head.parameters())[-1].fill_(0.5)
    worse, better = _episode(3), _episode(7)
    a, b, labels = ranked_pairs(
        [worse, better], np.array([0.0, 1.0]), 1, 5, np.random.default_rng(3)
    )
    start = int(a.obs[0, 0, 0])
    ra, rb = network_returns(member, a), network_returns(member, b)
    real_better, real_worse = 5, 3 - start
    returns = {True: 0.5 * real_better, False: 0.5 * real_worse}
    assert float(ra[0]) == returns[labels[0] == 1.0] and float(rb[0]) == returns[labels[0] == 0.0]
    # -log sigmoid(R(better) - R(worse))
    by_hand = math.log(1 + math.exp(-0.5 * (real_better - real_worse)))
    assert float(preference_loss(ra, rb, torch.tensor(labels).float())) == pytest.approx(
        by_hand, abs=1e-6
    )


def test_trex_beats_the_best_of_its_noisy_demonstrations_on_cartpole() -> None:
    # 8 episodes of the scripted controller taking a random action with probability 1 to 0.5:
    # returns 11 to 82, ranked by return; T-REX's reward trains PPO (100k steps) to 500 on
    # seeds 0 and 1
    demos = _noisy_cartpole(1.0, 0.8, 0.6, 0.5)
    best = max(float(np.sum(t.rewards)) for t in demos.trajectories)  # type: ignore[arg-type]
    assert best <= 100
    result = trex("CartPole-v1", demos, 100_000, TREXConfig(), seed=0, progress=False)
    assert result.accuracy >= 0.9  # held-out pairs of ranked episodes, ordered right
    score = _score(result.policy)
    assert score >= 0.9 and CARTPOLE.random + score * (CARTPOLE.expert - CARTPOLE.random) > 2 * best


def test_drex_ranks_bc_played_with_more_noise_lower_and_the_demonstrations_highest() -> None:
    demos = _noisy_cartpole(0.0, per=1)
    config = DREXConfig(noise=(0.5, 1.0), episodes_per_noise=3)
    trajs, ranks, _ = noise_rollouts(demos, "CartPole-v1", config, seed=0)
    assert len(trajs) == 7
    np.testing.assert_array_equal(
        ranks, [0, 0, 0, 1, 1, 1, 2]
    )  # epsilon 1.0, then 0.5, then the demo
    assert trajs[-1] is demos.trajectories[0]
    with pytest.raises(UserError, match="ranks by noise"):
        DREXConfig(ranking="return")


def test_drex_from_one_demonstration_learns_a_reward_that_keeps_the_pole_up() -> None:
    # one episode of the controller (500 steps): BC of it played with epsilon 1.0 to 0.02 ranks
    # 25 episodes; D-REX's reward trains PPO (200k steps, the default) to at least 0.9 of it
    demos = _noisy_cartpole(0.0, per=1)
    result = trex("CartPole-v1", demos, 200_000, DREXConfig(), seed=0, progress=False)
    assert result.accuracy >= 0.8
    assert _score(result.policy) >= 0.9
