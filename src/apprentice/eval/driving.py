"""Driving metrics of the Duckietown thesis (the AI Driving Olympics' lane-following scores), on any track.

Each episode is the car's positions ``(T + 1, 2)`` (the start, then after each of its ``T``
steps) and whether each one is on the drivable surface;
the track is its centre line, a closed polyline ``(N, 2)`` traversed in the driving direction.
Per episode:

- **survival time**: seconds until the episode terminated (a crash, leaving the road where that
  ends the episode), or its whole length when it was not cut short;
- **distance travelled**: *new* progress (in the track's units) along the centre line while on the road. The
  position is projected onto the centre line and its arc length unwrapped over laps; only
  steps that push that arc length past its highest value so far count (a high-water mark), so
  circling, reversing and driving back over covered ground add nothing, and ground gained
  off the road is not counted;
- **lateral deviation**: the mean distance from the centre line over the steps;
- **major infractions**: seconds spent off the drivable surface.

The Duckietown thesis reports the median of each over 5 episodes: :func:`summarize_driving`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from apprentice.data.rollout import bind_to
from apprentice.envs import make
from apprentice.envs.driving import car_state, centerline, lap_length, project
from apprentice.errors import UserError
from apprentice.eval.evaluate import recorded
from apprentice.eval.metrics import Measured, register_metric

__all__ = [
    "DrivenEpisode",
    "DrivingMetrics",
    "DrivingRecorder",
    "drive",
    "driving_metrics",
    "lap_length",
    "project",
    "render_episode",
    "summarize_driving",
]


@dataclass(frozen=True)
class DrivingMetrics:
    """One episode's (or the median of several episodes') driving metrics."""

    survival_time: float
    """Seconds until the episode terminated, or its length."""
    distance: float
    """New progress along the centre line, on the road (see the module docs)."""
    lateral_deviation: float
    """Mean distance from the centre line."""
    infractions: float
    """Seconds spent off the drivable surface."""

    def to_dict(self) -> dict[str, float]:
        """The metrics as a plain dict."""
        return asdict(self)


def driving_metrics(
    positions: np.ndarray,
    on_road: np.ndarray,
    centerline: np.ndarray,
    *,
    dt: float,
) -> DrivingMetrics:
    """The metrics of one episode (see the module docs).

    Args:
        positions: the car's start position and its position after each of the episode's
            ``T`` steps, ``(T + 1, 2)``, in the centre line's units.
        on_road: whether each position is on the drivable surface, ``(T + 1,)``.
        centerline: the track's centre line, a closed loop in the driving direction.
        dt: seconds per step. The recorded steps end where the episode ended, so its survival
            time is ``T * dt`` whether it crashed or ran to its time limit.
    """
    pos = np.asarray(positions, dtype=np.float64)
    road = np.asarray(on_road, dtype=bool).reshape(-1)
    if pos.ndim != 2 or pos.shape[1] != 2 or len(pos) == 0:
        raise UserError(f"positions: expected (T + 1 >= 1, 2), got {pos.shape}")
    if len(road) != len(pos):
        raise UserError(f"on_road: {len(road)} flags for {len(pos)} positions")
    if not dt > 0:
        raise UserError(f"dt must be positive, got {dt}")
    lap = lap_length(centerline)
    s, dist = project(pos, centerline)
    # unwrap the arc length over laps: a step never moves more than half a lap
    step = np.diff(s)
    step = (step + lap / 2) % lap - lap / 2
    unwrapped = np.concatenate([[s[0]], s[0] + np.cumsum(step)])
    gains = np.diff(np.maximum.accumulate(unwrapped))  # new ground of each step, >= 0
    distance = gains[road[1:] & road[:-1]].sum()
    return DrivingMetrics(
        survival_time=(len(pos) - 1) * dt,
        distance=float(distance),
        lateral_deviation=float(dist.mean()),
        infractions=float((~road).sum() * dt),
    )


def summarize_driving(episodes: Sequence[DrivingMetrics]) -> DrivingMetrics:
    """The median of each metric over ``episodes`` (the Duckietown thesis reports medians over 5)."""
    if not episodes:
        raise UserError("summarize_driving: no episodes")
    return DrivingMetrics(
        **{
            name: float(np.median([getattr(e, name) for e in episodes]))
            for name in ("survival_time", "distance", "lateral_deviation", "infractions")
        }
    )


@dataclass(frozen=True)
class DrivenEpisode:
    """One evaluation episode: its metrics, the path driven and the track it was driven on."""

    metrics: DrivingMetrics
    path: np.ndarray
    """Positions ``(T + 1, 2)``."""
    track: np.ndarray
    """The centre line ``(N, 2)``."""
    track_seed: int | None
    """The seed the track was built from, when the env says (``info["track"]``)."""


class DrivingRecorder(gym.Wrapper[Any, Any, Any, Any]):
    """Records a CarRacing car's positions and road contact, and reports the episode's metrics.

    The last step's ``info["driving"]`` holds its :class:`DrivingMetrics` as a dict and
    ``info["driven"]`` the :class:`DrivenEpisode` (with the path and the track); :attr:`last`
    holds the metrics themselves.
    """

    def __init__(self, env: gym.Env[Any, Any]):
        super().__init__(env)
        self._positions: list[np.ndarray] = []
        self._on_road: list[bool] = []
        self._line = np.zeros((0, 2))
        self.dt = 1.0 / float(env.metadata.get("render_fps", 50))
        self._track_seed: int | None = None
        self.last: DrivingMetrics | None = None
        """The metrics of the last finished episode."""

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset and start recording at the start position."""
        obs, info = self.env.reset(**kwargs)
        self._track_seed = info.get("track")
        self._line = centerline(self.env)
        state = car_state(self.env)
        self._positions, self._on_road = [state.position], [state.on_road]
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step and record; at the episode's end add ``info["driving"]``."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        state = car_state(self.env)
        self._positions.append(state.position)
        self._on_road.append(state.on_road)
        if terminated or truncated:
            self.last = driving_metrics(
                np.array(self._positions), np.array(self._on_road), self._line, dt=self.dt
            )
            episode = DrivenEpisode(
                self.last, np.array(self._positions), self._line, self._track_seed
            )
            info = {**info, "driving": self.last.to_dict(), "driven": episode}
        return obs, reward, terminated, truncated, info


def drive(
    policy: Any,
    env_id: str,
    episodes: int = 5,
    *,
    n_envs: int = 5,
    seed: int = 0,
    deterministic: bool = True,
    progress: bool = False,
    **env_kwargs: Any,
) -> list[DrivenEpisode]:
    """Drive ``episodes`` episodes of ``policy`` in ``env_id`` and measure each.

    ``env_kwargs`` go to ``gymnasium.make`` (``tracks="eval"`` drives
    ``apprentice/LaneFollowing-v0``'s held-out tracks). The Duckietown thesis's figures are
    ``summarize_driving([e.metrics for e in drive(...)])`` over 5 episodes.
    """
    return recorded(
        policy,
        env_id,
        episodes,
        recorder=DrivingRecorder,
        key="driven",
        n_envs=n_envs,
        seed=seed,
        deterministic=deterministic,
        progress=progress,
        **env_kwargs,
    )


def render_episode(
    policy: Any,
    env_id: str,
    path: str | Any,
    *,
    seed: int = 0,
    max_steps: int = 1000,
    every: int = 2,
    deterministic: bool = True,
    **env_kwargs: Any,
) -> DrivingMetrics | None:
    """Write one episode of ``policy`` as an animated GIF (every ``every``-th frame, Pillow).

    Returns the episode's driving metrics when the env is a CarRacing one, else None.
    """
    from PIL import Image

    target = Path(path)
    if target.suffix.lower() != ".gif":
        raise UserError(f"{target}: the rendering is written as a GIF; give a path ending in .gif")
    env = make(env_id, render_mode="rgb_array", **env_kwargs)
    driving = _is_car_racing(env)
    if driving:
        env = DrivingRecorder(env)
    try:
        bind_to(policy, env)
        if hasattr(policy, "seed"):
            policy.seed(seed)
        obs, _ = env.reset(seed=seed)
        frames = []
        for t in range(max_steps):
            if t % every == 0:
                frames.append(Image.fromarray(np.asarray(env.render())))
            action = np.asarray(policy.act(np.asarray(obs)[None], deterministic=deterministic))[0]
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        last = env.last if isinstance(env, DrivingRecorder) else None
    finally:
        env.close()
    target.parent.mkdir(parents=True, exist_ok=True)
    fps = float(env.metadata.get("render_fps", 50)) / every
    frames[0].save(
        target, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0
    )
    return last


def _is_car_racing(env: gym.Env[Any, Any]) -> bool:
    return callable(getattr(env.unwrapped, "_create_track", None))  # CarRacing, before a reset too


def _driving(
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
    """The ``driving`` metric: :func:`drive`, each episode and the medians."""
    driven = drive(
        policy,
        env_id,
        episodes,
        n_envs=n_envs,
        seed=seed,
        deterministic=deterministic,
        progress=progress,
        **env_kwargs,
    )
    rows = [
        {"episode": i, "track": e.track_seed, **e.metrics.to_dict()} for i, e in enumerate(driven)
    ]
    median = summarize_driving([e.metrics for e in driven]).to_dict()
    return Measured(
        figures={k: float(v) for k, v in median.items()},
        rows=[*rows, {"episode": "median", "track": "", **median}],
        data={"median": median, "episodes": rows},
        episodes=list(driven),
    )


register_metric(
    "driving",
    summary="Duckietown lane following's survival time, distance, lateral deviation and "
    "time off the road, medians over episodes; CarRacing",
    headline="distance",
    measure=_driving,
    most_envs=5,
)
