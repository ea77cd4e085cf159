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


class MultiDiscreteEnv(gym.Env):
    """Two-dimensional ``MultiDiscrete([3, 2], start=[-1, 0])`` actions; ends after ``horizon``.

    The observation is a random point in ``[-1, 1]^2``; the reward is 1 for each dimension whose
    action equals the target ``(1, 0)`` (so 2 at best).
    """

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(self, horizon: int = 8):
        self.horizon = horizon
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = spaces.MultiDiscrete([3, 2], start=[-1, 0])
        self.t = 0

    def _obs(self):
        return self.np_random.uniform(-1, 1, 2).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        assert self.action_space.contains(np.asarray(action)), action
        self.t += 1
        reward = float(action[0] == 1) + float(action[1] == 0)
        return self._obs(), reward, self.t >= self.horizon, False, {}


class ImageEnv(gym.Env):
    """Tiny ``uint8`` images (``(8, 8, 3)`` or, with ``channels_first``, ``(3, 8, 8)``).

    Each image is all dark or all bright at random; action 1 on a bright image (0 on a dark one)
    earns 1. Ends after ``horizon`` steps.
    """

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(self, horizon: int = 6, channels_first: bool = False):
        self.horizon = horizon
        shape = (3, 8, 8) if channels_first else (8, 8, 3)
        self.observation_space = spaces.Box(0, 255, shape=shape, dtype=np.uint8)
        self.action_space = spaces.Discrete(2)
        self.t = 0
        self.bright = False

    def _obs(self):
        self.bright = bool(self.np_random.integers(2))
        return np.full(self.observation_space.shape, 220 if self.bright else 20, dtype=np.uint8)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        reward = float(int(action) == int(self.bright))
        return self._obs(), reward, self.t >= self.horizon, False, {}


class HomingEnv(gym.Env):
    """Move a point on a line to the origin: the smallest task that imitation must learn.

    The position starts uniformly in ``[-1, 1]``; each step moves it by ``0.25 * a`` with ``a``
    in {-1, 0, 1} (Discrete(3): 0, 1, 2) or, with ``continuous``, in ``[-1, 1]``; the reward is
    ``-|x|`` after the move. Episodes last ``horizon`` steps (truncated; nothing terminates).
    """

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(self, continuous: bool = False, horizon: int = 16):
        self.continuous, self.horizon = continuous, horizon
        self.observation_space = spaces.Box(-4, 4, shape=(1,), dtype=np.float32)
        self.action_space = (
            spaces.Box(-1, 1, shape=(1,), dtype=np.float32) if continuous else spaces.Discrete(3)
        )
        self.x, self.t = 0.0, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = float(self.np_random.uniform(-1, 1)), 0
        return np.array([self.x], dtype=np.float32), {}

    def step(self, action):
        move = float(np.clip(action, -1, 1)[0]) if self.continuous else int(action) - 1
        self.x = float(np.clip(self.x + 0.25 * move, -4, 4))
        self.t += 1
        obs = np.array([self.x], dtype=np.float32)
        return obs, -abs(self.x), False, self.t >= self.horizon, {}


class HomingExpert:
    """Steps towards the origin of :class:`HomingEnv` (and stays once there)."""

    def __init__(self, continuous: bool = False):
        self.continuous = continuous

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        x = np.asarray(obs)[:, 0]
        if self.continuous:
            return np.clip(-x / 0.25, -1, 1).astype(np.float32)[:, None]
        return np.where(x > 0.125, 0, np.where(x < -0.125, 2, 1))
