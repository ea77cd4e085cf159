"""The data contract: trajectories and flat transition batches.

Both types are frozen dataclasses validated on construction; every error names the field and the
shapes involved. ``terminated`` (the MDP reached a terminal state) and ``truncated`` (the episode was
cut short, e.g. by a time limit) are kept apart everywhere, as in Gymnasium's ``step``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from apprentice.errors import DataError

Infos = tuple[Mapping[str, Any], ...]


def _as_array(name: str, value: Any) -> np.ndarray:
    try:
        return np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged lists and the like
        raise DataError(f"{name}: cannot be read as an array ({exc})") from exc


def _readonly(array: np.ndarray) -> np.ndarray:
    """A read-only copy, so a frozen record cannot be changed through its arrays or their owner.

    Arrays that are already read-only and own their memory (a record's own) are not copied again.
    """
    if array.flags.writeable or array.base is not None:
        array = array.copy()
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One episode, or the part of one that was recorded.

    Equality is structural and exact (``==`` compares every array bit for bit, NaN included).
    """

    obs: np.ndarray
    """Observations, shape ``(len + 1, *obs_shape)``: includes the final observation."""

    actions: np.ndarray
    """Actions, shape ``(len, *act_shape)``."""

    rewards: np.ndarray | None = None
    """Rewards, shape ``(len,)``; ``None`` when the demonstrator's reward is unknown."""

    terminated: bool = False
    """Whether the last step reached a terminal state of the MDP."""

    truncated: bool = False
    """Whether the episode was cut short (time limit, or recording stopped) without terminating."""

    infos: Infos | None = field(default=None)
    """Per-step ``info`` dicts returned by ``step``, length ``len``; ``None`` when not recorded."""

    def __post_init__(self) -> None:
        obs = _as_array("Trajectory.obs", self.obs)
        actions = _as_array("Trajectory.actions", self.actions)
        if obs.ndim == 0:
            raise DataError("Trajectory.obs: expected shape (len + 1, *obs_shape), got a scalar")
        if actions.ndim == 0:
            raise DataError("Trajectory.actions: expected shape (len, *act_shape), got a scalar")
        n = len(actions)
        if len(obs) != n + 1:
            raise DataError(
                f"Trajectory.obs: expected {n + 1} observations (len(actions) + 1, the final "
                f"observation included), got shape {obs.shape} with actions of shape {actions.shape}"
            )
        object.__setattr__(self, "obs", _readonly(obs))
        object.__setattr__(self, "actions", _readonly(actions))
        if self.rewards is not None:
            rewards = _as_array("Trajectory.rewards", self.rewards)
            if rewards.shape != (n,):
                raise DataError(
                    f"Trajectory.rewards: expected shape ({n},) to match actions {actions.shape}, "
                    f"got {rewards.shape}"
                )
            object.__setattr__(self, "rewards", _readonly(rewards))
        if self.infos is not None:
            infos = tuple(self.infos)
            if len(infos) != n:
                raise DataError(
                    f"Trajectory.infos: expected {n} info dicts (one per action), got {len(infos)}"
                )
            object.__setattr__(self, "infos", infos)
        object.__setattr__(self, "terminated", bool(self.terminated))
        object.__setattr__(self, "truncated", bool(self.truncated))

    def __len__(self) -> int:
        """Number of steps (actions)."""
        return len(self.actions)

    @property
    def ret(self) -> float:
        """Undiscounted return; raises if the rewards were not recorded."""
        if self.rewards is None:
            raise DataError("Trajectory.rewards: not recorded, so the return is unknown")
        return float(np.sum(self.rewards, dtype=np.float64))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Trajectory):
            return NotImplemented
        return (
            _same(self.obs, other.obs)
            and _same(self.actions, other.actions)
            and _same(self.rewards, other.rewards)
            and self.terminated == other.terminated
            and self.truncated == other.truncated
            and _same_infos(self.infos, other.infos)
        )

    __hash__ = None  # type: ignore[assignment]


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _same_value(a: Any, b: Any) -> bool:
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return a.keys() == b.keys() and all(_same_value(a[k], b[k]) for k in a)
    if isinstance(a, str | bytes) or isinstance(b, str | bytes):
        return bool(a == b)
    return bool(
        np.array_equal(np.asarray(a), np.asarray(b), equal_nan=np.asarray(a).dtype.kind in "fc")
    )


def _same_infos(a: Infos | None, b: Infos | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return len(a) == len(b) and all(_same_value(x, y) for x, y in zip(a, b, strict=True))


@dataclass(frozen=True, eq=False)
class Transitions:
    """A flat batch of transitions ``(obs, action, next_obs)`` drawn from one or more episodes."""

    obs: np.ndarray
    """Observations, shape ``(batch, *obs_shape)``."""

    actions: np.ndarray
    """Actions, shape ``(batch, *act_shape)``."""

    next_obs: np.ndarray
    """Observation after each action, shape ``(batch, *obs_shape)``."""

    terminated: np.ndarray
    """Whether ``next_obs`` is terminal, bool, shape ``(batch,)``: no value to bootstrap from it."""

    truncated: np.ndarray
    """Whether the episode was cut after this step, bool, shape ``(batch,)``; bootstrap from it."""

    rewards: np.ndarray | None = None
    """Rewards, shape ``(batch,)``; ``None`` when unknown."""

    def __post_init__(self) -> None:
        obs = _as_array("Transitions.obs", self.obs)
        if obs.ndim == 0:
            raise DataError("Transitions.obs: expected shape (batch, *obs_shape), got a scalar")
        n = len(obs)
        for name in ("actions", "next_obs", "terminated", "truncated", "rewards"):
            value = getattr(self, name)
            if value is None and name == "rewards":
                continue
            array = _as_array(f"Transitions.{name}", value)
            if array.ndim == 0 or len(array) != n:
                raise DataError(
                    f"Transitions.{name}: expected leading dimension {n} to match obs {obs.shape}, "
                    f"got shape {array.shape}"
                )
            object.__setattr__(self, name, _readonly(array))
        object.__setattr__(self, "obs", _readonly(obs))
        if self.next_obs.shape != obs.shape:
            raise DataError(
                f"Transitions.next_obs: expected shape {obs.shape} like obs, got {self.next_obs.shape}"
            )
        for name in ("terminated", "truncated"):
            array = getattr(self, name)
            if array.shape != (n,) or array.dtype != np.bool_:
                raise DataError(
                    f"Transitions.{name}: expected bool array of shape ({n},), "
                    f"got {array.dtype} array of shape {array.shape}"
                )
        if self.rewards is not None and self.rewards.shape != (n,):
            raise DataError(f"Transitions.rewards: expected shape ({n},), got {self.rewards.shape}")

    def __len__(self) -> int:
        """Number of transitions."""
        return len(self.obs)

    def __getitem__(self, index: slice | np.ndarray | Sequence[int]) -> Transitions:
        """Rows selected by a slice, an index array or a boolean mask."""
        idx = index if isinstance(index, slice) else np.asarray(index)
        return Transitions(
            obs=self.obs[idx],
            actions=self.actions[idx],
            next_obs=self.next_obs[idx],
            terminated=self.terminated[idx],
            truncated=self.truncated[idx],
            rewards=None if self.rewards is None else self.rewards[idx],
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Transitions):
            return NotImplemented
        return all(
            _same(getattr(self, n), getattr(other, n))
            for n in ("obs", "actions", "next_obs", "terminated", "truncated", "rewards")
        )

    __hash__ = None  # type: ignore[assignment]


def flatten(trajectories: Sequence[Trajectory]) -> Transitions:
    """Concatenate trajectories into one batch of transitions.

    Only the last step of a trajectory carries its ``terminated``/``truncated`` flag. Rewards are kept
    when every trajectory has them.
    """
    if not trajectories:
        raise DataError("flatten: no trajectories given")
    terminated = []
    truncated = []
    for traj in trajectories:
        flags = np.zeros((2, len(traj)), dtype=np.bool_)
        if len(traj):
            flags[0, -1] = traj.terminated
            flags[1, -1] = traj.truncated
        terminated.append(flags[0])
        truncated.append(flags[1])
    with_rewards = all(t.rewards is not None for t in trajectories)
    return Transitions(
        obs=np.concatenate([t.obs[:-1] for t in trajectories]),
        actions=np.concatenate([t.actions for t in trajectories]),
        next_obs=np.concatenate([t.obs[1:] for t in trajectories]),
        terminated=np.concatenate(terminated),
        truncated=np.concatenate(truncated),
        rewards=(
            np.concatenate([t.rewards for t in trajectories if t.rewards is not None])
            if with_rewards
            else None
        ),
    )
