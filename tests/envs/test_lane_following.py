"""``apprentice/LaneFollowing-v0``: track pools, off-road ends, and the pure-pursuit expert.

The episodes here are cut to a second or two (``seconds=``): CarRacing steps at ~8 ms.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import apprentice  # noqa: F401  (registers the envs)
from apprentice.data import collect
from apprentice.envs.driving import EVAL_TRACKS, TRAIN_TRACKS, PurePursuit, TrackSeeds
from apprentice.errors import UserError
from apprentice.experts import resolve_expert
from apprentice.experts.scripted import SimulatorExpert
from apprentice.nn import load_policy


def test_observations_of_the_rgb_and_the_binary_task():
    rgb = gym.make("apprentice/LaneFollowing-v0", seconds=0.2)
    obs, info = rgb.reset(seed=0)
    assert obs.shape == (42, 42, 3) and obs.dtype == np.uint8
    assert rgb.observation_space == gym.spaces.Box(0, 255, (42, 42, 3), np.uint8)
    assert rgb.action_space.shape == (2,)  # (throttle, steering)
    assert TRAIN_TRACKS[0] <= info["track"] < TRAIN_TRACKS[0] + TRAIN_TRACKS[1]
    assert rgb.unwrapped.domain_randomize  # on by default for RGB training tracks
    binary = gym.make("apprentice/LaneFollowingBinary-v0", stack=2, seconds=0.2)
    obs, _ = binary.reset(seed=0)
    assert obs.shape == (42, 42, 2) and binary.observation_space.high.max() == 1
    assert not binary.unwrapped.domain_randomize
    with pytest.raises(UserError, match="random colour"):
        gym.make("apprentice/LaneFollowingBinary-v0", domain_randomize=True)
    with pytest.raises(UserError, match="tracks"):
        gym.make("apprentice/LaneFollowing-v0", tracks="test")


def test_track_seeds_repeat_with_the_seed_and_the_pools_never_meet():
    def tracks(first: int, count: int, seed: int, n: int = 4) -> list[int]:
        env = TrackSeeds(gym.make("CarRacing-v3"), first, count)
        return [env.reset(seed=seed if i == 0 else None)[1]["track"] for i in range(n)]

    assert tracks(*TRAIN_TRACKS, seed=3) == tracks(*TRAIN_TRACKS, seed=3)
    assert tracks(*TRAIN_TRACKS, seed=3) != tracks(*TRAIN_TRACKS, seed=4)
    held_out = tracks(*EVAL_TRACKS, seed=3)
    assert all(EVAL_TRACKS[0] <= t < EVAL_TRACKS[0] + EVAL_TRACKS[1] for t in held_out)
    assert TRAIN_TRACKS[0] + TRAIN_TRACKS[1] <= EVAL_TRACKS[0]
    with pytest.raises(UserError, match="count"):
        TrackSeeds(gym.make("CarRacing-v3"), 0, 0)


def test_leaving_the_road_ends_the_episode():
    env = gym.make("apprentice/LaneFollowing-v0", tracks="eval", off_road_seconds=0.2)
    env.reset(seed=0)
    steps, terminated, truncated, info = 0, False, False, {}
    while not (terminated or truncated):  # full throttle, hard left: off the road in seconds
        _, _, terminated, truncated, info = env.step(np.array([1.0, -1.0], np.float32))
        steps += 1
    assert terminated and info["off_road"] and steps < 1000
    with pytest.raises(UserError, match="seconds"):
        gym.make("apprentice/LaneFollowing-v0", seconds=0)


def test_pure_pursuit_answers_in_the_env_s_own_action_space():
    raw = gym.make("CarRacing-v3")
    raw.reset(seed=0)
    wrapped = gym.make("apprentice/LaneFollowing-v0", tracks="eval")
    wrapped.reset(seed=0)
    driver = PurePursuit()
    steer, gas, brake = driver.act_in(raw)
    assert brake == 0.0 and 0.0 <= gas <= 1.0 and -1.0 <= steer <= 1.0
    assert driver.act_in(wrapped).shape == (2,)
    with pytest.raises(UserError, match="CarRacing"):
        driver.act_in(gym.make("CartPole-v1"))


def test_the_simulator_expert_is_bound_collects_and_saves(tmp_path):
    env = gym.make("apprentice/LaneFollowing-v0", seconds=0.5)
    expert = resolve_expert("scripted:pure-pursuit", env.observation_space, env.action_space)
    assert isinstance(expert, SimulatorExpert)
    with pytest.raises(UserError, match="bind"):
        expert.act(np.zeros((1, 42, 42, 3), np.uint8))
    venv = gym.make_vec("apprentice/LaneFollowing-v0", num_envs=2, seconds=0.5)
    trajs = collect(expert, venv, n_episodes=2, seed=0, deterministic=True)
    assert [len(t) for t in trajs] == [25, 25]  # 0.5 s at 50 FPS, never off the road
    assert all(t.actions.shape == (25, 2) for t in trajs)
    assert trajs[0].actions[:, 0].max() > 0.5  # the expert accelerates from standstill
    with pytest.raises(UserError, match="all 2 env copies"):
        expert.act(np.zeros((1, 42, 42, 3), np.uint8))
    expert.save(tmp_path / "pp")
    again = load_policy(tmp_path / "pp")
    assert isinstance(again, SimulatorExpert) and again.name == "pure-pursuit"
    with pytest.raises(UserError, match="SyncVectorEnv"):
        expert.bind(object())
    with pytest.raises(UserError, match="no such controller"):
        resolve_expert("scripted:pure-pursuits", env.observation_space, env.action_space)


def test_a_short_bc_run_on_camera_images_lowers_the_held_out_loss():
    from apprentice.data import Dataset
    from apprentice.il import BC, BCConfig

    def demos(seed: int, n: int) -> Dataset:
        venv = gym.make_vec("apprentice/LaneFollowingBinary-v0", num_envs=n, seconds=6.0)
        expert = resolve_expert(
            "scripted:pure-pursuit", venv.single_observation_space, venv.single_action_space
        )
        trajs = collect(expert, venv, n_episodes=n, seed=seed, deterministic=True)
        return Dataset.from_trajectories(trajs, env=venv)

    train, test = demos(0, 2), demos(100, 1)
    obs, labels = test.transitions().obs, test.transitions().actions
    meta = train.metadata
    bc = BC(
        meta.observation_space,
        meta.action_space,
        BCConfig(network="small-cnn", learning_rate=1e-3, epochs=8, patience=0),
        seed=0,
    )

    def held_out() -> float:
        return float(np.mean((bc.policy.act(obs, deterministic=True) - labels) ** 2))

    before = held_out()
    report = bc.fit(train, progress=False)
    assert report.val_loss is not None and report.val_loss < report.history[0][1]
    mean = train.transitions().actions.mean(axis=0)
    constant = float(np.mean((mean - labels) ** 2))  # the best guess without looking
    assert held_out() < 0.5 * before and held_out() < constant
