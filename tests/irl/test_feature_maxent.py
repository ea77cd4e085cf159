"""Feature-based MaxEnt IRL: the gradient and feature counts against hand values, the
FeatureReward wrapper, learning a demonstrator's preference that the env's own reward contradicts,
the same seed giving the same run, errors on bad input, and the pieces on highway-env's merge-v0."""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from apprentice.data import Dataset, Trajectory, collect
from apprentice.errors import UserError
from apprentice.il import BCConfig
from apprentice.irl import FeatureMaxEntConfig, feature_maxent, maxent_gradient
from apprentice.nn.policy import FunctionPolicy
from apprentice.rewards import load_reward
from apprentice.rewards.features import (
    FEATURES_KEY,
    FeatureReward,
    LinearFeatureReward,
    env_features,
    feature_counts,
)
from apprentice.rl import PPOConfig

CORRIDOR = "apprentice-test/Corridor-v0"


class Corridor(gym.Env[np.ndarray, np.int64]):
    """Cells 0..6, start in 3, actions left (0) and right (1), 12 steps; the env pays for cell 6."""

    observation_space = spaces.Box(0.0, 1.0, (7,), np.float32)
    action_space = spaces.Discrete(2)

    def _obs(self) -> np.ndarray:
        obs = np.zeros(7, np.float32)
        obs[self.x] = 1.0
        return obs

    def __init__(self, horizon: int = 12) -> None:
        self.horizon = horizon

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = 3, 0
        return self._obs(), {}

    def step(self, action):
        self.x = int(np.clip(self.x + (1 if int(action) == 1 else -1), 0, 6))
        self.t += 1
        return self._obs(), float(self.x == 6), False, self.t >= self.horizon, {}


def corridor_features(env: gym.Env) -> np.ndarray:
    """At the right end, at the left end, position / 6."""
    x = env.unwrapped.x
    return np.array([x == 6, x == 0, x / 6], dtype=np.float64)


if CORRIDOR not in gym.registry:
    gym.register(CORRIDOR, entry_point=Corridor)

LEARNER = PPOConfig(n_steps=64, batch_size=128, n_epochs=4)
CONFIG = FeatureMaxEntConfig(iterations=8, rl_steps=1024, mc_episodes=8, n_envs=4)


def corridor_demos(action: int, episodes: int = 4) -> Dataset:
    env = FeatureReward(gym.make(CORRIDOR), corridor_features)
    policy = FunctionPolicy(
        lambda obs: np.full(len(obs), action, np.int64), env.observation_space, env.action_space
    )
    trajs = collect(policy, env, n_episodes=episodes, seed=0, deterministic=True, record_infos=True)
    return Dataset.from_trajectories(trajs, env=env, env_id=CORRIDOR)


# -- by hand ------------------------------------------------------------------------------------


def test_maxent_gradient_hand_values():
    grad = maxent_gradient(np.array([1.0, 2.0]), np.array([0.5, 3.0]), np.array([2.0, -1.0]), 0.1)
    np.testing.assert_allclose(grad, [1.0 - 0.5 - 0.2, 2.0 - 3.0 + 0.1])


def test_feature_counts_hand_values():
    def episode(phis):
        n = len(phis)
        infos = [{FEATURES_KEY: np.array(p, float)} for p in phis]
        return Trajectory(
            obs=np.zeros((n + 1, 1)), actions=np.zeros(n, np.int64), infos=infos, terminated=True
        )

    one = episode([[1, 0], [0, 1], [1, 1]])  # 1 + 0.5^2, 0.5 + 0.5^2
    two = episode([[2, 2]])
    np.testing.assert_allclose(feature_counts([one, two], 0.5), [(1.25 + 2) / 2, (0.75 + 2) / 2])
    np.testing.assert_allclose(feature_counts([one], 1.0), [2.0, 2.0])
    bare = Trajectory(obs=np.zeros((2, 1)), actions=np.zeros(1, np.int64), terminated=True)
    with pytest.raises(UserError, match=r"episode 1 has no info\['features'\].*FeatureReward"):
        feature_counts([one, bare], 0.9)
    with pytest.raises(UserError, match="discount"):
        feature_counts([one], 1.5)
    with pytest.raises(UserError, match="no episodes"):
        feature_counts([], 0.9)


# -- the wrapper --------------------------------------------------------------------------------


def test_feature_reward_reports_features_and_pays_the_weighted_sum():
    env = FeatureReward(gym.make(CORRIDOR), corridor_features)
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(info[FEATURES_KEY], [0, 0, 0.5])
    _, reward, *_, info = env.step(1)
    assert reward == 0.0 and "env_reward" not in info  # no weights: the env's reward
    for _ in range(2):
        _, reward, *_, info = env.step(1)
    assert reward == 1.0  # cell 6
    env.set_reward_weights([0.0, 10.0, -2.0])
    _, reward, *_, info = env.step(1)
    np.testing.assert_array_equal(info[FEATURES_KEY], [1, 0, 1])
    assert reward == pytest.approx(-2.0) and info["env_reward"] == 1.0
    with pytest.raises(UserError, match="3 weights for 3 features|finite vector"):
        env.set_reward_weights([np.nan, 0, 0])
    env.set_reward_weights([1.0, 2.0])
    with pytest.raises(UserError, match="2 weights for 3 features"):
        env.step(0)


# -- learning -----------------------------------------------------------------------------------


def test_learns_the_demonstrators_preference_against_the_envs_reward():
    """The demonstrator walks left; the env pays for the right end; the IRL policy walks left."""
    demos = corridor_demos(action=0)
    runs = [
        feature_maxent(
            CORRIDOR,
            demos,
            CONFIG,
            features=corridor_features,
            learner=LEARNER,
            seed=3,
            progress=False,
        )
        for _ in "ab"
    ]
    result = runs[0]
    np.testing.assert_allclose(result.expert_features, feature_counts(demos, LEARNER.gamma))
    assert result.weight_history.shape == result.features.shape == (8, 3)
    np.testing.assert_array_equal(result.weight_history[0], 0.0)  # starts from w = 0
    np.testing.assert_array_equal(result.weights, result.weight_history[-1])
    assert result.gaps[-1] < 0.3 * result.gaps[0]
    left, right = result.weights[1], result.weights[0]
    assert left > 0.5 and left > right
    env = FeatureReward(gym.make(CORRIDOR), corridor_features)
    episodes = collect(
        result.policy, env, n_episodes=5, seed=9, deterministic=True, record_infos=True
    )
    assert all(t.infos[-1][FEATURES_KEY][1] == 1.0 for t in episodes)  # ends at the left end
    assert result.env_returns[-1] == 0.0  # and the env's reward never paid
    for name in ("weight_history", "features", "env_returns"):
        np.testing.assert_array_equal(getattr(result, name), getattr(runs[1], name))


def test_saved_reward_loads_and_pays_the_same(tmp_path):
    demos = corridor_demos(action=0, episodes=1)
    cfg = FeatureMaxEntConfig(iterations=2, rl_steps=256, mc_episodes=1, n_envs=2)
    result = feature_maxent(
        CORRIDOR, demos, cfg, features=corridor_features, learner=LEARNER, progress=False
    )
    reward = result.reward
    assert isinstance(reward, LinearFeatureReward) and reward.source == "feature-maxent"
    np.testing.assert_array_equal(reward.weights, result.weights)
    loaded = load_reward(reward.save(tmp_path / "reward"))
    assert isinstance(loaded, LinearFeatureReward)
    np.testing.assert_array_equal(loaded.weights, reward.weights)
    assert (
        loaded.features == reward.features
        and loaded.observation_space == Corridor.observation_space
    )
    env = loaded.wrapper()(gym.make(CORRIDOR))
    env.reset(seed=0)
    _, paid, *_, info = env.step(0)
    assert paid == pytest.approx(float(reward.weights @ info[FEATURES_KEY]))
    with pytest.raises(UserError, match="already exists"):
        reward.save(tmp_path / "reward")
    local = LinearFeatureReward(
        [1.0], "mod:<lambda>", Corridor.observation_space, Corridor.action_space
    )
    with pytest.raises(UserError, match="cannot be imported again"):
        local.save(tmp_path / "local")


def test_every_env_copy_is_made_with_the_env_settings_and_the_learner_is_the_one_given():
    """``--env-set``: one-step episodes end at cell 2 or 4, so mu_i never reaches an end."""
    demos = corridor_demos(action=0, episodes=1)
    cfg = FeatureMaxEntConfig(iterations=1, rl_steps=64, mc_episodes=4, n_envs=2)
    result = feature_maxent(
        CORRIDOR,
        demos,
        cfg,
        features=corridor_features,
        learner=LEARNER,
        env_kwargs={"horizon": 1},
        progress=False,
    )
    at_right, at_left, position = result.features[0]  # a mean over 4 one-step episodes
    assert at_right == at_left == 0.0 and 2 / 6 - 1e-9 <= position <= 4 / 6 + 1e-9
    assert result.learner.algo == "ppo" and result.learner.n_steps == LEARNER.n_steps


def test_bc_warm_start_clones_the_demonstrations_before_the_first_iteration():
    """With a BC warm start, the first policy already walks to the demonstrated end."""
    demos = corridor_demos(action=0, episodes=2)
    cfg = FeatureMaxEntConfig(iterations=1, rl_steps=64, mc_episodes=4, n_envs=2, bc=BCConfig())
    result = feature_maxent(
        CORRIDOR, demos, cfg, features=corridor_features, learner=LEARNER, progress=False
    )
    assert result.gaps[0] < 0.1 * np.linalg.norm(result.expert_features)


def test_callback_stops_the_run():
    seen = []
    result = feature_maxent(
        CORRIDOR,
        corridor_demos(action=1, episodes=1),
        FeatureMaxEntConfig(iterations=5, rl_steps=256, mc_episodes=1),
        features=corridor_features,
        learner=LEARNER,
        progress=False,
        callback=lambda i, w, mu: seen.append(i) or i < 1,
    )
    assert seen == [0, 1] and len(result.features) == 2


# -- bad input ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"iterations": 0}, "iterations"),
        ({"rl_steps": 1.5}, "rl_steps"),
        ({"learning_rate": 0}, "learning_rate"),
        ({"l2": -1}, "l2"),
        ({"learner": "sarsa"}, "learner"),
        ({"vectorization": "ray"}, "vectorization"),
    ],
)
def test_config_errors_name_the_field(fields, match):
    with pytest.raises(UserError, match=f"FeatureMaxEntConfig.{match}"):
        FeatureMaxEntConfig(**fields)


def test_feature_functions_by_name_or_path():
    from apprentice.envs.highway import driving_features

    assert env_features("driving") is driving_features
    assert env_features("apprentice.envs.highway:driving_features") is driving_features
    for spec, match in (("speed", "give one of driving"), ("nowhere:fn", "cannot import")):
        with pytest.raises(UserError, match=match):
            env_features(spec)


def test_demonstrations_without_features_are_refused():
    env = gym.make(CORRIDOR)
    policy = FunctionPolicy(
        lambda obs: np.zeros(len(obs), np.int64), env.observation_space, env.action_space
    )
    trajs = collect(policy, env, n_episodes=1, seed=0, deterministic=True)
    with pytest.raises(UserError, match="FeatureReward"):
        feature_maxent(CORRIDOR, trajs, CONFIG, features=corridor_features, progress=False)
    with pytest.raises(UserError, match="learner config"):
        feature_maxent(CORRIDOR, trajs, CONFIG, features=corridor_features, learner="ppo")
    with pytest.raises(UserError, match="needs the demos as a Dataset"):
        feature_maxent(
            CORRIDOR, trajs, FeatureMaxEntConfig(bc=BCConfig()), features=corridor_features
        )
    with pytest.raises(UserError, match="features 'nowhere'"):
        feature_maxent(CORRIDOR, trajs, FeatureMaxEntConfig(features="nowhere"))


# -- highway-env --------------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore:.*merge-v0 is out of date")
def test_merge_v0_pieces_run_and_agree():
    """Tiny sizes: not a learning test (the highway-merge suite is), but every piece runs."""
    from apprentice.envs import make_vec
    from apprentice.envs.highway import FEATURE_NAMES, driving_features
    from apprentice.experts import resolve_expert

    wrap = functools.partial(FeatureReward, features=driving_features)
    venv = make_vec("merge-v0", 2, vectorization_mode="sync", wrappers=[wrap])
    expert = resolve_expert(
        "scripted:idm-mobil", venv.single_observation_space, venv.single_action_space
    )
    trajs = collect(expert, venv, n_episodes=2, seed=0, deterministic=True, record_infos=True)
    venv.close()
    demos = Dataset.from_trajectories(trajs, env=venv, env_id="merge-v0")
    mu_e = feature_counts(demos, 0.98)
    assert mu_e.shape == (len(FEATURE_NAMES),)
    assert mu_e[FEATURE_NAMES.index("crashed")] == 0.0  # the expert never crashes
    learner = PPOConfig(n_steps=32, batch_size=64, n_epochs=1)
    cfg = FeatureMaxEntConfig(iterations=2, rl_steps=64, mc_episodes=1, n_envs=2)
    result = feature_maxent("merge-v0", demos, cfg, learner=learner, progress=False)
    assert result.reward.features == "driving" and result.reward.names == FEATURE_NAMES
    assert result.features.shape == (2, len(FEATURE_NAMES))
    np.testing.assert_allclose(
        result.weight_history[1], -0.2 * np.sign(result.features[0] - mu_e), atol=1e-6
    )  # Adam's first step moves each weight by the learning rate, along the gradient's sign
