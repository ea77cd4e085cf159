"""Environments: making Gymnasium envs by id with errors a user can act on.

Own environment families will be registered here as ``apprentice/<Name>-v0``.
"""

from __future__ import annotations

import difflib
from typing import Any

import gymnasium as gym
from gymnasium.vector import VectorEnv

from apprentice.errors import UserError


def _unknown(env_id: str, exc: Exception) -> UserError:
    if isinstance(exc, ImportError | gym.error.DependencyNotInstalled):
        return UserError(f"environment {env_id!r} cannot be made: {exc}; install what it needs")
    close = difflib.get_close_matches(env_id, list(gym.registry), n=3, cutoff=0.6)
    hint = f"; did you mean {', '.join(close)}?" if close else "; see gymnasium.pprint_registry()"
    return UserError(f"unknown environment {env_id!r} ({exc}){hint}")


def make(env_id: str, **kwargs: Any) -> gym.Env[Any, Any]:
    """``gymnasium.make`` with a one-line error (and suggestions) for an unknown id."""
    try:
        return gym.make(env_id, **kwargs)
    except (gym.error.Error, ImportError) as exc:
        raise _unknown(env_id, exc) from exc


def make_vec(env_id: str, n_envs: int = 8, **kwargs: Any) -> VectorEnv:
    """``n_envs`` copies of ``env_id`` in one vector env.

    Uses the env's own vectorized implementation when Gymnasium ships one (CartPole's, for
    example), otherwise a :class:`~gymnasium.vector.SyncVectorEnv`.
    """
    if n_envs < 1:
        raise UserError(f"n_envs must be at least 1, got {n_envs}")
    try:
        return gym.make_vec(env_id, num_envs=n_envs, **kwargs)
    except (gym.error.Error, ImportError) as exc:
        raise _unknown(env_id, exc) from exc
