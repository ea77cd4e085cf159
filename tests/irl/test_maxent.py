import gymnasium as gym
import numpy as np
import pytest

import apprentice  # noqa: F401
from apprentice.data.rollout import collect
from apprentice.data.types import Trajectory
from apprentice.envs.tabular import GridWorldConfig
from apprentice.errors import UserError
from apprentice.irl.maxent import (
    DeepMaxEntConfig,
    MaxEntConfig,
    demo_states,
    expected_value_difference,
    expected_visits,
    maxent_irl,
    optimal_value,
)
from apprentice.rewards import TableReward, load_reward
from apprentice.rl.planning import (
    optimal_actions,
    optimal_policy,
    soft_value_iteration,
    state_visitation,
    value_iteration,
)


def grid_demos(config, n, seed=0):
    env = gym.make("apprentice/GridWorld-v0", config=config)
    mdp = env.unwrapped.mdp
    return mdp, collect(optimal_policy(mdp), env, n_episodes=n, seed=seed, deterministic=True)


def agreement(mdp, policy):
    _, Q = value_iteration(mdp.transitions, mdp.reward, mdp.discount)
    best = optimal_actions(Q)
    a = policy.table.argmax(1)
    return best[np.arange(mdp.n_states), a].mean()


def test_demo_states_by_hand():
    t1 = Trajectory(obs=np.array([0, 1, 1]), actions=np.array([1, 0]))
    t2 = Trajectory(obs=np.array([2, 0]), actions=np.array([0]))
    D, start, weights = demo_states([t1, t2], 3)
    # visits (the states actions were taken in): t1 0, 1; t2 2 -> per path 0.5 each
    assert D.tolist() == [0.5, 0.5, 0.5]
    assert start.tolist() == [0.5, 0.0, 0.5]
    assert weights.tolist() == [1.0, 0.5]


def test_expected_visits_is_the_forward_pass_of_the_soft_policy():
    mdp = GridWorldConfig(size=3, slip=0.2).mdp()
    R = np.linspace(-1, 1, 9)
    D = expected_visits(mdp.transitions, R, mdp.start, np.ones(5), 1.0)
    plan = soft_value_iteration(mdp.transitions, R, 1.0, horizon=5)
    assert np.allclose(D, state_visitation(mdp.transitions, plan.policy, mdp.start, horizon=5))
    assert D.sum() == pytest.approx(5.0)


def test_the_first_step_follows_the_hand_computed_gradient():
    # At theta = 0 the soft policy is uniform; with one-hot features the loss gradient is
    # D_theta - D_E, so Adam's first step moves every weight by -lr * sign(D_theta - D_E).
    mdp, demos = grid_demos(GridWorldConfig(size=3), 4)
    D_E, start, weights = demo_states(demos, 9)
    D0 = state_visitation(mdp.transitions, np.full((9, 4), 0.25), start, horizon=len(weights))
    result = maxent_irl(mdp, demos, MaxEntConfig(iterations=1, learning_rate=0.1), progress=False)
    expected = 0.1 * np.sign(D_E - D0)
    assert np.allclose(result.reward.table, expected, atol=1e-6)
    assert result.history[0]["grad_norm"] == pytest.approx(np.abs(D_E - D0).sum(), rel=1e-5)


@pytest.mark.parametrize("config", [MaxEntConfig(), DeepMaxEntConfig()], ids=["linear", "deep"])
def test_recovers_a_reward_whose_optimal_policy_is_the_experts_on_a_5x5_grid(config):
    mdp, demos = grid_demos(GridWorldConfig(size=5), 20)
    result = maxent_irl(mdp, demos, config, progress=False)
    assert agreement(mdp, result.policy) >= 0.95
    evd = expected_value_difference(mdp, result.reward.table)
    assert evd <= 0.01 * optimal_value(mdp)
    assert result.history[0]["evd"] > 1.0  # it started far from the optimum
    # the goal corners get the highest learned rewards
    assert set(np.argsort(result.reward.table)[-3:]) == {4, 20, 24}


def test_deep_maxent_over_coordinates_and_same_seed_same_result():
    mdp, demos = grid_demos(GridWorldConfig(size=4, goals=((0, 0),)), 12)
    config = DeepMaxEntConfig(inputs="coords", iterations=60)
    a = maxent_irl(mdp, demos, config, seed=3, progress=False)
    b = maxent_irl(mdp, demos, config, seed=3, progress=False)
    assert np.array_equal(a.reward.table, b.reward.table)
    assert agreement(mdp, a.policy) >= 0.9
    c = maxent_irl(mdp, demos, config, seed=4, progress=False)
    assert not np.array_equal(a.reward.table, c.reward.table)


def test_reward_saves_loads_and_drives_a_learner_interface(tmp_path):
    mdp, demos = grid_demos(GridWorldConfig(size=3), 4)
    result = maxent_irl(mdp, demos, MaxEntConfig(iterations=20), progress=False)
    result.reward.save(tmp_path / "reward")
    back = load_reward(tmp_path / "reward")
    assert isinstance(back, TableReward) and back.source == "maxent"
    obs = np.arange(9)
    assert np.array_equal(
        back(obs, obs, obs, np.zeros(9, bool)), result.reward(obs, obs, obs, None)
    )
    assert back.observation_space == gym.spaces.Discrete(9)


def test_callback_can_stop_and_errors():
    mdp, demos = grid_demos(GridWorldConfig(size=3), 2)
    seen = []
    maxent_irl(mdp, demos, progress=False, callback=lambda i, row: seen.append(i) or i < 2)
    assert seen == [0, 1, 2]
    with pytest.raises(UserError, match="no demonstrations"):
        maxent_irl(mdp, [], progress=False)
    bad = Trajectory(obs=np.array([0, 40]), actions=np.array([1]))
    with pytest.raises(UserError, match="outside"):
        maxent_irl(mdp, [bad], progress=False)
    with pytest.raises(UserError, match="MaxEntConfig"):
        maxent_irl(mdp, demos, object(), progress=False)
    with pytest.raises(UserError, match="iterations"):
        MaxEntConfig(iterations=0)
    with pytest.raises(UserError, match="inputs"):
        DeepMaxEntConfig(inputs="pixels")
    with pytest.raises(UserError, match="discount"):
        MaxEntConfig(discount=1.5)


def test_the_check_reads_the_world_made_with_the_runs_env_settings():
    """``--env-set`` reaches the check: the world it reads is the one the run will learn in."""
    from apprentice import registry

    check = registry.get("maxent", "reward").check
    assert check is not None
    check(MaxEntConfig(), "apprentice/GridWorld-v0", None, {"size": 3})
    with pytest.raises(UserError, match="GridWorldConfig: unknown field.*no_such"):
        check(MaxEntConfig(), "apprentice/GridWorld-v0", None, {"no_such": 1})
    with pytest.raises(UserError, match="no known dynamics"):
        check(MaxEntConfig(), "CartPole-v1", None, {})
