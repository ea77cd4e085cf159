"""DAgger with an expert that reads the simulator, not the observation it is shown.

The expert reads CartPole's state from the env copy (what pure pursuit does with CarRacing's
track), and the learner sees only a noisy copy of it: every label must be the controller's action
in the copy's true state.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from apprentice.data import collect
from apprentice.experts import scripted
from apprentice.experts.scripted import SimulatorExpert, cartpole
from apprentice.il.interactive import labeled_rollout
from apprentice.nn import RandomPolicy


class Noisy(gym.ObservationWrapper):
    """CartPole whose observation is its state plus noise: only the simulator knows the truth."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.rng = np.random.default_rng(0)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return (observation + self.rng.normal(0, 5.0, observation.shape)).astype(np.float32)


def true_state_controller(env: gym.Env) -> np.ndarray:
    return cartpole(np.asarray(env.unwrapped.state, dtype=np.float64)[None])[0]


@pytest.fixture
def expert(monkeypatch):
    monkeypatch.setitem(
        scripted.SIMULATOR, "true-cartpole", scripted.Scripted(true_state_controller, "CartPole-v1")
    )
    env = gym.make("CartPole-v1")
    return SimulatorExpert("true-cartpole", env.observation_space, env.action_space)


def test_labels_are_the_controller_s_in_each_copy_s_true_state(expert):
    venv = gym.vector.SyncVectorEnv([lambda: Noisy(gym.make("CartPole-v1")) for _ in range(3)])
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    original = expert.act

    def spy(obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        states = np.stack([np.asarray(e.unwrapped.state) for e in venv.envs])
        out = original(obs, deterministic=deterministic)
        seen.append((states, out))
        return out

    expert.act = spy
    learner = RandomPolicy(venv.single_observation_space, venv.single_action_space, seed=0)
    trajs, stats = labeled_rollout(venv, learner, expert, 300, beta=0.0, seed=0)
    assert stats["env_steps"] == 300 and sum(len(t) for t in trajs) > 250
    assert all(len(out) == 3 for _, out in seen)  # asked for the whole batch every step
    for states, out in seen:
        assert np.array_equal(out, cartpole(states))
    labels = np.concatenate([t.actions for t in trajs])
    noisy = np.concatenate([t.obs[:-1] for t in trajs])
    assert (labels != cartpole(noisy)).mean() > 0.1  # the observation alone would mislabel


def test_collect_binds_the_expert_and_it_balances_the_pole(expert):
    venv = gym.vector.SyncVectorEnv([lambda: Noisy(gym.make("CartPole-v1")) for _ in range(2)])
    trajs = collect(expert, venv, n_episodes=2, seed=0)
    assert min(len(t) for t in trajs) == 500  # it sees the truth through any noise
