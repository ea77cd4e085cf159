"""``apprentice train maxent|deep-maxent|gcl|apprenticeship|neat-irl``.

Budgets are small: these tests check what the commands write, load and refuse; how well each
algorithm learns is tested in its own test file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cli_helpers import assert_user_error, collect, ok, read_json, run_cli

GRID = "apprentice/GridWorld-v0"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("irl")


def _collected(workdir: Path, name: str, env: str, expert: str, *options: str) -> Path:
    """``apprentice demos collect ENV --expert EXPERT OPTIONS`` into ``workdir / name``."""
    folder = workdir / name
    ok(
        run_cli(
            *("demos", "collect", env, "--expert", expert, *options, "--out", folder),
            cwd=workdir,
        )
    )
    return folder


@pytest.fixture(scope="module")
def grid_demos(workdir: Path) -> Path:
    """20 episodes of the default grid world's optimal planner."""
    return _collected(
        workdir, "grid-demos", GRID, "scripted:gridworld", "--episodes", "20", "--seed", "0"
    )


def test_maxent_writes_reward_policy_plots_and_evd(workdir: Path, grid_demos: Path) -> None:
    out = workdir / "maxent"
    proc = ok(
        run_cli(
            *("train", "maxent", GRID, "--demos", grid_demos, "--out", out),
            *("--eval-episodes", "10", "--json", workdir / "maxent.json"),
            cwd=workdir,
        )
    )
    assert "EVD" in proc.stdout
    summary = read_json(out / "train.json")
    assert summary["figures"]["evd"] <= 0.05 * summary["figures"]["optimal_value"]
    assert summary["figures"]["evd_history"][0]["evd"] > summary["figures"]["evd"]
    assert summary["eval"]["normalized"] >= 0.9
    for name in ("reward.png", "curve.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert read_json(workdir / "maxent.json")["figures"]["evd"] == summary["figures"]["evd"]
    # the reward loads and trains any learner: here PPO, briefly, through expert train
    ok(
        run_cli(
            *("expert", "train", GRID, "--reward", out / "reward", "--out", workdir / "ppo"),
            *("--steps", "20000", "--eval-episodes", "5", "-q"),
            cwd=workdir,
        )
    )
    from apprentice.rewards import load_reward

    reward = load_reward(out / "reward")
    obs = np.arange(25)
    assert reward(obs, obs, obs, np.zeros(25, bool)).shape == (25,)


def test_deep_maxent_over_coordinates(workdir: Path, grid_demos: Path) -> None:
    out = workdir / "deep"
    ok(
        run_cli(
            *("train", "deep-maxent", GRID, "--demos", grid_demos, "--out", out),
            *("--set", "inputs=coords", "--set", "iterations=100", "--eval-episodes", "3"),
            cwd=workdir,
        )
    )
    summary = read_json(out / "train.json")
    assert summary["config"]["inputs"] == "coords" and summary["figures"]["iterations"] == 100


def test_gcl_on_cartpole_runs_and_saves_its_reward(workdir: Path) -> None:
    demos = workdir / "cartpole"
    ok(collect(workdir, demos, episodes=1))
    out = workdir / "gcl"
    ok(
        run_cli(
            *("train", "gcl", "CartPole-v1", "--demos", demos, "--out", out),
            *("--steps", "4096", "--eval-episodes", "2"),
            cwd=workdir,
        )
    )
    assert (out / "reward" / "model.safetensors").is_file()
    assert read_json(out / "reward" / "config.json")["source"] == "gcl"


def test_tabular_irl_refuses_an_env_without_known_dynamics(workdir: Path) -> None:
    demos = workdir / "cp"
    ok(collect(workdir, demos, episodes=1))
    line = assert_user_error(
        run_cli(
            *("train", "maxent", "CartPole-v1", "--demos", demos, "--out", workdir / "bad"),
            cwd=workdir,
        )
    )
    assert "no known dynamics" in line
    assert not (workdir / "bad").exists()


def test_irl_refuses_demos_of_another_world(workdir: Path, grid_demos: Path) -> None:
    line = assert_user_error(
        run_cli(
            *("train", "maxent", "apprentice/ObjectWorld-v0", "--demos", grid_demos),
            *("--out", workdir / "bad2"),
            cwd=workdir,
        )
    )
    assert "does not match the demonstrations" in line


@pytest.mark.parametrize("method", ["projection", "max-margin"])
def test_apprenticeship_on_the_grid_matches_the_experts_features(
    workdir: Path, grid_demos: Path, method: str
) -> None:
    out = workdir / f"app-{method}"
    ok(
        run_cli(
            *("train", "apprenticeship", GRID, "--demos", grid_demos, "--out", out),
            *("--set", f"method={method}", "--eval-episodes", "10"),
            cwd=workdir,
        )
    )
    summary = read_json(out / "train.json")
    margins = summary["figures"]["margins"]
    assert margins[-1] < 0.1 * margins[0]
    assert summary["figures"]["saved_policy"] == "stationary mixture"
    assert summary["eval"]["normalized"] >= 0.9
    assert (out / "curve.png").is_file() and (out / "reward.png").is_file()
    from apprentice.nn import load_policy

    policy = load_policy(out / "policy")
    assert policy.act(np.arange(25), deterministic=True).shape == (25,)


CAR = "apprentice/SensorCar-v0"
TINY_RL = (
    *("--set", "rl_steps=32", "--set", "max_iterations=1", "--set", "mc_episodes=1"),
    *("--eval-episodes", "2"),
)


@pytest.fixture(scope="module")
def car_demos(workdir: Path) -> Path:
    """One 20-step episode of the scripted car."""
    return _collected(
        workdir,
        "car-demos",
        CAR,
        "scripted:sensor-car",
        "--episodes",
        "1",
        "--env-set",
        "max_episode_steps=20",
    )


def test_apprenticeship_on_the_car_takes_the_worlds_and_its_learners_settings(
    workdir: Path, car_demos: Path, apprenticeship_envs: list[dict[str, object]]
) -> None:
    out = workdir / "app-car"
    ok(
        run_cli(
            *("train", "apprenticeship", CAR, "--demos", car_demos, "--out", out),
            *("--env-set", "max_episode_steps=20", *TINY_RL),
            *("--set", "learner.n_envs=2", "--set", "learner.n_steps=16"),
            *("--set", "learner.batch_size=32"),
            cwd=workdir,
        )
    )
    # every env apprenticeship made (the world read, the rollouts', the RL step's) is the one
    # asked for; the RL step's learner has the nested settings
    made = apprenticeship_envs
    assert len(made) == 3 and all(kw["max_episode_steps"] == 20 for kw in made)
    summary = read_json(out / "train.json")
    learner = summary["figures"]["learner"]
    assert learner["algo"] == "ppo" and summary["env_steps"] == 32
    assert (learner["n_envs"], learner["n_steps"], learner["batch_size"]) == (2, 16, 32)


@pytest.mark.parametrize(
    ("world", "given", "message"),
    [
        (CAR, ("--set", "learner.n_env=2"), "PPOConfig has no field 'n_env'"),
        (CAR, ("--set", "learner.n_envs=0"), "n_envs must be positive"),
        (CAR, ("--steps", "100"), "No such option: --steps"),
        (GRID, ("--set", "learner.n_envs=2"), "trains no RL learner on a task observed as"),
    ],
)
def test_apprenticeship_refuses_a_learner_setting_it_cannot_take_in_one_line(
    workdir: Path,
    car_demos: Path,
    grid_demos: Path,
    world: str,
    given: tuple[str, ...],
    message: str,
) -> None:
    demos = car_demos if world == CAR else grid_demos
    out = workdir / "app-bad"
    line = assert_user_error(
        run_cli(
            *("train", "apprenticeship", world, "--demos", demos, "--out", out, *given),
            *TINY_RL,
            cwd=workdir,
        )
    )
    assert message in line
    assert not out.exists()  # refused before the run folder is made


def test_neat_irl_writes_values_reward_and_fitness_curve(workdir: Path) -> None:
    demos = workdir / "grid4"
    ok(
        run_cli(
            *("demos", "collect", GRID, "--expert", "scripted:gridworld"),
            *("--episodes", "4", "--seed", "0", "--out", demos),
            cwd=workdir,
        )
    )
    out = workdir / "neat"
    ok(
        run_cli(
            *("train", "neat-irl", GRID, "--demos", demos, "--out", out),
            *("--set", "features=coords", "--set", "generations=15", "--set", "activations=tanh"),
            *("--eval-episodes", "3"),
            cwd=workdir,
        )
    )
    summary = read_json(out / "train.json")
    assert summary["figures"]["generations"] == 15 and len(summary["figures"]["best_fitness"]) == 15
    assert summary["figures"]["best_fitness"][-1] >= summary["figures"]["best_fitness"][0]
    assert 0.0 <= summary["figures"]["expert_agreement"] <= 1.0
    assert (out / "curve.png").is_file() and (out / "reward.png").is_file()
