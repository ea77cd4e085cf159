"""Constant policies, named ``constant:ACTION``: the same action in every state.

A reference a learner is measured against: a learner whose figures equal a constant policy's
has learned that action (merge-v0's ``constant:1``, always IDLE, keeps 25 m/s; ``constant:4``,
always SLOWER, falls back to the traffic's 20 m/s). ``ACTION`` is written as the action space
holds it: one whole number for ``Discrete``, one per component (comma-separated) for
``MultiDiscrete`` and ``MultiBinary``, one number per component for ``Box`` (CarRacing's
``constant:0,0.3,0``: straight ahead, a little throttle, no brake).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from apprentice.errors import UserError
from apprentice.nn.policy import FunctionPolicy

PREFIX = "constant:"


def constant_policy(
    text: str, observation_space: gym.Space[Any], action_space: gym.Space[Any]
) -> FunctionPolicy:
    """The policy that always takes the action ``text`` (``"1"``, ``"0,0.3,0"``) names."""
    action = parse_action(text, action_space)
    return FunctionPolicy(
        lambda obs: np.broadcast_to(action, (len(obs), *action.shape)).copy(),
        observation_space,
        action_space,
    )


def parse_action(text: str, space: gym.Space[Any]) -> np.ndarray:
    """The action of ``space`` that ``text`` writes, checked to lie in it."""
    where = f"{PREFIX}{text}"
    parts = [p for p in text.replace(",", " ").split() if p]
    if isinstance(space, gym.spaces.Discrete | gym.spaces.MultiDiscrete | gym.spaces.MultiBinary):
        try:
            values = [int(p) for p in parts]
        except ValueError:
            raise UserError(
                f"{where}: {space} takes whole numbers, e.g. {_example(space)}"
            ) from None
    elif isinstance(space, gym.spaces.Box):
        try:
            values = [float(p) for p in parts]  # type: ignore[misc]
        except ValueError:
            raise UserError(f"{where}: {space} takes numbers, e.g. {_example(space)}") from None
    else:
        raise UserError(f"{where}: a constant action of {space} cannot be written")
    shape = () if isinstance(space, gym.spaces.Discrete) else tuple(space.shape or ())
    if len(values) != int(np.prod(shape)):
        raise UserError(
            f"{where}: {space} takes {int(np.prod(shape))} number(s), got {len(values)}; "
            f"e.g. {_example(space)}"
        )
    action = np.asarray(values, dtype=space.dtype).reshape(shape)
    if not space.contains(action):
        raise UserError(f"{where}: not an action of {space}")
    return action


def _example(space: gym.Space[Any]) -> str:
    """``constant:`` and an action of ``space`` (its lowest)."""
    if isinstance(space, gym.spaces.Discrete):
        return f"{PREFIX}{int(space.start)}"
    if isinstance(space, gym.spaces.Box):
        low = np.where(np.isfinite(space.low), space.low, 0.0).ravel()
        return PREFIX + ",".join(f"{v:g}" for v in low)
    return PREFIX + ",".join("0" for _ in range(int(np.prod(space.shape or ()))))
