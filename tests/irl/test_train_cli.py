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


@pytest.fixture(scope="module")
def grid_demos(workdir: Path) -> Path:
    """20 episodes of the default grid world's optimal planner."""
    folder = workdir / "grid-demos"
    ok(
        run_cli(
            *("demos", "collect", GRID, "--expert", "scripted:gridworld"),
            *("--episodes", "20", "--seed", "0", "--out", folder),
            cwd=workdir,
        )
    )
    return folder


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
