import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import SyncVectorEnv

from apprentice import References, evaluate, normalized_score
from apprentice.errors import UserError
from apprentice.eval import measure_references
from apprentice.experts import scripted_expert
from toy_envs import ConstantPolicy, CountEnv


def count_env(n=3, horizon=5):
    return SyncVectorEnv([lambda: CountEnv(horizon=horizon) for _ in range(n)])


def test_known_policy_known_returns_and_success():
    good = evaluate(ConstantPolicy(1), count_env(), n_episodes=7, seed=0)
    assert good.n_episodes == 7
    assert good.mean_return == 5.0 and good.std_return == 0.0 and good.median_return == 5.0
    assert good.mean_length == 5.0
    assert good.success_rate == 1.0
    assert good.normalized is None
    bad = evaluate(ConstantPolicy(0), count_env(), n_episodes=4, seed=0)
    assert bad.mean_return == 0.0 and bad.success_rate == 0.0
    assert good.terminated_rate == 1.0  # CountEnv terminates at its horizon


def test_success_rate_is_none_when_env_reports_none():
    env = gym.make_vec("CartPole-v1", num_envs=2)
    result = evaluate(scripted_expert("cartpole"), env, n_episodes=4, seed=0)
    assert result.success_rate is None
    assert result.mean_return == 500.0 and result.lengths == (500,) * 4
    assert result.terminated_rate == 0.0  # every episode cut by the time limit


def test_normalized_score():
    refs = References(random=20.0, expert=500.0)
    assert normalized_score(20.0, refs) == 0.0
    assert normalized_score(500.0, refs) == 1.0
    assert normalized_score(260.0, refs) == pytest.approx(0.5)
    with pytest.raises(UserError, match="undefined"):
        normalized_score(1.0, References(random=3.0, expert=3.0))
    result = evaluate(ConstantPolicy(1), count_env(), 3, references={"random": 1.0, "expert": 9.0})
    assert result.normalized == pytest.approx((5.0 - 1.0) / 8.0)


def test_measure_references_on_cartpole():
    env = gym.make_vec("CartPole-v1", num_envs=4)
    refs = measure_references(env, scripted_expert("cartpole"), n_episodes=8, seed=0)
    assert refs.expert == 500.0
    assert 10.0 < refs.random < 40.0  # a random CartPole policy lasts about 22 steps


def test_evaluate_is_deterministic_given_seed():
    env = gym.make_vec("CartPole-v1", num_envs=4)
    from apprentice.nn import RandomPolicy

    policy = RandomPolicy(env.single_observation_space, env.single_action_space)
    a = evaluate(policy, env, 12, seed=3)
    b = evaluate(policy, env, 12, seed=3)
    assert a == b
    assert np.isclose(a.mean_return, np.mean(a.returns))
    assert a.to_dict()["returns"] == list(a.returns) or a.to_dict()["returns"] == a.returns


def test_references_with_wrong_keys():
    with pytest.raises(UserError, match="keys 'random' and 'expert'"):
        evaluate(ConstantPolicy(1), count_env(), 2, references={"rand": 0.0, "expert": 1.0})
