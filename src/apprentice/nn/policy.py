"""The policy contract: acting only, saved alone, loaded without the code that trained it.

A saved policy is a folder with ``config.json`` (its kind, spaces and architecture) and, when it has
weights, ``model.safetensors``. Nothing is pickled. :func:`load_policy` dispatches on the ``kind``
recorded in the config to a loader registered with :func:`register_kind`.
"""

from __future__ import annotations

import importlib
import os
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from apprentice.errors import DataError, UserError
from apprentice.saved import CONFIG_FILE, read_model, write_model
from apprentice.spaces import space_from_json, space_to_json

Loader = Callable[
    [Mapping[str, Any], Mapping[str, Any], "gym.Space[Any]", "gym.Space[Any]"], "Policy"
]
_LOADERS: dict[str, Loader] = {}
# Kinds whose loader lives in a module that may not be imported yet.
_PROVIDERS = {
    "torch": "apprentice.nn.torch_policy",
    "q": "apprentice.nn.q_policy",
    "squashed": "apprentice.nn.squashed_policy",
    "mixture": "apprentice.nn.mixture",
    "scripted": "apprentice.experts.scripted",
    "tabular": "apprentice.rl.planning",
}


def register_kind(kind: str, loader: Loader) -> None:
    """Make :func:`load_policy` able to load policies saved with ``config["kind"] == kind``.

    ``loader(config, tensors, observation_space, action_space)`` rebuilds the policy.
    """
    _LOADERS[kind] = loader


class Policy(ABC):
    """Maps a batch of observations to a batch of actions."""

    kind: str = ""
    """Name under which this class's saved policies are loaded (see :func:`register_kind`)."""

    def __init__(self, observation_space: gym.Space[Any], action_space: gym.Space[Any]) -> None:
        self.observation_space = observation_space
        self.action_space = action_space

    @abstractmethod
    def act(self, obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        """Actions for ``obs`` of shape ``(batch, *obs_shape)``; shape ``(batch, *act_shape)``."""

    def seed(self, seed: int | None) -> None:  # noqa: B027 - deterministic policies need no seed
        """Reseed the policy's own randomness (a no-op for deterministic policies)."""

    def config(self) -> dict[str, Any]:
        """JSON-serialisable description from which the loader rebuilds the policy."""
        return {}

    def tensors(self) -> dict[str, Any]:
        """Weights to save in ``model.safetensors`` (name -> torch tensor); empty if none."""
        return {}

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write the policy to folder ``path``; refuses to replace one unless ``overwrite``."""
        if not self.kind:
            raise UserError(f"{type(self).__name__} cannot be saved: it has no registered kind")
        config = {
            "kind": self.kind,
            "observation_space": space_to_json(self.observation_space),
            "action_space": space_to_json(self.action_space),
            **self.config(),
        }
        return write_model(Path(path), config, self.tensors(), overwrite=overwrite, noun="policy")


def load_policy(path: str | os.PathLike[str]) -> Policy:
    """Load a policy folder written by :meth:`Policy.save`, or a run folder's (its ``policy/``).

    A run folder is what ``apprentice expert train --out`` or ``apprentice train --out`` wrote.
    """
    folder = Path(path)
    if not (folder / CONFIG_FILE).is_file() and (folder / "policy" / CONFIG_FILE).is_file():
        folder = folder / "policy"
    config, tensors = read_model(
        folder,
        noun="policy",
        hint="give a folder written by a training command, `random`, `scripted:NAME` or `human`",
    )
    file = folder / CONFIG_FILE
    kind = config["kind"]
    if kind not in _LOADERS and kind in _PROVIDERS:
        importlib.import_module(_PROVIDERS[kind])
    if kind not in _LOADERS:
        raise DataError(
            f"{file}: unknown policy kind {kind!r}; known: {sorted(set(_LOADERS) | set(_PROVIDERS))}"
        )
    obs_space = space_from_json(config["observation_space"], f"{file}, observation_space")
    act_space = space_from_json(config["action_space"], f"{file}, action_space")
    try:
        return _LOADERS[kind](config, tensors, obs_space, act_space)
    except (KeyError, TypeError, ValueError, RuntimeError, UserError) as exc:
        if isinstance(exc, DataError):
            raise
        detail = " ".join(str(exc).split())[:300]
        raise DataError(
            f"{folder}: config.json and model.safetensors do not make a {kind} policy ({detail})"
        ) from exc


def check_batch(obs: np.ndarray, space: gym.Space[Any]) -> int:
    """The batch size of ``obs``; a clear error when it is not a batch of ``space``'s shape."""
    if space.shape is None:
        raise UserError(
            f"{type(space).__name__} observation spaces are not supported; flatten them "
            "(gymnasium.wrappers.FlattenObservation)"
        )
    obs = np.asarray(obs)
    rank = len(space.shape or ())
    if obs.ndim != rank + 1:
        raise UserError(
            f"act: expected a batch of observations of shape (batch, *{space.shape}), got {obs.shape}"
        )
    return int(obs.shape[0])


class RandomPolicy(Policy):
    """Uniformly random actions (Gaussian for unbounded Box dimensions), batched."""

    kind = "random"

    def __init__(
        self,
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any],
        seed: int | None = None,
    ) -> None:
        super().__init__(observation_space, action_space)
        self._rng = np.random.default_rng(seed)
        action_space.seed(seed)

    def seed(self, seed: int | None) -> None:
        """Reseed the sampler."""
        self._rng = np.random.default_rng(seed)
        self.action_space.seed(seed)

    def act(self, obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        """Random actions, one per observation; ``deterministic`` is ignored."""
        n = check_batch(obs, self.observation_space)
        space = self.action_space
        if isinstance(space, spaces.Discrete):
            return self._rng.integers(space.start, space.start + space.n, size=n).astype(
                space.dtype
            )
        if isinstance(space, spaces.MultiDiscrete):
            low = space.start
            return self._rng.integers(low, low + space.nvec, size=(n, *space.shape)).astype(
                space.dtype
            )
        if isinstance(space, spaces.Box):
            if np.issubdtype(space.dtype, np.integer):
                return self._rng.integers(
                    space.low, space.high, size=(n, *space.shape), endpoint=True
                ).astype(space.dtype)
            low = np.where(np.isfinite(space.low), space.low, -1.0)
            high = np.where(np.isfinite(space.high), space.high, 1.0)
            sample = self._rng.uniform(low, high, size=(n, *space.shape))
            unbounded = ~(np.isfinite(space.low) & np.isfinite(space.high))
            if unbounded.any():
                sample = np.where(unbounded, self._rng.normal(size=sample.shape), sample)
            return sample.astype(space.dtype)
        return np.stack([space.sample() for _ in range(n)])


register_kind("random", lambda config, tensors, obs, act: RandomPolicy(obs, act))


class NoisyPolicy(Policy):
    """``policy``'s action, replaced by a uniformly random one with probability ``epsilon``.

    D-REX's noise injection (Brown et al. 2020): the more noise, the worse the demonstrator,
    which ranks its episodes without a reward. It has no saved form (``policy``'s is the one).

    Args:
        policy: the policy made noisy.
        epsilon: probability, per step and env copy, of a random action.
        seed: seeds the coin and the random actions.
    """

    def __init__(self, policy: Policy, epsilon: float, *, seed: int | None = None) -> None:
        if not 0.0 <= epsilon <= 1.0:
            raise UserError(f"NoisyPolicy: epsilon must be in [0, 1], got {epsilon}")
        super().__init__(policy.observation_space, policy.action_space)
        self.policy, self.epsilon = policy, float(epsilon)
        self._random = RandomPolicy(policy.observation_space, policy.action_space, seed)
        self._rng = np.random.default_rng(seed)

    def seed(self, seed: int | None) -> None:
        """Reseed the coin, the random actions and the wrapped policy's sampling."""
        self._rng = np.random.default_rng(seed)
        self._random.seed(None if seed is None else seed + 1)
        if hasattr(self.policy, "seed"):
            self.policy.seed(seed)

    def act(self, obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        """The wrapped policy's actions, each replaced by a random one with probability epsilon."""
        actions = np.asarray(self.policy.act(obs, deterministic=deterministic))
        noisy = self._rng.random(len(actions)) < self.epsilon
        if noisy.any():
            actions = actions.copy()
            actions[noisy] = self._random.act(np.asarray(obs)[noisy])
        return actions


class FunctionPolicy(Policy):
    """A policy from a plain Python function: ``fn(obs_batch) -> action_batch``.

    With ``batched=False``, ``fn`` takes one observation and returns one action, and is applied
    to each row. Such a policy has no saved form unless it is a registered scripted expert.
    """

    def __init__(
        self,
        fn: Callable[[np.ndarray], Any],
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any],
        *,
        batched: bool = True,
    ) -> None:
        super().__init__(observation_space, action_space)
        self.fn = fn
        self.batched = batched

    def act(self, obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        """``fn`` applied to the batch (or to each row)."""
        obs = np.asarray(obs)
        check_batch(obs, self.observation_space)
        if self.batched:
            out = np.asarray(self.fn(obs))
        else:
            out = np.stack([np.asarray(self.fn(o)) for o in obs])
        dtype = self.action_space.dtype
        return out.astype(dtype) if dtype is not None else out
