"""Policy aggregation (SMILe): mixture weights, a run on CartPole, the mixture saved and loaded."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from apprentice.data import Dataset, collect
from apprentice.errors import UserError
from apprentice.eval import References, evaluate
from apprentice.il import BCConfig, SMILeConfig, mixture_weights, smile
from apprentice.nn import Policy, load_policy
from apprentice.nn.mixture import MixturePolicy


def test_mixture_weights_follow_the_blend_and_sum_to_one() -> None:
    assert mixture_weights(0.5, 0) == [1.0]
    assert mixture_weights(0.5, 3) == [0.125, 0.125, 0.25, 0.5]
    for beta in (0.1, 0.3, 1.0):
        assert sum(mixture_weights(beta, 6)) == pytest.approx(1.0)
    with pytest.raises(UserError, match="beta"):
        SMILeConfig(beta=0.0)


def test_smile_learns_cartpole_and_its_mixture_loads_back_identical(
    ppo_cartpole: Policy, tmp_path
) -> None:
    env1 = gym.make_vec("CartPole-v1", num_envs=1)
    trajs = collect(ppo_cartpole, env1, n_episodes=1, seed=1, deterministic=True)
    demos = Dataset.from_trajectories(trajs, env=env1)
    cfg = SMILeConfig(rounds=3, beta=0.5, bc=BCConfig())
    result = smile("CartPole-v1", demos, ppo_cartpole, cfg, seed=0, progress=False)
    mix = result.policy
    assert isinstance(mix, MixturePolicy)
    assert mix.components == list(result.trained) and len(mix.components) == 4
    assert mix.weights.tolist() == mixture_weights(0.5, 3)
    # each round's policy trains on that round's labels only
    assert [r["pairs"] for r in result.rounds[1:]] == [r["labeled"] for r in result.rounds[1:]]
    env = gym.make_vec("CartPole-v1", num_envs=8)
    refs = References(random=22.0, expert=500.0)
    score = evaluate(mix, env, 20, seed=1, deterministic=True, references=refs).normalized
    assert score is not None and score >= 0.9
    obs = np.concatenate([t.obs for t in trajs])
    assert mix.action_probs(obs).sum(-1) == pytest.approx(np.ones(len(obs)), abs=1e-9)
    mix.save(tmp_path / "smile")
    loaded = load_policy(tmp_path / "smile")
    assert np.array_equal(loaded.act(obs, deterministic=True), mix.act(obs, deterministic=True))
    loaded.seed(5)
    mix.seed(5)
    assert np.array_equal(loaded.act(obs), mix.act(obs))


def test_an_interrupted_smile_run_continues_to_the_same_mixture(tmp_path) -> None:
    from apprentice.experts import scripted_expert

    expert = scripted_expert("cartpole")
    env1 = gym.make_vec("CartPole-v1", num_envs=1)
    demos = Dataset.from_trajectories(collect(expert, env1, n_episodes=1, seed=0), env=env1)
    cfg = SMILeConfig(rounds=2, steps_per_round=300, n_envs=4, bc=BCConfig(epochs=4))
    whole = smile("CartPole-v1", demos, expert, cfg, seed=3, folder=tmp_path / "a", progress=False)

    def stop(index: int, policy: Policy, info: dict) -> None:
        if index == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        smile(
            "CartPole-v1",
            demos,
            expert,
            cfg,
            seed=3,
            folder=tmp_path / "b",
            callback=stop,
            progress=False,
        )
    resumed = smile(
        "CartPole-v1", demos, expert, cfg, seed=3, folder=tmp_path / "b", progress=False
    )
    assert isinstance(resumed.policy, MixturePolicy) and isinstance(whole.policy, MixturePolicy)
    assert resumed.policy.weights.tolist() == whole.policy.weights.tolist()
    obs = np.concatenate([t.obs for t in demos])
    assert np.array_equal(resumed.policy.action_probs(obs), whole.policy.action_probs(obs))
