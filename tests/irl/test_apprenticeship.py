"""Apprenticeship learning (Abbeel & Ng 2004): the projection and max-margin steps against hand
values, the feature expectations (Monte Carlo against hand sums and exact visitation), learning
on a grid world from exact and from sampled expert feature expectations, the per-episode mixed
policy, the saved reward, and the Monte Carlo path on SensorCar end to end."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from apprentice.data import Dataset, Trajectory, collect
from apprentice.envs.sensor_car import FEATURES
from apprentice.envs.tabular import GridWorldConfig, TabularMDP
from apprentice.errors import UserError
from apprentice.experts import resolve_expert
from apprentice.irl import (
    ApprenticeshipConfig,
    EpisodeMixture,
    apprenticeship,
    empirical_feature_expectations,
    stationary_mixture,
)
from apprentice.irl.apprenticeship import (
    Iteration,
    max_margin,
    mixture_weights,
    projection_step,
)
from apprentice.rewards import LinearReward, TableReward, load_reward
from apprentice.rl import DQN, PPO, DQNConfig, PPOConfig
from apprentice.rl.planning import (
    TabularPolicy,
    feature_expectations,
    optimal_policy,
    policy_evaluation,
)

GRID = GridWorldConfig(size=5)
"""Onehot features, three rewarding corners, uniform start, gamma 0.9: R* = w* . phi with w*
the indicator of the corners, so ||w*||_2 = sqrt(3)."""
W_STAR_NORM = math.sqrt(3.0)


def _value(mdp: TabularMDP, table: np.ndarray) -> float:
    """The true discounted value from the start distribution."""
    assert mdp.reward is not None
    return float(mdp.start @ policy_evaluation(mdp.transitions, mdp.reward, table, mdp.discount))


def _exact_mu(mdp: TabularMDP, table: np.ndarray) -> np.ndarray:
    return feature_expectations(
        mdp.transitions, table, mdp.start, mdp.features, discount=mdp.discount
    )


def _mixture_value(mdp: TabularMDP, result) -> float:
    values = np.array([_value(mdp, p.table) for p in result.policies])
    return float(result.mixture_weights @ values)


# -- the steps, by hand ---------------------------------------------------------------------


def test_projection_step_hand_values():
    # mu_bar = (1, 0), mu_new = (0, 2), mu_E = (2, 2): step (-1, 2), mu_E - mu_bar = (1, 2),
    # c = (-1 + 4) / 5 = 0.6, mu_bar' = (1, 0) + 0.6 (-1, 2) = (0.4, 1.2)
    out = projection_step(np.array([1.0, 0.0]), np.array([0.0, 2.0]), np.array([2.0, 2.0]))
    np.testing.assert_allclose(out, [0.4, 1.2])
    w = np.array([2.0, 2.0]) - out
    np.testing.assert_allclose(w, [1.6, 0.8])
    assert math.isclose(float(np.linalg.norm(w)), math.sqrt(1.6**2 + 0.8**2))
    # c = 0.5: mu_bar' = (1, 0), w = (0, 1), t = 1
    np.testing.assert_allclose(projection_step([0, 0], [2, 0], [1, 1]), [1.0, 0.0])
    # c = (1 * 2 + 1 * 1) / 2 = 1.5 is clipped to 1: mu_bar' = mu_new
    np.testing.assert_allclose(projection_step([0, 0], [1, 1], [2, 1]), [1.0, 1.0])
    # c = -0.5 is clipped to 0: mu_bar stays
    np.testing.assert_allclose(projection_step([0, 0], [-1, 0], [1, 1]), [0.0, 0.0])
    # a new mu equal to mu_bar changes nothing
    np.testing.assert_allclose(projection_step([0.5, 0.5], [0.5, 0.5], [1, 1]), [0.5, 0.5])


def test_max_margin_hand_case():
    # mu_E - mu_0 = (1, 0), mu_E - mu_1 = (0, 1): w = (1, 1) / sqrt 2, t = 1 / sqrt 2
    w, t = max_margin(np.array([1.0, 1.0]), np.array([[0.0, 1.0], [1.0, 0.0]]))
    np.testing.assert_allclose(w, [1 / math.sqrt(2), 1 / math.sqrt(2)], atol=1e-6)
    assert t == pytest.approx(1 / math.sqrt(2), abs=1e-6)
    # one policy: w is the unit vector towards mu_E, t the distance
    w, t = max_margin(np.array([3.0, 4.0]), np.array([[0.0, 0.0]]))
    np.testing.assert_allclose(w, [0.6, 0.8], atol=1e-6)
    assert t == pytest.approx(5.0, abs=1e-6)
    # mu_E inside the hull: no direction separates it, t = 0
    _, t = max_margin(np.array([0.5, 0.5]), np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]))
    assert abs(t) < 1e-6


def test_mixture_weights_hand_case_and_max_margin_is_the_hull_distance():
    # mu_E = (0.5, 1) over mu_0 = (0, 0), mu_1 = (2, 0): the closest point (0.5, 0), lambda = (3/4, 1/4)
    lam = mixture_weights(np.array([0.5, 1.0]), np.array([[0.0, 0.0], [2.0, 0.0]]))
    np.testing.assert_allclose(lam, [0.75, 0.25], atol=1e-6)
    assert lam.sum() == pytest.approx(1.0)
    # max-margin's t equals the distance from mu_E to the hull (minimax duality)
    rng = np.random.default_rng(3)
    mus, expert = rng.random((6, 4)), np.full(4, 1.5)
    lam = mixture_weights(expert, mus)
    _, t = max_margin(expert, mus)
    assert t == pytest.approx(float(np.linalg.norm(lam @ mus - expert)), abs=1e-5)
    with pytest.raises(UserError, match="shape"):
        mixture_weights(np.ones(3), np.ones((2, 4)))


# -- feature expectations ---------------------------------------------------------------------


def test_empirical_feature_expectations_hand_values():
    gamma = 0.5
    running = Trajectory(obs=np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]), actions=[0, 0])
    crashed = Trajectory(obs=np.array([[0.0, 0.0], [2.0, 0.0]]), actions=[0], terminated=True)
    # (1, 0) + 0.5 (0, 1) + 0.25 (1, 1) = (1.25, 0.75); the terminated one: 0.5 (2, 0) = (1, 0)
    mu = empirical_feature_expectations([running, crashed], gamma)
    np.testing.assert_allclose(mu, [1.125, 0.375])
    # a feature function: the sum of the observation, (1 + 0.5 + 0.5 + 1) / 2
    mu = empirical_feature_expectations(
        [running, crashed], gamma, lambda obs: obs.sum(axis=1, keepdims=True)
    )
    np.testing.assert_allclose(mu, [1.5])
    with pytest.raises(UserError, match="no trajectories"):
        empirical_feature_expectations([], gamma)
    with pytest.raises(UserError, match="discount"):
        empirical_feature_expectations([running], 1.0)
    with pytest.raises(UserError, match="shape"):
        empirical_feature_expectations([running], gamma, lambda obs: obs.sum(axis=1))


def test_monte_carlo_matches_the_exact_infinite_sum_up_to_the_horizon():
    """A deterministic world from one start: every demo is the expert's one path, so the Monte
    Carlo sum differs from the exact discounted visitation only by the truncated tail."""
    config = GRID.replace(start=(0, 0), horizon=60)
    mdp = config.mdp()
    expert = optimal_policy(mdp)
    demos = collect(
        expert, gym.make("apprentice/GridWorld-v0", config=config), n_episodes=3, seed=0
    )
    mu = empirical_feature_expectations(demos, mdp.discount, lambda s: mdp.features[s.astype(int)])
    tail = mdp.discount ** (config.horizon + 1) / (1 - mdp.discount)
    assert np.abs(mu - _exact_mu(mdp, expert.table)).max() <= tail
    assert mu.sum() == pytest.approx(
        (1 - mdp.discount ** (config.horizon + 1)) / (1 - mdp.discount)
    )


# -- learning on a grid world ---------------------------------------------------------------


@pytest.mark.parametrize(("method", "epsilon"), [("projection", 0.1), ("max-margin", 0.01)])
def test_grid_world_from_exact_expert_features(method, epsilon):
    """mu_E exact: the mixture comes within epsilon of it, so within ||w*|| epsilon of the
    expert's value; the best single policy is as good as the expert (to 1e-3)."""
    mdp = GRID.mdp()
    expert = optimal_policy(mdp)
    mu_e = _exact_mu(mdp, expert.table)
    config = ApprenticeshipConfig(method=method, epsilon=epsilon, max_iterations=80)
    result = apprenticeship(mdp, mu_e, config, seed=0, progress=False)

    assert result.converged and result.margins[-1] <= epsilon
    assert result.mixture_distance <= epsilon
    assert np.all(np.diff(result.margins) <= 1e-6)  # each step can only shrink the margin
    assert np.all(result.gains >= -1e-8)  # an exact RL step beats the expert under its w
    n = len(result.policies)
    assert result.features.shape == (n, 25) and result.weights.shape == (n, 25)
    assert result.margins.shape == (n,) and result.mixture_weights.shape == (n,)
    np.testing.assert_allclose(
        result.features, [_exact_mu(mdp, p.table) for p in result.policies], atol=1e-9
    )
    v_expert = _value(mdp, expert.table)
    assert abs(_mixture_value(mdp, result) - v_expert) <= W_STAR_NORM * epsilon
    assert _value(mdp, result.best_policy.table) == pytest.approx(v_expert, abs=1e-3)
    # the stationary policy with the mixture's occupancy has the mixture's mu
    assert result.stationary_policy is not None
    np.testing.assert_allclose(
        _exact_mu(mdp, result.stationary_policy.table), result.mixture_features, atol=1e-8
    )


@pytest.mark.parametrize("method", ["projection", "max-margin"])
def test_grid_world_from_monte_carlo_demos(method):
    """mu_E estimated from 200 demos of the optimal policy in a slippery world (slip 0.2, start
    (0, 0), horizon 60 so the truncated tail is < 0.02): both methods reach epsilon = 0.1 of the
    estimate; the mixture's true value is within ||w*|| (epsilon + ||mu_hat - mu_E||) of the
    expert's and the best single policy within 0.01."""
    config = GRID.replace(start=(0, 0), slip=0.2, horizon=60)
    mdp = config.mdp()
    env = gym.make("apprentice/GridWorld-v0", config=config)
    expert = optimal_policy(mdp)
    demos = Dataset.from_trajectories(collect(expert, env, n_episodes=200, seed=0), env=env)
    epsilon = 0.1
    cfg = ApprenticeshipConfig(method=method, epsilon=epsilon, max_iterations=100)
    result = apprenticeship(env, demos, cfg, seed=0, progress=False)

    mu_hat = empirical_feature_expectations(demos, mdp.discount, lambda s: mdp.features[s])
    np.testing.assert_allclose(result.expert_features, mu_hat)
    assert result.converged and result.mixture_distance <= epsilon
    noise = float(np.linalg.norm(mu_hat - _exact_mu(mdp, expert.table)))
    v_expert = _value(mdp, expert.table)
    assert abs(_mixture_value(mdp, result) - v_expert) <= W_STAR_NORM * (epsilon + noise)
    assert _value(mdp, result.best_policy.table) == pytest.approx(v_expert, abs=0.01)


def test_grid_world_goal_distance_features_match_mu():
    """With 3 goal-distance features both methods match mu_E; as the goal reward is not linear in
    them, nothing is claimed of the value."""
    mdp = GRID.replace(features="goal-distance").mdp()
    mu_e = _exact_mu(mdp, optimal_policy(mdp).table)
    for method in ("projection", "max-margin"):
        cfg = ApprenticeshipConfig(method=method, epsilon=0.01, max_iterations=30)
        result = apprenticeship(mdp, mu_e, cfg, progress=False)
        assert result.converged and result.mixture_distance <= 0.01


def test_same_seed_same_result_and_callback():
    mdp = GRID.mdp()
    mu_e = _exact_mu(mdp, optimal_policy(mdp).table)
    seen: list[Iteration] = []
    cfg = ApprenticeshipConfig(method="max-margin", epsilon=0.05)
    a = apprenticeship(mdp, mu_e, cfg, seed=4, progress=False, callback=seen.append)
    b = apprenticeship(mdp, mu_e, cfg, seed=4, progress=False)
    for name in ("features", "weights", "margins", "mixture_weights"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert [s.index for s in seen] == list(range(1, len(a.policies)))
    assert [s.margin for s in seen] == a.margins[:-1].tolist()
    np.testing.assert_array_equal(seen[-1].features, a.features[-1])
    np.testing.assert_allclose([s.gain for s in seen], a.gains)
    # returning False stops after the first RL step
    stopped = apprenticeship(mdp, mu_e, cfg, progress=False, callback=lambda it: False)
    assert len(stopped.policies) == 2 and not stopped.converged
    assert stopped.weights.shape == (2, 25) and stopped.margins.shape == (2,)


def test_not_converged_stops_at_max_iterations():
    mdp = GRID.mdp()
    mu_e = _exact_mu(mdp, optimal_policy(mdp).table)
    cfg = ApprenticeshipConfig(method="projection", epsilon=1e-6, max_iterations=3)
    result = apprenticeship(mdp, mu_e, cfg, progress=False)
    assert not result.converged
    assert len(result.policies) == 4 and len(result.margins) == 4  # final margin after pi_3


# -- the mixed policy -------------------------------------------------------------------------


def test_episode_mixture_draws_one_policy_per_episode():
    config = GRID.replace(horizon=6)
    env = gym.make("apprentice/GridWorld-v0", config=config)
    up, down = np.zeros((25, 4)), np.zeros((25, 4))
    up[:, 0], down[:, 1] = 1.0, 1.0
    mixture = EpisodeMixture([TabularPolicy(up), TabularPolicy(down)], [0.3, 0.7])
    episodes = mixture.collect(env, 200, seed=5)
    which = mixture.assignments(200, seed=5)
    assert len(episodes) == 200
    for component, traj in zip(which, episodes, strict=True):
        assert np.all(traj.actions == component)  # up is action 0, down action 1
    assert abs(float(np.mean(which == 0)) - 0.3) < 0.1
    repeat = mixture.collect(env, 200, seed=5)
    assert all(a == b for a, b in zip(episodes, repeat, strict=True))
    with pytest.raises(UserError, match="weights"):
        EpisodeMixture([TabularPolicy(up)], [0.5, 0.5])
    with pytest.raises(UserError, match="non-negative"):
        EpisodeMixture([TabularPolicy(up), TabularPolicy(down)], [-1.0, 2.0])


def test_stationary_mixture_has_the_mixture_feature_expectations():
    mdp = GRID.replace(slip=0.1).mdp()
    rng = np.random.default_rng(0)
    tables = [rng.dirichlet(np.ones(4), size=25) for _ in range(3)]
    lam = np.array([0.2, 0.5, 0.3])
    mixed = stationary_mixture(mdp, [TabularPolicy(t) for t in tables], lam)
    expected = lam @ np.stack([_exact_mu(mdp, t) for t in tables])
    np.testing.assert_allclose(_exact_mu(mdp, mixed.table), expected, atol=1e-9)


# -- the reward -------------------------------------------------------------------------------


def test_saved_tabular_reward_loads_and_gives_the_same_rewards(tmp_path):
    mdp = GRID.mdp()
    mu_e = _exact_mu(mdp, optimal_policy(mdp).table)
    result = apprenticeship(mdp, mu_e, ApprenticeshipConfig(epsilon=0.5), progress=False)
    reward = result.reward
    assert isinstance(reward, TableReward) and reward.source == "apprenticeship"
    w = result.weights[result.best_index - 1]
    np.testing.assert_allclose(reward.table, mdp.features @ w / np.linalg.norm(w))
    # the recovered reward's optimal policy is the best single policy
    np.testing.assert_array_equal(optimal_policy(mdp, reward.table).table, result.best_policy.table)
    loaded = load_reward(reward.save(tmp_path / "reward"))
    states = np.arange(25)
    np.testing.assert_array_equal(
        loaded(states, states, states, states), reward(states, states, states, states)
    )
    with pytest.raises(UserError, match="states must be in"):
        loaded.values(np.array([25]))
    with pytest.raises(UserError, match="already exists"):
        reward.save(tmp_path / "reward")


def test_bad_input_is_refused():
    mdp = GRID.mdp()
    with pytest.raises(UserError, match="shape"):
        apprenticeship(mdp, np.zeros(3), progress=False)
    with pytest.raises(UserError, match="flat Box"):
        apprenticeship("FrozenLake-v1", np.zeros(16), progress=False)
    car = "apprentice/SensorCar-v0"
    with pytest.raises(UserError, match="differs from the learner's gamma"):
        apprenticeship(
            car, np.zeros(8), ApprenticeshipConfig(discount=0.9), learner=PPOConfig(gamma=0.99)
        )
    with pytest.raises(UserError, match="fresh learner"):
        apprenticeship(car, np.zeros(8), learner=PPO(PPOConfig()), progress=False)
    with pytest.raises(UserError, match="learner config"):
        apprenticeship(car, np.zeros(8), learner=42, progress=False)
    with pytest.raises(UserError, match="not a Learner"):
        apprenticeship(car, np.zeros(8), learner=lambda seed: 42, progress=False)
    with pytest.raises(UserError, match="differs from the learner's gamma"):
        apprenticeship(
            car,
            np.zeros(8),
            ApprenticeshipConfig(discount=0.9),
            learner=lambda seed: DQN(DQNConfig(gamma=0.99), seed=seed),
        )
    # a setting that cannot be honoured is refused before any work, in one line
    with gym.make(car) as env, pytest.raises(UserError, match="give the id") as caught:
        apprenticeship(env, np.zeros(8), env_kwargs={"max_episode_steps": 3})
    assert "\n" not in str(caught.value)
    with pytest.raises(UserError, match="known dynamics, so every RL step is exact"):
        apprenticeship(mdp, np.zeros(25), learner=PPOConfig(n_envs=2))
    with pytest.raises(UserError, match="GridWorldConfig: unknown field"):
        apprenticeship("apprentice/GridWorld-v0", np.zeros(25), env_kwargs={"sise": 3})


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"method": "newton"}, "method"),
        ({"epsilon": 0.0}, "epsilon"),
        ({"max_iterations": 0}, "max_iterations"),
        ({"rl_steps": 0}, "rl_steps"),
        ({"mc_episodes": 1.5}, "mc_episodes"),
        ({"discount": 1.0}, "discount"),
        ({"learner": "sarsa"}, "learner"),
    ],
)
def test_config_errors_name_the_field(fields, match):
    with pytest.raises(UserError, match=f"ApprenticeshipConfig.{match}"):
        ApprenticeshipConfig(**fields)


# -- the Monte Carlo path on SensorCar --------------------------------------------------------


def test_the_worlds_settings_make_every_env_of_a_sampled_run(apprenticeship_envs):
    """``env_kwargs`` reach the RL steps' envs and the rollouts': a car world of 3 steps."""
    car, short = "apprentice/SensorCar-v0", {"max_episode_steps": 3}
    with gym.make(car, **short) as env:
        scripted = resolve_expert("scripted:sensor-car", env.observation_space, env.action_space)
        demos = collect(scripted, env, n_episodes=2, seed=0, deterministic=True)
    learner = PPOConfig(n_envs=2, n_steps=8, batch_size=16, n_epochs=1, gamma=0.99)
    cfg = ApprenticeshipConfig(max_iterations=2, rl_steps=16, mc_episodes=2)
    run = apprenticeship(car, demos, cfg, learner=learner, env_kwargs=short, progress=False)
    # the world read for dynamics, the rollouts' env and the RL steps' vector env
    made = apprenticeship_envs
    assert len(made) == 3 and all(kw["max_episode_steps"] == 3 for kw in made)
    most = sum(0.99**t for t in range(4))  # 4 observations an episode at most, phi in [0, 1]
    assert run.features.shape == (3, len(FEATURES)) and (run.features <= most + 1e-9).all()
    assert run.learner == learner  # the RL steps' learners were of the config given
    whole = apprenticeship(car, demos, cfg, learner=learner, progress=False)
    assert whole.features[0].max() > most  # the 1,000-step world's random policy drives on


def test_sensor_car_monte_carlo_path_end_to_end(tmp_path):
    """Tiny RL steps: not a learning test (the benchmark is), but every piece runs and agrees."""
    car = "apprentice/SensorCar-v0"
    env = gym.make(car)
    scripted = resolve_expert("scripted:sensor-car", env.observation_space, env.action_space)
    demos = collect(scripted, env, n_episodes=2, seed=0, deterministic=True)
    learner = PPOConfig(n_envs=2, n_steps=64, batch_size=64, n_epochs=2, gamma=0.99)
    cfg = ApprenticeshipConfig(max_iterations=2, rl_steps=128, mc_episodes=1)
    runs = [apprenticeship(car, demos, cfg, learner=learner, seed=1, progress=False) for _ in "ab"]
    result = runs[0]
    k, n = len(FEATURES), len(result.policies)
    assert n == 3 and result.features.shape == (n, k) and result.weights.shape == (n, k)
    assert result.margins.shape == (n,) and result.mixture_weights.shape == (n,)
    assert result.mixture_weights.sum() == pytest.approx(1.0) and result.stationary_policy is None
    np.testing.assert_allclose(result.expert_features, empirical_feature_expectations(demos, 0.99))
    np.testing.assert_allclose(
        result.margins[0], np.linalg.norm(result.expert_features - result.features[0])
    )
    for name in ("features", "weights", "margins", "mixture_weights"):
        np.testing.assert_array_equal(getattr(result, name), getattr(runs[1], name))
    episodes = result.mixture.collect(env, 2, seed=0, deterministic=True)
    assert len(episodes) == 2 and episodes[0].obs.shape[1] == k
    reward = result.reward
    assert isinstance(reward, LinearReward)
    assert np.linalg.norm(reward.weights) == pytest.approx(1.0)
    loaded = load_reward(reward.save(tmp_path / "reward"))
    obs = episodes[0].obs[:-1]
    np.testing.assert_array_equal(loaded.values(obs), obs.astype(np.float64) @ reward.weights)
    np.testing.assert_array_equal(loaded(obs, None, obs, None), reward(obs, None, obs, None))
    with pytest.raises(UserError, match="expected observations of shape"):
        loaded.values(np.zeros((2, 3)))
