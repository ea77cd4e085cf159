"""Small environments with known answers, for tests."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class CountEnv(gym.Env):
    """Observation is the step count; reward is the action; ends after ``horizon`` steps.

    Terminates after ``horizon`` steps, reporting ``is_success`` (at least half the actions were 1)
    in the last info; every info carries the step index under ``"t"``.
    """

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(self, horizon: int = 5):
        self.horizon = horizon
        self.observation_space = spaces.Box(0, 100, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Discrete(2)
        self.t = 0
        self.total = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self.total = 0
        return np.array([0.0], dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        self.total += int(action)
        info = {"t": self.t}
        terminated = self.t >= self.horizon
        if terminated:
            info["is_success"] = self.total * 2 >= self.horizon
        return np.array([self.t], dtype=np.float32), float(action), terminated, False, info


class ConstantPolicy:
    """Always the same action."""

    def __init__(self, action: int):
        self.action = action

    def act(self, obs, *, deterministic=False):
        return np.full(len(obs), self.action, dtype=np.int64)


def obs_hash(obs: np.ndarray) -> np.ndarray:
    """A pseudo-random number in [0, 1) per observation, a function of the observation alone.

    Policies built on it are random-looking but depend on nothing but what they see, so their
    actions do not change with how a vector env batches or resets its copies.
    """
    flat = np.ascontiguousarray(obs, dtype=np.float32).reshape(len(obs), -1)
    bits = flat.view(np.uint32).astype(np.uint64).sum(axis=1)
    return ((bits * np.uint64(2654435761)) % np.uint64(1000)).astype(np.float64) / 1000.0


class HashPolicy:
    """Discrete(n) actions chosen by :func:`obs_hash`."""

    def __init__(self, n: int = 2):
        self.n = n

    def act(self, obs, *, deterministic=False):
        return (obs_hash(obs) * self.n).astype(np.int64)


class FlakyExpert:
    """Wraps a Discrete(2) expert and takes the other action when the observation's hash < p."""

    def __init__(self, expert, p: float = 0.3):
        self.expert = expert
        self.p = p

    def act(self, obs, *, deterministic=False):
        a = self.expert.act(obs)
        return np.where(obs_hash(obs) < self.p, 1 - a, a)
