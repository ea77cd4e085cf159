"""Rewards linear in features read from the simulator, ``r_t = w . phi(s_t+1)``.

Some features are not in the observation: highway-env's headway, lane and crash flag
(:func:`apprentice.envs.highway.driving_features`) are read from its road, and a policy's
observation is the Kinematics table of nearby vehicles. :class:`FeatureReward` wraps such an
env: after every ``reset`` and ``step`` it reports ``phi`` of the state just reached in
``info["features"]`` (:data:`FEATURES_KEY`), and once it has weights it pays ``w . phi`` in
place of the env's reward (which moves to ``info["env_reward"]``). Demonstrations recorded in
the wrapped env with their infos (``collect(..., record_infos=True)``) carry their features, and
:func:`feature_counts` sums them:

    mu = 1/m sum_i sum_{t=0}^{T_i - 1} gamma^t phi(s_{t+1}^(i))

which is the discounted return the wrapper pays for ``w = 1``: a policy's return under
``w . phi`` is exactly ``w . mu``. (``phi(s_0)`` is left out, as no reward pays it; every policy
starts from the same distribution, so it does not tell policies apart.)

Feature functions are named by :data:`ENV_FEATURES` (``driving``: highway-env's) or by an import
path ``package.module:function`` (:func:`env_features`), so that a saved
:class:`LinearFeatureReward` can rebuild its wrapper and ``apprentice demos collect --features``
can record them.
"""

from __future__ import annotations

import functools
import importlib
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch

from apprentice.data.dataset import Dataset
from apprentice.data.types import Trajectory
from apprentice.errors import UserError
from apprentice.saved import write_model
from apprentice.spaces import space_to_json

FEATURES_KEY = "features"
"""The ``info`` key :class:`FeatureReward` writes ``phi`` under."""

EnvFeatures = Callable[[gym.Env[Any, Any]], np.ndarray]
"""``phi``: the env (wrapped or not) -> the features of its current state, shape (k,)."""

ENV_FEATURES: dict[str, str] = {"driving": "apprentice.envs.highway:driving_features"}
"""Feature functions by name: highway-env's speed, lane, headway, crashed, on the merge lane."""


def env_features(spec: str) -> EnvFeatures:
    """The feature function a name of :data:`ENV_FEATURES` or ``package.module:function`` gives."""
    path = ENV_FEATURES.get(spec, spec)
    module, _, name = path.partition(":")
    if not module or not name:
        raise UserError(
            f"features {spec!r}: give one of {', '.join(ENV_FEATURES)} or package.module:function"
        )
    try:
        fn = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise UserError(f"features {spec!r}: cannot import {path} ({exc})") from exc
    if not callable(fn):
        raise UserError(f"features {spec!r}: {path} is not a function")
    return fn  # type: ignore[no-any-return]


def features_spec(fn: EnvFeatures) -> str:
    """The name (or ``module:function`` path) :func:`env_features` turns back into ``fn``."""
    path = f"{getattr(fn, '__module__', '')}:{getattr(fn, '__qualname__', '')}"
    for name, registered in ENV_FEATURES.items():
        if registered == path:
            return name
    return path


class FeatureReward(gym.Wrapper[Any, Any, Any, Any]):
    """Report ``phi`` of each state reached in ``info["features"]``; pay ``w . phi`` once weighted.

    Args:
        env: the env to wrap.
        features: ``phi``, called with the wrapped env after every reset and step.
        weights: ``w``, shape (k,); None: keep the env's reward (features are still reported).
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        features: EnvFeatures,
        weights: np.ndarray | Sequence[float] | None = None,
    ) -> None:
        super().__init__(env)
        self.features = features
        self.weights: np.ndarray | None = None
        self.set_reward_weights(weights)

    def set_reward_weights(self, weights: np.ndarray | Sequence[float] | None) -> None:
        """Pay ``weights . phi`` from the next step on (None: the env's own reward)."""
        if weights is None:
            self.weights = None
            return
        w = np.asarray(weights, dtype=np.float64)
        if w.ndim != 1 or not np.isfinite(w).all():
            raise UserError(f"FeatureReward: weights must be a finite vector, got shape {w.shape}")
        self.weights = w

    def _phi(self) -> np.ndarray:
        phi = np.asarray(self.features(self.env), dtype=np.float64)
        if phi.ndim != 1 or not np.isfinite(phi).all():
            raise UserError(
                f"FeatureReward: the features must be a finite vector, got shape {phi.shape}"
            )
        if self.weights is not None and phi.shape != self.weights.shape:
            raise UserError(
                f"FeatureReward: {len(self.weights)} weights for {len(phi)} features; give one each"
            )
        return phi

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """The env's reset, with ``phi`` of the first state in the info."""
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, {**info, FEATURES_KEY: self._phi()}

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """The env's step, with ``phi`` of the state reached in the info; pays ``w . phi``."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi = self._phi()
        info = {**info, FEATURES_KEY: phi}
        if self.weights is not None:
            info["env_reward"] = float(reward)
            reward = float(self.weights @ phi)
        return obs, reward, terminated, truncated, info


def feature_counts(
    trajectories: Dataset | Sequence[Trajectory], discount: float, *, key: str = FEATURES_KEY
) -> np.ndarray:
    """``mu``, the mean discounted sum of each episode's ``info[key]`` (see the module docs).

    Args:
        trajectories: episodes recorded with their infos in a :class:`FeatureReward`-wrapped env.
        discount: ``gamma`` in [0, 1].
        key: the info key holding ``phi``.

    Returns:
        ``mu``, shape (k,).
    """
    trajs = list(trajectories)
    if not trajs:
        raise UserError("feature_counts: no episodes given")
    if not 0.0 <= discount <= 1.0:
        raise UserError(f"feature_counts: discount must be in [0, 1], got {discount}")
    total: np.ndarray | None = None
    for i, traj in enumerate(trajs):
        if traj.infos is None or any(key not in info for info in traj.infos):
            raise UserError(
                f"episode {i} has no info[{key!r}] at every step: record the demonstrations "
                "with the features (apprentice demos collect ENV --features driving; in Python, "
                "collect(..., record_infos=True) in an env wrapped in FeatureReward)"
            )
        phi = np.stack([np.asarray(info[key], dtype=np.float64) for info in traj.infos])
        if phi.ndim != 2 or (total is not None and phi.shape[1] != len(total)):
            raise UserError(
                f"episode {i}: info[{key!r}] has shape {phi.shape[1:]}, "
                f"expected ({'k' if total is None else len(total)},) at every step"
            )
        mu = (discount ** np.arange(len(phi))) @ phi
        total = mu if total is None else total + mu
    assert total is not None
    out: np.ndarray = total / len(trajs)
    return out


class LinearFeatureReward:
    """``r_t = w . phi(s_t+1)``, a saved form of a :class:`FeatureReward`'s weights.

    It reads the simulator, so it is not a ``reward_fn`` of observations: :meth:`wrapper` wraps
    an env to pay it (``apprentice expert train --reward`` does so). Saves as a folder with
    ``config.json`` and ``model.safetensors``; :func:`~apprentice.rewards.learned.load_reward`
    loads it.

    Args:
        weights: ``w``, one per feature.
        features: the feature function's name or ``module:function`` path (:func:`env_features`).
        observation_space: the env's observation space (recorded, to check against an env).
        action_space: the env's action space.
        names: the features' names, for people (e.g. ``FEATURE_NAMES``).
        source: what learned it (``feature-maxent``).
    """

    kind = "feature-reward"

    def __init__(
        self,
        weights: np.ndarray | Sequence[float],
        features: str,
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any],
        *,
        names: Sequence[str] = (),
        source: str = "",
    ) -> None:
        w = np.asarray(weights, dtype=np.float64)
        if w.ndim != 1 or not np.isfinite(w).all():
            raise UserError(f"LinearFeatureReward: weights must be a finite vector, got {w.shape}")
        if names and len(names) != len(w):
            raise UserError(f"LinearFeatureReward: {len(names)} names for {len(w)} weights")
        self.weights, self.features, self.names = w, str(features), tuple(names)
        self.observation_space, self.action_space, self.source = (
            observation_space,
            action_space,
            source,
        )

    def wrapper(self) -> Callable[[gym.Env[Any, Any]], FeatureReward]:
        """``env -> FeatureReward(env, phi, w)``, for ``make_vec(..., wrappers=[...])``."""
        return functools.partial(
            FeatureReward, features=env_features(self.features), weights=self.weights
        )

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write to folder ``path``; refuses to replace one unless ``overwrite``."""
        if "<" in self.features:  # a lambda or a local function: nothing to import on load
            raise UserError(
                f"LinearFeatureReward: features {self.features!r} cannot be imported again; "
                "use a module-level function (or a name of ENV_FEATURES) to save the reward"
            )
        config = {
            "kind": self.kind,
            "source": self.source,
            "features": self.features,
            "names": list(self.names),
            "observation_space": space_to_json(self.observation_space),
            "action_space": space_to_json(self.action_space),
        }
        tensors = {"values": torch.from_numpy(self.weights.copy())}
        return write_model(Path(path), config, tensors, overwrite=overwrite, noun="reward")


__all__ = [
    "ENV_FEATURES",
    "FEATURES_KEY",
    "EnvFeatures",
    "FeatureReward",
    "LinearFeatureReward",
    "env_features",
    "feature_counts",
    "features_spec",
]
