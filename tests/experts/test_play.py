import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import apprentice  # noqa: F401  (registers the envs)
from apprentice.data import load_dataset
from apprentice.envs.pursuit import PursuitConfig, evader
from apprentice.errors import UserError
from apprentice.experts.play import KEYMAPS, Keyboard, play

PURSUIT = "apprentice/PursuitEvasion-v0"


def evader_source():
    policy = evader(PursuitConfig())
    return lambda env, obs: policy(obs[None])[0]


def test_play_records_every_finished_episode_with_its_outcome(tmp_path):
    out = tmp_path / "human"
    saved = []
    done = play(
        PURSUIT,
        record=out,
        episodes=3,
        seed=0,
        source=evader_source(),
        render=False,
        on_episode=lambda i, t: saved.append(len(load_dataset(out))),
    )
    assert saved == [1, 2, 3]  # on disk as soon as each episode ended
    data = load_dataset(out)
    assert len(data) == 3 and data.metadata.env_id == PURSUIT and data.metadata.expert == "human"
    for traj, mine in zip(data, done, strict=True):
        np.testing.assert_array_equal(traj.obs, mine.obs)
        assert traj.infos[-1]["won"] == (traj.rewards[-1] > 0)
        assert traj.terminated or traj.truncated
    won = data.filter(lambda t: t.infos[-1]["won"])
    assert len(won) == sum(t.infos[-1]["won"] for t in done)


def test_recording_continues_an_existing_dataset(tmp_path):
    out = tmp_path / "human"
    first = play(PURSUIT, record=out, episodes=2, seed=0, source=evader_source(), render=False)
    play(PURSUIT, record=out, episodes=2, seed=1, source=evader_source(), render=False)
    data = load_dataset(out)
    assert len(data) == 4
    np.testing.assert_array_equal(data[0].obs, first[0].obs)


def test_recording_into_another_envs_dataset_is_refused(tmp_path):
    out = tmp_path / "car"
    play(
        "apprentice/SensorCar-v0",
        record=out,
        episodes=1,
        seed=0,
        render=False,
        source=lambda env, obs: 1,
    )  # circles left until it crashes
    before = load_dataset(out)
    with pytest.raises(UserError, match="not of apprentice/PursuitEvasion-v0"):
        play(PURSUIT, record=out, episodes=1, source=evader_source(), render=False)
    assert len(load_dataset(out)) == len(before)


def test_a_killed_recording_keeps_every_finished_episode(tmp_path):
    out = tmp_path / "human"
    script = textwrap.dedent(f"""
        import os, signal
        import apprentice
        from apprentice.envs.pursuit import PursuitConfig, evader
        from apprentice.experts.play import play
        policy = evader(PursuitConfig())
        state = {{"episodes": 0, "steps": 0}}
        def source(env, obs):
            if state["episodes"] == 3:
                state["steps"] += 1
                if state["steps"] == 2:  # in the middle of episode 4
                    os.kill(os.getpid(), signal.SIGKILL)
            return policy(obs[None])[0]
        def ended(i, t):
            state["episodes"] += 1
        play({PURSUIT!r}, record={str(out)!r}, seed=0, source=source, render=False, on_episode=ended)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    data = load_dataset(out)
    assert len(data) == 3
    assert not [p for p in os.listdir(tmp_path) if p != "human"]  # no partial folder left behind


def test_keyboard_maps_arrow_keys(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    import pygame

    pygame.display.init()
    try:
        pygame.display.set_mode((10, 10))
        keys = Keyboard(KEYMAPS[PURSUIT])
        for key, action in ((pygame.K_UP, [3]), (pygame.K_LEFT, [1]), (pygame.K_DOWN, [0])):
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key))
            assert keys(None, None) == action
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_a))  # not mapped: ignored
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE))
        assert keys(None, None) is None
        car = Keyboard(KEYMAPS["apprentice/SensorCar-v0"])
        assert car(None, None) == 0  # nothing held: straight on
    finally:
        pygame.display.quit()


def test_two_people_share_the_keyboard_on_a_two_player_team(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    import gymnasium as gym
    import pygame

    pygame.display.init()
    try:
        pygame.display.set_mode((10, 10))
        keys = Keyboard(KEYMAPS[PURSUIT])
        env = gym.make(PURSUIT, team="computer")  # two computers: arrows and w/a/d/s
        for key in (pygame.K_a, pygame.K_d, pygame.K_UP):  # the second player changes its mind
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key))
        assert keys(env, None) == [3, 2]  # the step waits for both players, in either order
    finally:
        pygame.display.quit()


def test_play_seats_a_person_on_the_computer_team_and_records_both_teams(tmp_path):
    from apprentice.envs.pursuit import chase
    from apprentice.runs.teams import team_demos

    config = PursuitConfig()
    stand_in = chase(config)  # a scripted stand-in for a person playing both computers
    out = tmp_path / "computer-games"
    play(
        PURSUIT,
        record=out,
        episodes=3,
        seed=0,
        source=lambda env, obs: stand_in(obs[None])[0],
        render=False,
        env_kwargs={"team": "computer"},
    )
    data = load_dataset(out)
    assert data.metadata.action_space == gym_multidiscrete([4, 4])
    scripted_human = evader(config)
    humans = team_demos(data, "human", config)
    computers = team_demos(data, "computer", config)
    assert len(humans) == len(computers) == 3
    for game, h, c in zip(data, humans, computers, strict=True):
        played = np.stack([info["actions"] for info in game.infos])
        np.testing.assert_array_equal(played[:, 1:], game.actions)  # the person's moves
        np.testing.assert_array_equal(played[:, :1], scripted_human(game.obs[:-1]))  # the evader's
        np.testing.assert_array_equal(h.actions, played[:, :1])
        np.testing.assert_array_equal(c.actions, game.actions)
        np.testing.assert_allclose(c.rewards, game.rewards)
        assert h.infos[-1]["won"] != game.infos[-1]["won"]  # one team's win is the other's loss
    shared = team_demos(data, "computer", config, decentralised=True)
    assert len(shared) == 6 and shared.metadata.action_space.n == 4


def gym_multidiscrete(nvec):
    from gymnasium import spaces

    return spaces.MultiDiscrete(nvec)


def test_unplayable_env_is_a_clear_error():
    with pytest.raises(UserError, match="no keys are defined for Pendulum-v1"):
        play("Pendulum-v1", render=False)


def test_cli_play_records_with_the_keyboard_window(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    import apprentice.experts.play as play_module
    from apprentice.cli import main

    monkeypatch.setattr(play_module, "Keyboard", lambda keymap: evader_source())
    out = tmp_path / "games"
    for _ in range(2):
        with pytest.raises(SystemExit) as exit_:
            main(["play", PURSUIT, "--record", str(out), "--episodes", "2", "--seed", "0"])
        assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert "up: forward" in text and "episode 2: " in text and "2 episodes recorded" in text
    assert len(load_dataset(out)) == 4


def test_cli_demos_filter_keeps_won_games(tmp_path, capsys):
    from apprentice.cli import main

    out = tmp_path / "games"
    done = play(PURSUIT, record=out, episodes=6, seed=3, source=evader_source(), render=False)
    n_won = sum(t.infos[-1]["won"] for t in done)
    assert 0 < n_won < 6
    with pytest.raises(SystemExit) as exit_:
        main(["demos", "filter", str(out), "--won", "--out", str(tmp_path / "won")])
    assert exit_.value.code == 0
    kept = load_dataset(tmp_path / "won")
    assert len(kept) == n_won and all(t.infos[-1]["won"] for t in kept)
    assert f"kept {n_won} of 6 episodes" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_:
        main(["demos", "filter", str(out), "--out", str(tmp_path / "none")])
    assert exit_.value.code == 2
    assert "--won and/or --min-return" in capsys.readouterr().err
