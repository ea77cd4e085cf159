"""Environments: our own, registered as ``apprentice/<Name>-v0``, and making any env by id.

Importing :mod:`apprentice` registers them, so ``gymnasium.make("apprentice/SensorCar-v0")``
works after ``import apprentice`` (or as ``gymnasium.make("apprentice.envs:apprentice/...")``).

- ``apprentice/PursuitEvasion-v0``: the two-team pursuit game of the pursuit-game thesis ("Learning to play collaborative-competitive games")
  (:mod:`apprentice.envs.pursuit`).
- ``apprentice/SensorCar-v0``: the three-sensor car in a maze of the self-driving IRL survey
  (:mod:`apprentice.envs.sensor_car`).
- ``apprentice/GridWorld-v0`` and ``apprentice/ObjectWorld-v0``: grid worlds with known
  dynamics, exposing a :class:`~apprentice.envs.tabular.TabularMDP` (:mod:`apprentice.envs.tabular`).
- ``apprentice/LaneFollowing-v0`` and ``apprentice/LaneFollowingBinary-v0``: the Duckietown thesis's lane
  following from RGB and from road-thresholded camera images, on Gymnasium's CarRacing-v3
  (:func:`apprentice.envs.driving.lane_following`; needs the ``box2d`` extra).
- ``apprentice/FixedHorizon<Task>``: any task whose episodes always last its time limit, as the
  seals benchmark's variants (``apprentice/FixedHorizonCartPole-v1``; :mod:`apprentice.envs.
  fixed_horizon`): after a termination the episode absorbs.
- ``apprentice/Continuing<Task>``: the other kind of fixed horizon, seals' MuJoCo tasks: the
  physics runs on for 1,000 steps, with the position observed (``apprentice/ContinuingHopper-v5``;
  :mod:`apprentice.envs.continuing`).
"""

from __future__ import annotations

import contextlib
import difflib
from typing import Any

import gymnasium as gym
from gymnasium.vector import VectorEnv

from apprentice.envs.continuing import register_continuing
from apprentice.envs.fixed_horizon import (
    FIXED_HORIZON_TASKS,
    fixed_horizon_id,
    register_fixed_horizon,
)
from apprentice.errors import UserError

if "apprentice/PursuitEvasion-v0" not in gym.registry:
    gym.register(
        id="apprentice/PursuitEvasion-v0",
        entry_point="apprentice.envs.pursuit:PursuitEvasionEnv",
        vector_entry_point="apprentice.envs.pursuit:PursuitVectorEnv",
    )
if "apprentice/SensorCar-v0" not in gym.registry:
    gym.register(
        id="apprentice/SensorCar-v0",
        entry_point="apprentice.envs.sensor_car:SensorCarEnv",
        max_episode_steps=1000,
    )

for _task in FIXED_HORIZON_TASKS:
    register_fixed_horizon(fixed_horizon_id(_task))
register_continuing()

for _name in ("GridWorld", "ObjectWorld"):
    if f"apprentice/{_name}-v0" not in gym.registry:
        gym.register(
            id=f"apprentice/{_name}-v0",
            entry_point=f"apprentice.envs.tabular:{_name}Env",
        )

for _name, _kwargs in (("LaneFollowing", {}), ("LaneFollowingBinary", {"threshold": True})):
    if f"apprentice/{_name}-v0" not in gym.registry:
        gym.register(
            id=f"apprentice/{_name}-v0",
            entry_point="apprentice.envs.driving:lane_following",
            kwargs=_kwargs,
            disable_env_checker=True,  # CarRacing-v3 inside is checked by its own gym.make
        )


def _unknown(env_id: str, exc: Exception) -> UserError:
    if isinstance(exc, ImportError | gym.error.DependencyNotInstalled):
        return UserError(f"environment {env_id!r} cannot be made: {exc}; install what it needs")
    close = difflib.get_close_matches(env_id, list(gym.registry), n=3, cutoff=0.6)
    hint = f"; did you mean {', '.join(close)}?" if close else "; see gymnasium.pprint_registry()"
    return UserError(f"unknown environment {env_id!r} ({exc}){hint}")


def _register_optional(env_id: str) -> None:
    """Register an unregistered id: a fixed-horizon variant, or highway-env's (if installed).

    Importing highway-env registers ``merge-v0``, ``highway-fast-v0`` and its other ids.
    """
    if env_id not in gym.registry and not register_fixed_horizon(env_id):
        with contextlib.suppress(ImportError):
            import highway_env  # noqa: F401


def check_id(env_id: str) -> None:
    """Raise the one-line error of :func:`make` if ``env_id`` is no registered task (makes none)."""
    _register_optional(env_id)
    if env_id not in gym.registry:
        raise _unknown(env_id, gym.error.NameNotFound(f"no task {env_id!r} is registered"))


def make(env_id: str, **kwargs: Any) -> gym.Env[Any, Any]:
    """``gymnasium.make`` with a one-line error (and suggestions) for an unknown id."""
    _register_optional(env_id)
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
    _register_optional(env_id)
    try:
        return gym.make_vec(env_id, num_envs=n_envs, **kwargs)
    except (gym.error.Error, ImportError) as exc:
        raise _unknown(env_id, exc) from exc
