"""Presets by env id: every shipped entry builds its learner's config; how a run's settings are chosen."""

import numpy as np
import pytest
from gymnasium import spaces

from apprentice import registry
from apprentice.config import build_config
from apprentice.envs.vector import fastest_vectorization, limit_fraction, raw_steps_per_second
from apprentice.errors import UserError
from apprentice.rl import presets
from apprentice.runs.expert import choose_preset

ISSUE_TASKS = (
    "CartPole-v1",
    "Acrobot-v1",
    "MountainCar-v0",
    "MountainCarContinuous-v0",
    "Pendulum-v1",
    "LunarLander-v3",
    "Hopper-v5",
    "HalfCheetah-v5",
    "Walker2d-v5",
    "Ant-v5",
    "apprentice/PursuitEvasion-v0",
    "apprentice/SensorCar-v0",
)


def every_entry():
    for algo in presets.ALGOS:
        for key, entry in presets.table(algo).items():
            yield algo, key, entry


@pytest.mark.parametrize(("algo", "key", "entry"), list(every_entry()), ids=lambda v: str(v)[:30])
def test_every_shipped_entry_builds_its_config(algo, key, entry):
    config_class = registry.learner(algo).config_class
    built = build_config(
        config_class,
        presets.Preset(
            name="x", algo=algo, steps=1, settings=dict(entry.get("config", {}))
        ).overrides(),
    )
    for field, value in entry.get("config", {}).items():
        got = getattr(built, field)
        assert (list(got) if isinstance(got, tuple) else got) == value, field
    assert entry["source"]
    if key == "default":
        assert entry["min_steps"] <= entry["max_steps"]
    else:
        assert entry["steps"] > 0


def test_every_task_of_the_issue_has_a_preset_and_one_default_learner():
    tasks = presets.tasks()
    for env_id in ISSUE_TASKS:
        assert env_id in tasks, env_id
    for env_id in tasks:
        best = [a for a in presets.ALGOS if presets.table(a).get(env_id, {}).get("best")]
        assert len(best) == 1, (env_id, best)
        assert presets.tasks()[env_id][0] == best[0]


def test_resolve_picks_the_best_learner_then_the_asked_one_then_safe_defaults():
    box, discrete = spaces.Box(-2, 2, (1,), np.float32), spaces.Discrete(3)
    best = presets.resolve("LunarLander-v3", None, "auto", action_space=discrete, horizon=1000)
    assert (best.name, best.algo, best.steps) == ("LunarLander-v3/ppo", "ppo", 1_000_000)
    assert "gamma=0.999" in best.overrides() and "rl-zoo" in best.line()
    asked = presets.resolve("LunarLander-v3", "dqn", "auto", action_space=discrete, horizon=1000)
    assert asked.name == "LunarLander-v3/dqn"
    # a learner with no preset for the task: its safe defaults
    other = presets.resolve("LunarLander-v3", "a2c", "auto", action_space=discrete, horizon=1000)
    assert other.name == "default/a2c" and other.settings == {}
    # a task with none: SAC for bounded Box actions, PPO for the rest
    new_box = presets.resolve("Mine-v0", None, "auto", action_space=box, horizon=200)
    assert (new_box.algo, new_box.steps) == ("sac", 60_000)
    new_discrete = presets.resolve("Mine-v0", None, "auto", action_space=discrete, horizon=None)
    assert new_discrete.algo == "ppo" and new_discrete.settings["normalize_obs"] is True
    assert new_discrete.steps == 1_000_000  # no time limit: 1,000 steps an episode assumed
    unbounded = spaces.Box(-np.inf, np.inf, (2,), np.float32)
    assert (
        presets.resolve("Mine-v0", None, "auto", action_space=unbounded, horizon=10).algo == "ppo"
    )
    none = presets.resolve("LunarLander-v3", None, "none", action_space=discrete, horizon=1000)
    assert none.name == "default/ppo" and none.settings["n_steps"] == 256  # as for a new task
    with pytest.raises(UserError, match="--preset 'fast'.*auto.*none"):
        presets.resolve("LunarLander-v3", None, "fast", action_space=discrete, horizon=1000)


def test_a_measured_score_is_quoted_only_for_the_env_settings_it_was_measured_with():
    game = "apprentice/PursuitEvasion-v0"
    default = choose_preset(game, None, "auto")
    assert default.env_changes == () and "scored 0.582 here" in default.line()
    # train teams' first round: Team Human against chase on the default game, said out loud
    same = choose_preset(game, None, "auto", {"team": "human", "computer": "chase"})
    assert same.env_changes == () and "scored 0.582 here" in same.line()
    for env_kwargs, changes in (
        ({"team": "computer", "human": "evader"}, ("team=computer",)),
        ({"width": 12, "team": "human"}, ("width=12",)),
    ):
        other = choose_preset(game, None, "auto", env_kwargs)
        assert other.env_changes == changes
        line = other.line()
        assert "0.582" not in line
        assert "tuned on the default game for Team Human" in line
        assert f"no score measured for this setting ({', '.join(changes)})" in line
    # any env with a config of its rules: a setting at its own value changes nothing
    car = choose_preset("apprentice/SensorCar-v0", None, "auto", {"speed": 3.0})
    assert car.env_changes == () and "scored 286.1 here" in car.line()
    car = choose_preset("apprentice/SensorCar-v0", None, "auto", {"speed": 4.0})
    assert car.env_changes == ("speed=4.0",) and "286.1" not in car.line()
    # an env without one: every setting given is a change
    pole = choose_preset("CartPole-v1", None, "auto", {"sutton_barto_reward": True})
    assert pole.env_changes == ("sutton_barto_reward=True",)
    line = pole.line()
    assert "scored" not in line and "tuned on the env's defaults, with no score measured" in line


def test_safe_budget_follows_the_horizon_within_bounds():
    assert presets.default_budget("ppo", 500) == 500_000
    assert presets.default_budget("ppo", 10) == 100_000
    assert presets.default_budget("ppo", 5000) == 1_000_000
    assert presets.default_budget("sac", 1000) == 300_000
    assert presets.default_budget("trpo", 200) == 200_000  # no file: 1,000 a step, 100k to 1M


def test_safe_defaults_standardise_vector_observations_only():
    grid = choose_preset("apprentice/GridWorld-v0", None, "auto")  # Discrete observations
    assert grid.algo == "ppo" and "normalize_obs" not in grid.settings
    car = choose_preset("apprentice/SensorCar-v0", None, "auto")
    assert car.name == "apprentice/SensorCar-v0/ppo"
    with pytest.raises(UserError, match="nope.*ppo"):
        choose_preset("CartPole-v1", "nope", "auto")


def test_vectorization_choice():
    assert fastest_vectorization("CartPole-v1", 8).mode == "native"  # Gymnasium's own
    assert fastest_vectorization("Pendulum-v1", 1).mode == "sync"
    assert fastest_vectorization("Pendulum-v1", 4, "async").mode == "async"
    with pytest.raises(UserError, match="--vectorize 'threads'"):
        fastest_vectorization("Pendulum-v1", 4, "threads")
    assert raw_steps_per_second("Pendulum-v1", 0.05) > 1000
    assert limit_fraction(8000.0, 5000.0, 2) == pytest.approx(0.8)


def test_worker_processes_step_the_same_episodes_as_one_process():
    from functools import partial

    import gymnasium as gym

    from apprentice.envs import make
    from apprentice.envs.vector import worker_vector_env, workers_for

    fns = [partial(make, "Pendulum-v1", max_episode_steps=7)] * 4
    pool, sync = worker_vector_env(fns, 2), gym.vector.SyncVectorEnv(fns)
    try:
        np.testing.assert_array_equal(pool.reset(seed=5)[0], sync.reset(seed=5)[0])
        rng = np.random.default_rng(0)
        for _ in range(20):  # episodes end at step 7 and reset themselves (NEXT_STEP)
            a = rng.uniform(-2, 2, (4, 1)).astype(np.float32)
            for x, y in zip(pool.step(a)[:4], sync.step(a)[:4], strict=True):
                np.testing.assert_allclose(x, y, rtol=1e-6)
        assert pool.single_action_space == sync.single_action_space
    finally:
        pool.close(), sync.close()
    with pytest.raises(UserError, match="do not split into 3"):
        worker_vector_env(fns, 3)
    assert workers_for(6) in (1, 2, 3, 6) and 6 % workers_for(6) == 0
