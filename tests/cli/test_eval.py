"""``apprentice eval`` (:mod:`apprentice.cli.eval`): returns, normalized scores, and the driving
and highway metrics of demonstrations collected and policies trained on those tasks.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from cli_helpers import (
    assert_user_error,
    collect_merge,
    ok,
    read_json,
    run_cli,
    table_value,
    train_feature_maxent,
)


def test_eval_scripted_expert(tmp_path: Path) -> None:
    proc = ok(
        run_cli(
            "eval",
            "scripted:cartpole",
            "CartPole-v1",
            "--episodes",
            "8",
            "--json",
            "out.json",
            cwd=tmp_path,
        )
    )
    assert table_value(proc.stdout, "mean_return") == "500.0"
    assert table_value(proc.stdout, "episodes") == "8"
    result = read_json(tmp_path / "out.json")
    assert result["mean_return"] == 500.0
    assert result["n_episodes"] == 8
    assert result["returns"] == [500.0] * 8
    assert result["normalized"] is None
    assert result["references"] is None
    assert result["policy"] == "scripted:cartpole"
    assert result["env"] == "CartPole-v1"


@pytest.mark.parametrize(
    "game",
    [{"width": 12}, {"width": 10, "height": 9, "n_humans": 2}],
    ids=["wider", "larger-with-two-humans"],  # the second changes the observation's shape
)
def test_eval_scripted_evader_in_a_larger_game_plays_as_in_train_teams(
    tmp_path: Path, game: dict[str, int]
) -> None:
    from apprentice.envs.pursuit import PursuitConfig
    from apprentice.envs.pursuit.envs import EVAL_SEED, play_games

    games = 40
    env_set = [arg for key, value in game.items() for arg in ("--env-set", f"{key}={value}")]
    ok(
        run_cli(
            *("eval", "scripted:pursuit-evader", "apprentice/PursuitEvasion-v0", *env_set),
            *("--episodes", games, "--envs", games, "--seed", EVAL_SEED, "--json", "out.json"),
            cwd=tmp_path,
        )
    )
    result = read_json(tmp_path / "out.json")
    # train teams' win-rate matrix plays the evader against chase with play_games: one game per
    # copy, game i reset with seed EVAL_SEED + i, as this eval does
    in_teams = play_games(PursuitConfig(**game), "evader", "chase", games).mean()
    assert result["n_episodes"] == games
    assert result["success_rate"] == pytest.approx(in_teams)
    assert 0.0 < in_teams < 1.0  # a real game, not one decided at the start


def test_eval_normalized_with_expert(tmp_path: Path) -> None:
    ok(
        run_cli(
            "eval",
            "scripted:cartpole",
            "CartPole-v1",
            "--episodes",
            "8",
            "--expert",
            "scripted:cartpole",
            "--json",
            "out.json",
            cwd=tmp_path,
        )
    )
    result = read_json(tmp_path / "out.json")
    refs = result["references"]
    assert set(refs) == {"random", "expert"}
    assert refs["expert"] == 500.0
    assert refs["random"] < 100.0  # a random CartPole policy lasts ~20 steps
    assert result["normalized"] == pytest.approx(1.0, abs=1e-9)


def test_eval_normalized_with_reference_returns(tmp_path: Path) -> None:
    ok(
        run_cli(
            "eval",
            "random",
            "CartPole-v1",
            "--episodes",
            "8",
            "--random-return",
            "20",
            "--expert-return",
            "500",
            "--json",
            "out.json",
            cwd=tmp_path,
        )
    )
    result = read_json(tmp_path / "out.json")
    assert result["references"] == {"random": 20.0, "expert": 500.0}
    assert result["n_episodes"] == 8
    assert result["mean_return"] == pytest.approx(sum(result["returns"]) / 8)
    assert result["normalized"] == pytest.approx((result["mean_return"] - 20.0) / 480.0)
    assert math.isfinite(result["normalized"])


# --- lane following: collect with the simulator expert, driving metrics, paths, a GIF --------


def test_lane_following_collect_eval_driving_plot_and_render(tmp_path: Path) -> None:
    lane = "apprentice/LaneFollowing-v0"
    proc = ok(
        run_cli(
            "demos",
            "collect",
            lane,
            "--expert",
            "scripted:pure-pursuit",
            "--out",
            tmp_path / "d",
            "--episodes",
            "2",
            "--envs",
            "2",
            "--env-set",
            "seconds=0.5",
            cwd=tmp_path,
        )
    )
    assert "saved 2 episodes (50 steps" in proc.stdout
    ok(
        run_cli(
            "train",
            "bc",
            lane,
            "--demos",
            tmp_path / "d",
            "--out",
            tmp_path / "bc",
            "--preset",
            "lane-following",
            "--set",
            "epochs=2",
            "--eval-episodes",
            "1",
            cwd=tmp_path,
        )
    )
    trained = read_json(tmp_path / "bc" / "train.json")
    assert trained["config"]["learning_rate"] == 1e-3  # the preset's
    assert trained["config"]["epochs"] == 2  # --set wins over the preset
    ok(
        run_cli(
            "eval",
            "scripted:pure-pursuit",
            lane,
            "--metrics",
            "driving",
            "--episodes",
            "2",
            "--env-set",
            "tracks=eval",
            "--env-set",
            "seconds=1",
            "--plot",
            tmp_path / "p.png",
            "--render",
            tmp_path / "r.gif",
            "--json",
            tmp_path / "e.json",
            cwd=tmp_path,
        )
    )
    data = read_json(tmp_path / "e.json")
    assert len(data["episodes"]) == 2 and data["episodes"][0]["track"] >= 1_000_000
    assert data["median"]["survival_time"] == pytest.approx(1.0)
    assert data["median"]["infractions"] == 0.0 and data["median"]["distance"] > 1.0
    assert (tmp_path / "p.png").stat().st_size > 0 and (tmp_path / "r.gif").stat().st_size > 0


# --- highway: merge-v0 with the idm-mobil expert ---------------------------------------------


def test_highway_merge_collect_and_eval_metrics(tmp_path: Path) -> None:
    proc = collect_merge(tmp_path)
    assert "saved 2 episodes" in proc.stdout
    ok(
        run_cli(
            "eval",
            "scripted:idm-mobil",
            "merge-v0",
            "--metrics",
            "highway",
            "--episodes",
            "3",
            "--json",
            tmp_path / "h.json",
            cwd=tmp_path,
        )
    )
    data = read_json(tmp_path / "h.json")
    assert data["summary"]["collision_rate"] == 0.0 and data["summary"]["merge_rate"] == 1.0
    assert len(data["episodes"]) == 3
    # feature MaxEnt IRL needs the features recorded with the demonstrations
    line = assert_user_error(train_feature_maxent(tmp_path))
    assert "info['features']" in line and "--features" in line
