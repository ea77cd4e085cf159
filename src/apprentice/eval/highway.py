"""Highway metrics (issue 8): collisions, speed and merge success per episode, and their means.

:class:`HighwayRecorder` adds an episode's :class:`HighwayMetrics` to its last ``info``;
:func:`summarize_highway` averages them over episodes and :func:`drive_highway` runs a policy
and returns each episode's. They read highway-env's simulator through
:mod:`apprentice.envs.highway`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from apprentice.envs.highway import highway_sim, is_merge, on_ramp
from apprentice.errors import UserError
from apprentice.eval.evaluate import recorded
from apprentice.eval.metrics import Measured, register_metric

__all__ = [
    "HighwayMetrics",
    "HighwayRecorder",
    "HighwaySummary",
    "drive_highway",
    "summarize_highway",
]


@dataclass(frozen=True)
class HighwayMetrics:
    """One episode's outcome.

    ``merged``: on a merge env (merge-v0 and the other ``MergeEnv`` ids), the episode
    terminated with the ego past the merge (x > 370 m on merge-v0), on the main road (not the
    ramp or its acceleration lane, which ends at an obstacle) and without a collision; an episode
    cut short by a time limit has not merged. On other highway-env envs (highway-fast-v0) it
    means only that the ego did not collide.
    """

    collided: bool
    """The ego crashed (into a vehicle or an obstacle)."""
    mean_speed: float
    """Mean of the ego's speed (m/s) after each step."""
    merged: bool
    """See the class docs."""
    episode_return: float
    """Sum of the env's rewards."""
    length: int
    """Steps (decisions)."""

    def to_dict(self) -> dict[str, Any]:
        """``{"collided", "mean_speed", "merged", "return", "length"}`` as plain Python values."""
        return {
            "collided": self.collided,
            "mean_speed": self.mean_speed,
            "merged": self.merged,
            "return": self.episode_return,
            "length": self.length,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> HighwayMetrics:
        """The inverse of :meth:`to_dict` (for ``info["highway"]``)."""
        try:
            return cls(
                collided=bool(data["collided"]),
                mean_speed=float(data["mean_speed"]),
                merged=bool(data["merged"]),
                episode_return=float(data["return"]),
                length=int(data["length"]),
            )
        except KeyError as exc:
            raise UserError(
                f"highway metrics: missing {exc.args[0]!r}; expected the keys "
                "collided, mean_speed, merged, return, length (HighwayRecorder's info['highway'])"
            ) from exc


class HighwayRecorder(gym.Wrapper[Any, Any, Any, Any]):
    """Records the ego's speed and the rewards; the episode's last ``info`` gets its metrics.

    At the end of an episode (terminated or truncated) ``info["highway"]`` holds
    :meth:`HighwayMetrics.to_dict` and ``info["is_success"]`` its ``merged`` flag, which
    :func:`apprentice.evaluate` reports as the success rate; :attr:`last` holds the metrics.
    """

    def __init__(self, env: gym.Env[Any, Any]):
        super().__init__(env)
        highway_sim(env)
        self._speeds: list[float] = []
        self._return = 0.0
        self.last: HighwayMetrics | None = None
        """The metrics of the last finished episode."""

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset and start a new record."""
        obs, info = self.env.reset(**kwargs)
        self._speeds, self._return = [], 0.0
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step and record; at the episode's end add ``info["highway"]`` and ``is_success``."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        inner = highway_sim(self.env)
        self._speeds.append(float(inner.vehicle.speed))
        self._return += float(reward)
        if terminated or truncated:
            collided = bool(inner.vehicle.crashed)
            if is_merge(inner):
                merged = bool(terminated) and not collided and not on_ramp(inner)
            else:
                merged = not collided
            self.last = HighwayMetrics(
                collided=collided,
                mean_speed=float(np.mean(self._speeds)),
                merged=merged,
                episode_return=self._return,
                length=len(self._speeds),
            )
            info = {**info, "highway": self.last.to_dict(), "is_success": merged}
        return obs, reward, terminated, truncated, info


@dataclass(frozen=True)
class HighwaySummary:
    """Means over episodes of :class:`HighwayMetrics`."""

    n_episodes: int
    collision_rate: float
    """Fraction of episodes in which the ego collided."""
    mean_speed: float
    """Mean over episodes of each episode's mean speed (m/s)."""
    merge_rate: float
    """Fraction of episodes that merged (see :class:`HighwayMetrics`)."""
    mean_return: float
    mean_length: float

    def to_dict(self) -> dict[str, Any]:
        """The summary as a plain dict."""
        return {
            "n_episodes": self.n_episodes,
            "collision_rate": self.collision_rate,
            "mean_speed": self.mean_speed,
            "merge_rate": self.merge_rate,
            "mean_return": self.mean_return,
            "mean_length": self.mean_length,
        }


def summarize_highway(episodes: Sequence[HighwayMetrics | Mapping[str, Any]]) -> HighwaySummary:
    """Collision rate, mean speed, merge success rate and mean return over ``episodes``.

    Each episode is a :class:`HighwayMetrics` or the dict of an episode's ``info["highway"]``.
    """
    if not episodes:
        raise UserError("summarize_highway: no episodes")
    rows = [e if isinstance(e, HighwayMetrics) else HighwayMetrics.from_dict(e) for e in episodes]
    return HighwaySummary(
        n_episodes=len(rows),
        collision_rate=float(np.mean([r.collided for r in rows])),
        mean_speed=float(np.mean([r.mean_speed for r in rows])),
        merge_rate=float(np.mean([r.merged for r in rows])),
        mean_return=float(np.mean([r.episode_return for r in rows])),
        mean_length=float(np.mean([r.length for r in rows])),
    )


def drive_highway(
    policy: Any,
    env_id: str,
    episodes: int = 20,
    *,
    n_envs: int = 4,
    seed: int = 0,
    deterministic: bool = True,
    progress: bool = False,
    **env_kwargs: Any,
) -> list[HighwayMetrics]:
    """Drive ``episodes`` episodes of ``policy`` in ``env_id`` and return each one's metrics.

    The env is ``n_envs`` (at most ``episodes``) :class:`HighwayRecorder`-wrapped copies in a
    :class:`~gymnasium.vector.SyncVectorEnv`, so that a simulator expert such as
    ``scripted:idm-mobil`` can drive them; ``env_kwargs`` go to ``gymnasium.make`` (``config=``
    for highway-env's settings). Episodes are seeded as :func:`apprentice.data.collect` seeds
    them from ``seed``.
    """
    rows = recorded(
        policy,
        env_id,
        episodes,
        recorder=HighwayRecorder,
        key="highway",
        n_envs=n_envs,
        seed=seed,
        deterministic=deterministic,
        progress=progress,
        **env_kwargs,
    )
    return [HighwayMetrics.from_dict(row) for row in rows]


def _highway(
    policy: Any,
    env_id: str,
    episodes: int,
    *,
    n_envs: int,
    seed: int,
    deterministic: bool,
    progress: bool = False,
    **env_kwargs: Any,
) -> Measured:
    """The ``highway`` metric: :func:`drive_highway`, summarized."""
    driven = drive_highway(
        policy,
        env_id,
        episodes,
        n_envs=n_envs,
        seed=seed,
        deterministic=deterministic,
        progress=progress,
        **env_kwargs,
    )
    summary = summarize_highway(driven).to_dict()
    return Measured(
        figures={k: float(v) for k, v in summary.items()},
        rows=[{"metric": k, "value": v} for k, v in summary.items()],
        data={"summary": summary, "episodes": [e.to_dict() for e in driven]},
        episodes=list(driven),
    )


register_metric(
    "highway",
    summary="collision rate, mean speed, merge success; highway-env",
    headline="mean_return",
    measure=_highway,
    most_envs=5,
)
