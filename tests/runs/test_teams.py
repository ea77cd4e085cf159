"""The pursuit game's iterative two-team framework: rounds, resume, the win-rate matrix."""

import json
import types

import numpy as np
import pytest
from safetensors.numpy import load_file

import apprentice  # noqa: F401  (registers the envs)
import apprentice.runs.teams as teams_module
from apprentice.data import Dataset, collect
from apprentice.envs.pursuit import PursuitConfig, PursuitVectorEnv, collaborative
from apprentice.errors import Note, UserError
from apprentice.nn.policy import FunctionPolicy
from apprentice.runs.teams import TeamsArgs, train_teams

TINY = ("n_envs=8", "n_steps=16", "hidden_sizes=16", "n_epochs=1")


def tiny(**changes):
    base = {
        "rounds": 3,
        "steps": 512,
        "eval_games": 40,
        "human_set": TINY,
        "computer_set": TINY,
        "env_kwargs": {"width": 6, "height": 6},
    }
    return TeamsArgs(**{**base, **changes})


def weights(folder):
    return load_file(str(folder / "model.safetensors"))


def same_policies(a, b, rounds):
    for r, team in zip(range(1, rounds + 1), ("human", "computer", "human"), strict=False):
        wa = weights(a / "rounds" / f"{r:02d}-{team}" / "policy")
        wb = weights(b / "rounds" / f"{r:02d}-{team}" / "policy")
        assert wa.keys() == wb.keys()
        for key in wa:
            np.testing.assert_array_equal(wa[key], wb[key])


def test_rounds_alternate_fill_the_matrix_and_an_interrupted_run_resumes_the_same(
    tmp_path, monkeypatch
):
    whole = tmp_path / "whole"
    data = train_teams(tiny(), whole, progress=False)
    assert [r["team"] for r in data["rounds"]] == ["human", "computer", "human"]
    assert data["rounds"][0]["opponent"] == "chase"
    assert data["rounds"][1]["opponent"].endswith("01-human/policy")
    assert data["rounds"][2]["opponent"].endswith("02-computer/policy")
    # evader, H1, H3 against chase, C2: every pair played
    assert len(data["players"]["human"]) == 3 and len(data["players"]["computer"]) == 2
    assert set(data["won"]) == {f"{i},{j}" for i in range(3) for j in range(2)}
    assert all(0.0 <= v <= 1.0 for v in data["won"].values())
    # Team Human's round 3 carried on from round 1's learner (a warm start)
    assert data["rounds"][2]["env_steps"] >= 2 * 512 > data["rounds"][0]["env_steps"]
    assert (whole / "matrix.png").stat().st_size > 1000
    text = (whole / "matrix.md").read_text()
    assert "| evader |" in text and "| H3 |" in text and "C2" in text
    # stopped after round 1, continued with more rounds
    part = tmp_path / "part"
    train_teams(tiny(rounds=1), part, progress=False)
    train_teams(tiny(), part, resume=True, progress=False)
    same_policies(whole, part, 3)
    # killed after round 2 trained, before it was recorded: round 2 is trained again, the same
    killed = tmp_path / "killed"
    calls = {"n": 0}
    real = teams_module._evaluate

    def evaluate_then_die(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(teams_module, "_evaluate", evaluate_then_die)
    with pytest.raises(KeyboardInterrupt):
        train_teams(tiny(), killed, progress=False)
    monkeypatch.setattr(teams_module, "_evaluate", real)
    assert len(json.loads((killed / "teams.json").read_text())["rounds"]) == 1
    train_teams(tiny(), killed, resume=True, progress=False)
    same_policies(whole, killed, 3)
    a = json.loads((whole / "teams.json").read_text())["won"]
    b = json.loads((killed / "teams.json").read_text())["won"]
    assert a == b


def test_fictitious_play_trains_against_every_earlier_policy(tmp_path):
    data = train_teams(tiny(opponent="mixture"), tmp_path / "fp", progress=False)
    assert data["rounds"][1]["opponent"][0] == "evader"
    assert data["rounds"][2]["opponent"][0] == "chase" and len(data["rounds"][2]["opponent"]) == 2


def test_imitation_round_learns_a_team_from_recorded_games(tmp_path):
    # Team Computer learns by BC from recorded games of the collaborative strategy
    config = PursuitConfig(width=6, height=6, team="computer")
    env = PursuitVectorEnv(8, config)
    scripted = FunctionPolicy(
        collaborative(config), env.single_observation_space, env.single_action_space
    )
    games = collect(scripted, env, n_episodes=120, seed=0, record_infos=True)
    recorded = tmp_path / "collaborative-games"
    from apprentice.data import save_dataset

    save_dataset(
        Dataset.from_trajectories(games, env=env, env_id="apprentice/PursuitEvasion-v0"), recorded
    )
    args = tiny(
        rounds=1,
        first="computer",
        computer_learner="bc",
        computer_demos=str(recorded),
        computer_set=("epochs=100",),
        eval_games=100,
    )
    data = train_teams(args, tmp_path / "bc", progress=False)
    assert data["rounds"][0]["team"] == "computer"
    # the cloned team captures far more often than computers moving at random
    rng = np.random.default_rng(0)
    from apprentice.envs.pursuit.envs import play_games

    random_rate = play_games(
        config, "evader", lambda obs: rng.integers(0, 4, (len(obs), 2)), 100
    ).mean()
    assert data["won"]["0,1"] < random_rate - 0.1, (data["won"], random_rate)


def test_bad_arguments_are_refused_before_anything_is_written(tmp_path):
    for args, words in (
        (tiny(opponent="average"), "--opponent"),
        (tiny(human_learner="gail"), "needs --human-demos"),
        (tiny(human_learner="no-such"), "unknown"),
        (tiny(env_kwargs={"widht": 6}), "no field widht"),
        (tiny(computer_start="no-such-team"), "neither a Team Computer strategy"),
        (tiny(exact=True, env_kwargs={"width": 6, "height": 6, "n_humans": 2}), "2 humans"),
        (tiny(exact=True, env_kwargs={"width": 9, "height": 9}), "more than the 80,000,000"),
    ):
        with pytest.raises(UserError, match=words):
            train_teams(args, tmp_path / "bad", progress=False)
        assert not (tmp_path / "bad").exists()


def test_a_state_file_that_is_not_text_is_an_error_naming_it(tmp_path):
    (tmp_path / "teams.json").write_bytes(b"\xff\xfe\x00garbage")
    folder = types.SimpleNamespace(path=tmp_path)
    with pytest.raises(UserError, match=r"teams.json: not a JSON file .*--overwrite"):
        teams_module._State(folder, tiny())


def test_exact_on_a_game_it_cannot_solve_is_refused_before_out_is_touched(tmp_path):
    from cli_helpers import assert_user_error, run_cli

    out = tmp_path / "out"
    argv = ["train", "teams", "--exact", "--rounds", "1", "--steps", "64", "--quiet"]
    game = ["--env-set", "n_humans=2", "--env-set", "width=6", "--env-set", "height=6"]
    line = assert_user_error(run_cli(*argv, *game, "--out", out, cwd=tmp_path))
    assert "--exact" in line and "2 humans" in line  # why
    assert "drop --exact" in line and "n_humans=1" in line  # what to do
    assert not out.exists()
    out.mkdir()  # a folder already there, even one --overwrite may replace, is left as it was
    (out / "teams.json").write_text("{}")
    line = assert_user_error(run_cli(*argv, *game, "--out", out, "--overwrite", cwd=tmp_path))
    assert "--exact" in line
    assert [p.name for p in out.iterdir()] == ["teams.json"]
    assert (out / "teams.json").read_text() == "{}"


def test_a_run_saved_with_exact_on_a_game_it_cannot_solve_resumes_without_it(tmp_path, monkeypatch):
    args = tiny(
        rounds=1, eval_games=4, exact=True, env_kwargs={"width": 6, "height": 6, "n_humans": 2}
    )

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(teams_module, "unsolvable", lambda config: None)  # as before the check
    monkeypatch.setattr(teams_module, "_train_round", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train_teams(args, tmp_path / "run", progress=False)
    monkeypatch.undo()
    monkeypatch.setattr(teams_module, "_train_round", lambda *args, **kwargs: ("evader", {}))
    with pytest.warns(Note, match="--exact is dropped for this run: .*2 humans"):
        data = train_teams(args, tmp_path / "run", resume=True, progress=False)
    assert len(data["rounds"]) == 1 and data["best_response"] == {}


def test_cli_train_teams(tmp_path, capsys):
    from apprentice.cli import main

    out = tmp_path / "cli"
    argv = ["train", "teams", "--out", str(out), "--rounds", "1", "--steps", "256"]
    argv += ["--eval-games", "20", "--env-set", "width=6", "--env-set", "height=6", "--quiet"]
    for item in TINY:
        argv += ["--human-set", item]
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 0
    captured = capsys.readouterr()
    text = captured.out
    assert "round 1: Team Human" in text and "matrix.png" in text
    # the PPO preset's score is of the default 8x8 game: not quoted for this 6x6 one
    assert "preset: apprentice/PursuitEvasion-v0/ppo" in captured.err
    assert "scored" not in captured.err
    assert "no score measured for this setting (width=6, height=6)" in captured.err
    with pytest.raises(SystemExit) as exit_:
        main([*argv[:4], "--opponent", "average"])
    assert exit_.value.code == 2
