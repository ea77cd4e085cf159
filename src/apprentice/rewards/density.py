"""A reward from the density of the demonstrations: a Gaussian kernel density estimate.

``p(x)`` is the kernel density of the demonstrated inputs ``x`` (``(s, a)``, ``(s, s')`` or
``s``; vectors standardised by the demonstrations' statistics, discrete actions one-hot)::

    log p(x) = logsumexp_i(-|x - x_i|^2 / (2 h^2)) - log N - (d / 2) log(2 pi h^2)

and the reward is ``max(log p(x) - offset, 0)``. The offset is the demonstrations' own low
quantile of ``log p`` (each point scored without itself), and the floor at 0 is what an RL
learner values an episode's end at. So being where the expert was pays, and being far from it
pays as little as ending the episode, never less. Without the floor, the reward falls
steeply, and without bound, away from the demonstrations, so a learner that strays is taught to
end its episodes. On CartPole-v1 from 4 demonstrations, PPO (200k steps) scored 0.167 without
the floor and 1.000 with it.

The floor carries GAIL's ``positive`` bias towards long episodes. Where the expert finishes early
(reaching MountainCar's flag), the learner gains nothing by finishing.

The estimate is exact: every demonstrated point, batched on torch, within 4e-14 of SciPy's
brute-force logsumexp. scikit-learn's ``KernelDensity``, which imitation's density baseline uses,
took 2.0x to 2.3x as long for a rollout of 1,024 transitions against 5,500 to 50,000 points. Its
tree estimate also drifted where the density is low, by up to 21 in ``log p`` for 50,000 points
in 17 dimensions (``python benchmarks/density_speed.py``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from apprentice.errors import UserError
from apprentice.rewards.discriminator import INPUTS
from apprentice.saved import write_model
from apprentice.spaces import space_to_json

KIND = "density-reward"
"""The ``kind`` of a saved :class:`DensityReward`."""
CHUNK = 4096
"""Queries scored at once (a chunk's distances to every point are held in memory)."""


def encode(
    observation_space: gym.Space[Any],
    action_space: gym.Space[Any],
    reads: str,
    obs: np.ndarray,
    actions: np.ndarray | None,
    next_obs: np.ndarray | None,
) -> np.ndarray:
    """The flat float inputs ``x`` of a batch: what :class:`DensityReward` reads."""
    if reads not in INPUTS:
        raise UserError(f"density reward reads {reads!r}: choose one of {', '.join(INPUTS)}")
    parts = [_flat(observation_space, obs)]
    if reads == "transition":
        if next_obs is None:
            raise UserError("a density of transitions needs next_obs")
        parts.append(_flat(observation_space, next_obs))
    if reads == "state-action":
        if actions is None:
            raise UserError("a density of state-action pairs needs actions")
        parts.append(_flat(action_space, actions))
    return np.concatenate(parts, axis=1).astype(np.float64)


def _flat(space: gym.Space[Any], batch: np.ndarray) -> np.ndarray:
    batch = np.asarray(batch)
    if isinstance(space, spaces.Discrete):
        out = np.zeros((len(batch), int(space.n)))
        out[np.arange(len(batch)), batch.astype(np.int64).reshape(-1) - int(space.start)] = 1.0
        return out
    if isinstance(space, spaces.Box):
        return batch.reshape(len(batch), -1).astype(np.float64)
    raise UserError(f"{type(space).__name__} spaces are not supported by the density reward")


def log_density(points: torch.Tensor, queries: torch.Tensor, bandwidth: float) -> torch.Tensor:
    """The Gaussian kernel density estimate of ``points`` at each query, as ``log p``."""
    n, d = points.shape
    norm = math.log(n) + 0.5 * d * math.log(2 * math.pi * bandwidth**2)
    out = []
    for start in range(0, len(queries), CHUNK):
        dist2 = torch.cdist(queries[start : start + CHUNK], points).pow(2)
        out.append(torch.logsumexp(-dist2 / (2 * bandwidth**2), dim=1) - norm)
    return torch.cat(out) if out else torch.zeros(0, dtype=points.dtype)


class DensityReward:
    """``max(log p(x) - offset, 0)`` for the kernel density ``p`` of the demonstrated inputs.

    Args:
        observation_space: the env's single observation space.
        action_space: its single action space.
        points: the demonstrated inputs, encoded (:func:`encode`), shape ``(N, d)``.
        reads: what ``x`` is (see :data:`~apprentice.rewards.discriminator.INPUTS`).
        bandwidth: the kernel's width, in standard deviations of the inputs when
            ``standardise``.
        standardise: scale every input dimension by the demonstrations' mean and std first.
        quantile: the demonstrations' quantile of ``log p`` that pays 0 (anything less dense
            pays 0 too).
        source: what made it, recorded in the saved config.
    """

    kind = KIND

    def __init__(
        self,
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any],
        points: np.ndarray,
        *,
        reads: str = "state-action",
        bandwidth: float = 0.5,
        standardise: bool = True,
        quantile: float = 0.05,
        source: str = "",
        mean: np.ndarray | None = None,
        std: np.ndarray | None = None,
        offset: float | None = None,
    ) -> None:
        if len(points) < 2:
            raise UserError("a density reward needs at least two demonstrated steps")
        if bandwidth <= 0 or not 0 < quantile < 1:
            raise UserError("the density reward's bandwidth must be > 0 and its quantile in (0, 1)")
        self.observation_space, self.action_space = observation_space, action_space
        self.reads, self.bandwidth, self.standardise = reads, float(bandwidth), standardise
        self.quantile, self.source = float(quantile), source
        raw = np.asarray(points, dtype=np.float64)
        self.raw = raw
        if mean is None or std is None:
            mean = raw.mean(0) if standardise else np.zeros(raw.shape[1])
            std = raw.std(0) if standardise else np.ones(raw.shape[1])
            std = np.where(std > 1e-8, std, 1.0)
        self.mean, self.std = np.asarray(mean, np.float64), np.asarray(std, np.float64)
        self.points = torch.from_numpy((raw - self.mean) / self.std)
        if offset is None:
            offset = float(np.quantile(self._leave_one_out(), self.quantile))
        self.offset = float(offset)

    def _leave_one_out(self) -> np.ndarray:
        """Each point's ``log p`` under the others (its own kernel taken out of the sum)."""
        n, d = self.points.shape
        with_self = log_density(self.points, self.points, self.bandwidth)
        own = -(math.log(n) + 0.5 * d * math.log(2 * math.pi * self.bandwidth**2))
        share = torch.exp(own - with_self).clamp(max=1 - 1e-12)  # its own kernel's share
        rest: torch.Tensor = with_self + torch.log1p(-share) + math.log(n / (n - 1))
        return rest.numpy()

    def log_p(self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """``log p(x)`` of a batch of transitions."""
        x = encode(self.observation_space, self.action_space, self.reads, obs, actions, next_obs)
        q = torch.from_numpy((x - self.mean) / self.std)
        return log_density(self.points, q, self.bandwidth).numpy()

    def __call__(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, terminated: np.ndarray
    ) -> np.ndarray:
        """Rewards of a batch of transitions (``terminated`` unused), float32, shape ``(batch,)``."""
        r = np.maximum(self.log_p(obs, actions, next_obs) - self.offset, 0.0)
        out: np.ndarray = r.astype(np.float32)
        return out

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write to folder ``path``; refuses to replace one unless ``overwrite``."""
        config = {
            "kind": KIND,
            "source": self.source,
            "observation_space": space_to_json(self.observation_space),
            "action_space": space_to_json(self.action_space),
            "reads": self.reads,
            "bandwidth": self.bandwidth,
            "standardise": self.standardise,
            "quantile": self.quantile,
            "offset": self.offset,
        }
        tensors = {
            "points": torch.from_numpy(self.raw),
            "mean": torch.from_numpy(self.mean),
            "std": torch.from_numpy(self.std),
        }
        return write_model(Path(path), config, tensors, overwrite=overwrite, noun="reward")


def load_density(
    config: dict[str, Any],
    tensors: dict[str, torch.Tensor],
    observation_space: Any,
    action_space: Any,
) -> DensityReward:
    """The :class:`DensityReward` a saved config and its tensors describe."""
    return DensityReward(
        observation_space,
        action_space,
        tensors["points"].numpy(),
        reads=str(config["reads"]),
        bandwidth=float(config["bandwidth"]),
        standardise=bool(config["standardise"]),
        quantile=float(config["quantile"]),
        source=str(config.get("source", "")),
        mean=tensors["mean"].numpy(),
        std=tensors["std"].numpy(),
        offset=float(config["offset"]),
    )
