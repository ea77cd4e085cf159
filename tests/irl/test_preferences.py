"""Preference comparisons (:mod:`apprentice.irl.preferences`) and its Bradley–Terry reward
(:mod:`apprentice.rewards.preference`)."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from apprentice.data.types import Trajectory
from apprentice.errors import UserError
from apprentice.eval.evaluate import References, evaluate
from apprentice.irl.preferences import PreferencesConfig, SyntheticPreferences, preferences
from apprentice.rewards.learned import load_reward
from apprentice.rewards.preference import (
    Fragments,
    RewardEnsemble,
    preference_loss,
    sample_fragments,
    starts,
)
from cli_helpers import assert_user_error, run_cli


def test_the_bradley_terry_loss_matches_the_hand_computed_likelihood() -> None:
    # pair 1: R(a) - R(b) = 1, a preferred: -log sigmoid(1) = log(1 + e^-1) = 0.3132617
    # pair 2: R(a) - R(b) = -2, "equal": -(log sigmoid(-2) + log sigmoid(2)) / 2 = 1.1269280
    loss = preference_loss(
        torch.tensor([1.0, 0.0]), torch.tensor([0.0, 2.0]), torch.tensor([1.0, 0.5])
    )
    by_hand = (
        math.log(1 + math.exp(-1)) + (math.log(1 + math.exp(2)) + math.log(1 + math.exp(-2))) / 2
    ) / 2
    assert by_hand == pytest.approx(0.7200949, abs=1e-7)
    assert float(loss) == pytest.approx(by_hand, abs=1e-6)


def _trajectory(n: int, *, terminated: bool, first: float = 0.0) -> Trajectory:
    obs = (first + np.arange(n + 1, dtype=np.float32))[:, None]
    return Trajectory(
        obs=obs,
        actions=np.zeros(n, dtype=np.int64),
        rewards=np.arange(1, n + 1, dtype=np.float32),  # step t earns t + 1
        terminated=terminated,
        truncated=not terminated,
    )


def test_fragments_past_a_terminal_state_are_padded_and_those_past_a_time_limit_never_drawn() -> (
    None
):
    ended, cut = _trajectory(3, terminated=True), _trajectory(6, terminated=False, first=100.0)
    assert starts(ended, 5) == 3  # every step starts one; the absorbing state follows the end
    assert starts(cut, 5) == 2  # only those that fit: what came after the time limit is unknown
    frags = sample_fragments([ended, cut], 5, 400, np.random.default_rng(0))
    seen: set[tuple[float, int]] = set()
    for i in range(len(frags)):
        first, real = float(frags.obs[i, 0, 0]), int(frags.mask[i].sum())
        seen.add((first, real))
        assert frags.mask[i, :real].all() and not frags.mask[i, real:].any()
        # the return is the env's over the real steps: rewards t + 1 from the first step on
        t0 = first - 100.0 if first >= 100.0 else first
        assert frags.returns[i] == sum(t0 + 1 + k for k in range(real))
        np.testing.assert_array_equal(frags.next_obs[i, :real, 0], frags.obs[i, :real, 0] + 1)
    # starts 0, 1, 2 of the 3-step episode (3, 2 and 1 real steps) and 0, 1 of the 6-step one
    assert seen == {(0.0, 3), (1.0, 2), (2.0, 1), (100.0, 5), (101.0, 5)}


def test_a_fragment_longer_than_every_cut_episode_is_refused() -> None:
    with pytest.raises(UserError, match="make fragment_length smaller"):
        sample_fragments([_trajectory(4, terminated=False)], 5, 1, np.random.default_rng(0))


def _fragments(returns: list[float]) -> Fragments:
    n = len(returns)
    zeros = np.zeros((n, 2, 1), dtype=np.float32)
    return Fragments(
        zeros, np.zeros((n, 2), dtype=np.int64), zeros, np.ones((n, 2), bool), np.array(returns)
    )


def test_synthetic_answers_prefer_the_higher_return_and_flip_at_the_noise_rate() -> None:
    a, b = _fragments([3.0, 1.0, 2.0]), _fragments([1.0, 3.0, 2.0])
    np.testing.assert_array_equal(SyntheticPreferences()(a, b), [1.0, 0.0, 0.5])
    many_a, many_b = _fragments([1.0] * 20_000), _fragments([0.0] * 20_000)
    flipped = 1.0 - SyntheticPreferences(0.2, seed=3)(many_a, many_b).mean()
    assert flipped == pytest.approx(0.2, abs=0.01)
    with pytest.raises(UserError, match="rewards"):
        SyntheticPreferences()(_fragments([float("nan")]), _fragments([0.0]))


def test_the_rounds_ask_every_comparison_the_first_before_the_learner_starts() -> None:
    schedule = PreferencesConfig().schedule()
    assert schedule[0] == 100 and sum(schedule) == 500 and len(schedule) == 10
    assert max(schedule[1:]) - min(schedule[1:]) <= 1
    assert PreferencesConfig(comparisons=7, rounds=7).schedule() == [1] * 7
    with pytest.raises(UserError, match="at least one per round"):
        PreferencesConfig(comparisons=3, rounds=4)
    with pytest.raises(UserError, match="noise"):
        PreferencesConfig(noise=0.5)


def test_an_ensemble_member_learns_which_fragment_is_preferred() -> None:
    # one state feature; the answers prefer the fragment with the larger states: the fitted
    # reward must increase with the state
    import gymnasium as gym

    space = gym.spaces.Box(-10, 10, (1,), np.float32)
    ens = RewardEnsemble(space, gym.spaces.Discrete(2), members=2, reads="state", seed=0)
    rng = np.random.default_rng(0)
    obs = rng.uniform(-3, 3, size=(256, 4, 1)).astype(np.float32)
    frag = Fragments(
        obs, np.zeros((256, 4), np.int64), obs, np.ones((256, 4), bool), obs.sum((1, 2))
    )
    half = np.arange(128)
    a, b = frag.take(half), frag.take(half + 128)
    labels = torch.from_numpy(SyntheticPreferences()(a, b)).float()
    opt = torch.optim.Adam(ens.parameters(), lr=1e-2)
    for _ in range(200):
        loss = preference_loss(
            ens.fragment_returns(a), ens.fragment_returns(b), labels.expand(2, -1)
        )
        opt.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()
    with torch.no_grad():
        r = ens(np.linspace(-3, 3, 7, dtype=np.float32)[:, None])
    assert (r.diff(dim=1) > 0).all(), r


def test_the_cli_takes_no_demonstrations_and_refuses_a_fragment_longer_than_the_task(
    tmp_path: Path,
) -> None:
    with_demos = run_cli(
        "train", "preferences", "CartPole-v1", "--demos", "d", "--out", "r", cwd=tmp_path
    )
    assert "learns from comparisons of its own learner's behaviour" in assert_user_error(with_demos)
    assert "--demos" not in run_cli("train", "preferences", "--help", cwd=tmp_path).stdout
    too_long = run_cli(
        "train",
        "preferences",
        "Pendulum-v1",
        "--set",
        "fragment_length=300",
        "--out",
        "r",
        cwd=tmp_path,
    )
    assert "longer than Pendulum-v1's episodes (200 steps)" in assert_user_error(too_long)
    assert not (tmp_path / "r").exists()


def test_a_run_given_demonstrations_through_the_python_api_is_refused(tmp_path: Path) -> None:
    from apprentice.runs.imitation import ImitationArgs, train_imitation

    args = ImitationArgs(algo="preferences", env="CartPole-v1", demos=str(tmp_path / "d"))
    with pytest.raises(UserError, match="not from demonstrations; drop --demos"):
        train_imitation(args, tmp_path / "r")
    assert not (tmp_path / "r").exists()


def test_preferences_learn_cartpole_and_the_saved_reward_pays_the_same(tmp_path: Path) -> None:
    # 200 synthetic comparisons and 100k PPO steps (the defaults ask 500 over twice that):
    # seeds 0, 1 and 2 reach 500 with this budget; 100 comparisons or 80k steps fall short
    config = PreferencesConfig(comparisons=200, rounds=5)
    result = preferences("CartPole-v1", 100_000, config, seed=0, progress=False)
    assert result.comparisons == 200 and result.env_steps >= 100_000
    assert result.fragment_steps >= 2 * 50 * 200  # the fragments' own env steps, counted apart
    assert len(result.agreement) == 4  # one figure per round after the first
    env = gym.make_vec("CartPole-v1", num_envs=8)
    score = evaluate(
        result.policy, env, 20, seed=1, deterministic=True, references=References(22.0, 500.0)
    ).normalized
    assert score is not None and score >= 0.95

    saved = load_reward(result.reward.save(tmp_path / "reward"))
    obs = np.random.default_rng(0).normal(0, 0.1, size=(64, 4)).astype(np.float32)
    actions, done = np.zeros(64, dtype=np.int64), np.zeros(64, dtype=bool)
    np.testing.assert_array_equal(
        saved(obs, actions, obs, done), result.reward(obs, actions, obs, done)
    )
    assert (result.reward(obs, actions, obs, done) > 0).all()  # alive beats the absorbing state
