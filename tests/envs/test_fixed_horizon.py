"""Fixed-horizon variants: episodes last the time limit, returns are the task's own."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from apprentice.envs import make, make_vec
from apprentice.envs.fixed_horizon import FixedHorizon, fixed_horizon_id, register_fixed_horizon
from apprentice.errors import UserError


def _play(env: gym.Env, action: int, seed: int) -> tuple[list[np.ndarray], float, int, bool]:
    obs, _ = env.reset(seed=seed)
    seen, total, n = [obs], 0.0, 0
    while True:
        obs, r, terminated, truncated, _ = env.step(action)
        seen.append(obs)
        total, n = total + float(r), n + 1
        if terminated or truncated:
            return seen, total, n, bool(terminated)


def test_episodes_last_the_time_limit_with_the_tasks_return() -> None:
    fixed = make(fixed_horizon_id("CartPole-v1"))
    seen, total, n, terminated = _play(fixed, 0, seed=3)
    _, want, ended_at, _ = _play(gym.make("CartPole-v1"), 0, seed=3)
    assert n == 500 and not terminated  # only the time limit ends it
    assert total == want and ended_at < 500  # pushing left drops the pole early: same return
    assert all(np.array_equal(o, seen[ended_at]) for o in seen[ended_at:])  # absorbed


def test_any_registered_task_with_a_limit_gets_a_variant_and_vector_envs_work() -> None:
    vec = make_vec("apprentice/FixedHorizonMountainCar-v0", 2)
    vec.reset(seed=0)
    for _ in range(3):
        vec.step(np.array([2, 2]))
    vec.close()
    assert not register_fixed_horizon("CartPole-v1")  # not a variant's id
    with pytest.raises(UserError, match="unknown environment"):
        make("apprentice/FixedHorizonNoSuchTask-v0")


def test_a_task_without_a_time_limit_is_refused() -> None:
    gym.register(id="NoLimitTest-v0", entry_point="gymnasium.envs.classic_control:CartPoleEnv")
    try:
        with pytest.raises(UserError, match="no time limit"):
            make("apprentice/FixedHorizonNoLimitTest-v0")
    finally:
        gym.registry.pop("NoLimitTest-v0", None)


def test_wrapper_reports_absorption_and_resets_live() -> None:
    inner = FixedHorizon(gym.make("CartPole-v1").unwrapped, absorb_reward=-1.0)
    env = gym.wrappers.TimeLimit(inner, 50)
    env.reset(seed=0)
    infos = [env.step(0)[4] for _ in range(40)]
    absorbed = [i.get("absorbed", False) for i in infos]
    assert any(absorbed) and absorbed.index(True) < 40
    rewards = [env.step(0)[1] for _ in range(5)]
    assert rewards == [-1.0] * 5
    env.reset(seed=1)
    assert env.step(1)[1] == 1.0  # live again
