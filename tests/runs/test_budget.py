"""Budgets: ``--time`` and ``--target`` stop, save and report; the expected wall time is printed."""

from __future__ import annotations

from pathlib import Path

import pytest

from apprentice.errors import UserError
from apprentice.runs import budget
from apprentice.runs.budget import Budget, Watch, parse_duration
from cli_helpers import assert_user_error, collect, ok, read_json, run_cli

TINY_SAC = ("--set", "hidden_sizes=16", "--set", "learning_starts=64", "--set", "batch_size=32")


@pytest.mark.parametrize(
    ("text", "seconds"),
    [("90", 90.0), ("90s", 90.0), ("30m", 1800.0), ("1.5h", 5400.0), ("1h30m", 5400.0)],
)
def test_durations(text: str, seconds: float) -> None:
    assert parse_duration(text) == seconds


@pytest.mark.parametrize("text", ["", "5x", "m", "-3", "0", "1h-2m", "inf"])
def test_bad_durations_are_user_errors(text: str) -> None:
    with pytest.raises(UserError, match="--time"):
        parse_duration(text)


def test_expert_time_limit_stops_saves_reports_and_resumes(tmp_path: Path) -> None:
    run = tmp_path / "run"
    base = ["expert", "train", "Pendulum-v1", "--algo", "sac", "--out", run, *TINY_SAC]
    ok(run_cli(*base, "--steps", "100000", "--time", "2s", "--eval-episodes", "2", cwd=tmp_path))
    done = read_json(run / "train.json")
    assert done["figures"]["stopped"] == "time" and done["figures"]["time_limit_s"] == 2.0
    assert 64 < done["env_steps"] < 100_000 and done["train_s"] < 30
    assert (run / "policy" / "config.json").is_file()
    saved = read_json(run / "checkpoint" / "learner.json")
    assert saved["env_steps"] == done["env_steps"] and saved["span"] == [0, 100_000]
    # the stopped run resumes; this time the target ends it at its first evaluation
    resume = ["expert", "train", "Pendulum-v1", "--out", run, "--resume", "--eval-episodes", "2"]
    ok(run_cli(*resume, "--target", "-1e9", "--eval-every", "200", cwd=tmp_path))
    again = read_json(run / "train.json")
    assert again["figures"]["stopped"] == "target"
    (first,) = again["figures"]["target_evaluations"]
    assert first["env_steps"] == again["env_steps"] <= done["env_steps"] + 200 + 8


def test_a_reached_budget_says_so(tmp_path: Path) -> None:
    run = tmp_path / "run"
    args = ["expert", "train", "Pendulum-v1", "--algo", "sac", "--steps", "96", "--out", run]
    ok(run_cli(*args, *TINY_SAC, "--time", "1h", "--eval-episodes", "1", cwd=tmp_path))
    done = read_json(run / "train.json")
    assert done["figures"]["stopped"] == "budget" and done["env_steps"] == 96
    resume = ["expert", "train", "Pendulum-v1", "--out", run, "--resume"]
    assert "finished" in assert_user_error(run_cli(*resume, cwd=tmp_path))


def test_imitation_without_a_learner_refuses_a_budget_before_any_work(tmp_path: Path) -> None:
    ok(collect(tmp_path, tmp_path / "d", episodes=1))
    train = ["train", "bc", "CartPole-v1", "--demos", tmp_path / "d", "--out", tmp_path / "bc"]
    # bc has no --time option at all; the Python call refuses it with the reason
    assert "--time" in assert_user_error(run_cli(*train, "--time", "1m", cwd=tmp_path))
    from apprentice.runs.imitation import ImitationArgs, train_imitation

    args = ImitationArgs(algo="bc", env="CartPole-v1", demos=str(tmp_path / "d"))
    with pytest.raises(UserError, match="has none"):
        train_imitation(args, tmp_path / "bc2", budget=Budget(time_s=60.0))
    assert not (tmp_path / "bc2").exists()


def test_gail_stops_on_the_clock(tmp_path: Path) -> None:
    ok(collect(tmp_path, tmp_path / "d", episodes=1))
    out = tmp_path / "gail"
    train = ["train", "gail", "CartPole-v1", "--demos", tmp_path / "d", "--out", out]
    ok(run_cli(*train, "--steps", "200000", "--time", "3s", "--eval-episodes", "1", cwd=tmp_path))
    done = read_json(out / "train.json")
    assert done["figures"]["stopped"] == "time" and done["env_steps"] < 200_000
    assert "stopped by --time 3 s" in done["headline"]


def test_the_expected_wall_time_is_printed_once(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(budget, "ESTIMATE_FROM_S", 0.0)
    monkeypatch.setattr(budget, "ESTIMATE_AFTER_S", 0.0)

    class Fake:
        env_steps, span = 0, (0, 1000)

    watch = Watch(Budget(time_s=1e-9), 1000)
    watch.start(0)
    fake = Fake()
    watch(fake, {})  # type: ignore[arg-type]  # the first reading
    fake.env_steps = 100
    with pytest.warns(UserWarning, match=r"expected wall time .* for 1,000 env steps.*--time"):
        assert watch(fake, {}) is False  # type: ignore[arg-type]
    assert watch.expected_s is not None and watch.stopped == "time"
