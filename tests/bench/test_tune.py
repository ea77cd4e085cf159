"""apprentice tune's pieces without Ray: the search space, a trial's objective, the preset it writes."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from apprentice.bench import tune
from apprentice.errors import UserError
from apprentice.rl import presets


def test_every_search_space_names_fields_of_its_learner() -> None:
    for algo in ("ppo", "dqn", "sac"):
        plan, _ = tune.plan_for(
            tune.TuneArgs(algo=algo, env="CartPole-v1" if algo != "sac" else "Pendulum-v1")
        )
        assert plan.budget > 0 and plan.every > 0
    with pytest.raises(UserError, match="no search space for 'a2c'; it tunes dqn, ppo, sac"):
        tune.plan_for(tune.TuneArgs(algo="a2c", env="CartPole-v1"))


def test_the_target_is_the_tasks_solved_threshold() -> None:
    plan, preset = tune.plan_for(tune.TuneArgs(algo="ppo", env="CartPole-v1"))
    assert plan.target == 475.0  # CartPole-v1's reward_threshold
    assert plan.budget == preset.steps == 100_000
    assert plan.base == preset.settings


def test_the_searchs_first_point_is_the_settings_with_the_users_set_items() -> None:
    args = tune.TuneArgs(algo="ppo", env="CartPole-v1", sets=("learning_rate=0.00123",))
    plan, preset = tune.plan_for(args)
    assert "learning_rate" in tune.search_space("ppo")
    assert preset.settings.get("learning_rate") != 0.00123
    now = tune.current_settings(plan)
    assert now["learning_rate"] == 0.00123  # the search starts from what the user runs now
    assert {k: v for k, v in now.items() if k != "learning_rate"} == {
        k: v for k, v in preset.settings.items() if k != "learning_rate"
    }


def test_a_headline_is_a_measured_figure_with_a_target_of_its_own() -> None:
    args = tune.TuneArgs(algo="ppo", env="CartPole-v1", headline="success_rate")
    with pytest.raises(UserError, match="--headline success_rate: give --target in its units"):
        tune.plan_for(args)  # CartPole's 475 is a return, not a share of games won
    with pytest.raises(UserError, match=r"--headline 'succes_rate': the returns metric measures "):
        tune.plan_for(
            tune.TuneArgs(algo="ppo", env="CartPole-v1", headline="succes_rate", target=1)
        )
    plan, _ = tune.plan_for(tune.TuneArgs(algo="ppo", env="CartPole-v1", headline="median_return"))
    assert plan.headline == "median_return" and plan.target == 475.0


def test_a_trial_stops_at_the_target_and_ranks_by_steps() -> None:
    plan = tune.Plan(
        algo="ppo",
        env="CartPole-v1",
        budget=8192,
        every=1024,
        target=30.0,
        eval_episodes=5,
        base={"n_envs": 4, "n_steps": 64, "batch_size": 64},
    )
    reports: list[dict] = []
    easy = tune.train_trial(plan, {}, seed=0, report=reports.append)
    assert easy["reached"] is not None and easy["env_steps"] < plan.budget  # stopped early
    assert easy["objective"] == -easy["reached"]
    assert reports[-1]["reached"] and reports[-1]["env_steps"] == easy["reached"]
    hard = tune.train_trial(
        tune.Plan(**{**plan.__dict__, "target": 10_000.0, "budget": 2048}), {}, seed=0
    )
    assert hard["reached"] is None and hard["objective"] < -2048  # missed: ranked below budget


def test_the_preset_written_loads_as_a_preset(tmp_path: Path) -> None:
    args = tune.TuneArgs(algo="ppo", env="CartPole-v1", samples=4)
    plan, preset = tune.plan_for(args)
    result = tune.TuneResult(
        folder=tmp_path,
        target=plan.target,
        baseline=[{"reached": 60_000}, {"reached": 50_000}],
        best={"learning_rate": 1e-3, "n_epochs": 5},
        best_runs=[{"reached": 20_000}, {"reached": 30_000}],
        trials=4,
        wall_s=1.0,
    )
    tune._write_preset(tmp_path / "preset.toml", args, plan, preset, result)
    text = (tmp_path / "preset.toml").read_text()
    entry = tomllib.loads(text)["CartPole-v1"]
    loaded = presets._preset("CartPole-v1", "ppo", entry)
    assert loaded.settings["learning_rate"] == 1e-3 and loaded.settings["n_epochs"] == 5
    assert loaded.settings == {**preset.settings, **result.best}  # the rest kept
    assert loaded.measured["steps_to_target"] == 25_000
    assert loaded.measured["command"] == "apprentice tune ppo CartPole-v1 --samples 4"
    assert "the settings before: 55,000 mean" in text
    assert any("25,000 mean" in line for line in result.lines())


def test_one_tuning_run_is_scored_at_every_quarter_by_a_named_figure() -> None:
    args = tune.TuneArgs(
        algo="ppo",
        env="apprentice/PursuitEvasion-v0",
        samples=0,  # no search: the current settings alone
        steps=2048,
        every=512,
        eval_episodes=20,
        headline="success_rate",
        target=1.0,
        sets=("n_envs=8", "n_steps=32", "batch_size=64", "hidden_sizes=16", "n_epochs=1"),
    )
    plan, preset = tune.plan_for(args)
    assert plan.base == preset.settings and plan.sets == args.sets
    run = tune.train_trial(plan, {}, seed=0)
    assert [m[0] for m in run["marks"]] == [512, 1024, 1536, 2048]
    assert all(0.0 <= m[2] <= 1.0 for m in run["marks"])  # shares of games won, not returns
    assert run["marks"][-1][1] <= run["train_s"] and run["reached"] is None
    assert tune._command(args).endswith(
        "--headline success_rate --set n_envs=8 --set "
        "n_steps=32 --set batch_size=64 --set hidden_sizes=16 "
        "--set n_epochs=1"
    )
    tune.plan_for(tune.TuneArgs(algo="a2c", env="CartPole-v1", samples=0))  # needs no space
    with pytest.raises(UserError, match="--samples must be at least 0"):
        tune.plan_for(tune.TuneArgs(algo="ppo", env="CartPole-v1", samples=-1))
