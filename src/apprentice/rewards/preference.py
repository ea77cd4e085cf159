"""Rewards learned from comparisons of trajectory fragments: the Bradley–Terry model.

A *fragment* is ``L`` consecutive transitions of one episode. One that reaches a terminal state
before its ``L``-th step is padded with the absorbing state after the end, which earns 0: what an
RL learner values an episode's end at. The reward's level is thereby learned against the end of
an episode (a fragment that drops CartPole's pole early is worse than one that keeps it up, so
being alive earns more than 0), while for fragments that never end only differences matter.

A reward ``r`` gives a fragment the return ``R = sum of r over its real steps``, and the
Bradley–Terry model (Christiano et al. 2017) the probability that ``a`` is preferred to ``b``::

    P(a > b) = sigmoid(R(a) - R(b))

fitted by cross-entropy on answers ``y`` (1: ``a`` preferred, 0: ``b``, 0.5: equal)::

    L = -[y log P(a > b) + (1 - y) log (1 - P(a > b))]

(:func:`preference_loss`). :class:`RewardEnsemble` holds several such rewards, whose disagreement
picks the pairs worth asking about; :class:`EnsembleReward` is their mean as a saved reward, read
by :func:`~apprentice.rewards.learned.load_reward`.
"""

from __future__ import annotations

import copy
import dataclasses
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from apprentice.data.types import Trajectory
from apprentice.errors import UserError
from apprentice.rewards.discriminator import Discriminator
from apprentice.saved import write_model
from apprentice.spaces import space_to_json

KIND = "reward-ensemble"
"""The ``kind`` of a saved :class:`EnsembleReward`."""


def preference_loss(
    returns_a: torch.Tensor, returns_b: torch.Tensor, labels: torch.Tensor
) -> torch.Tensor:
    """The Bradley–Terry cross-entropy of answers ``labels`` (1: ``a`` preferred), mean over pairs."""
    return nn.functional.binary_cross_entropy_with_logits(returns_a - returns_b, labels)


@dataclass(frozen=True)
class Fragments:
    """``n`` fragments of ``length`` steps each, stacked; padding steps are masked out."""

    obs: np.ndarray
    """Shape ``(n, length, *obs_shape)``."""
    actions: np.ndarray
    """Shape ``(n, length, *act_shape)``."""
    next_obs: np.ndarray
    """Shape ``(n, length, *obs_shape)``."""
    mask: np.ndarray
    """Shape ``(n, length)``: True on a real step, False on the absorbing state's padding."""
    returns: np.ndarray
    """Shape ``(n,)``: the env's return over the real steps (NaN where the env's reward is not
    recorded)."""

    def __len__(self) -> int:
        return len(self.mask)

    def take(self, index: np.ndarray) -> Fragments:
        """The fragments at ``index``."""
        return Fragments(
            self.obs[index],
            self.actions[index],
            self.next_obs[index],
            self.mask[index],
            self.returns[index],
        )

    @staticmethod
    def concat(parts: Sequence[Fragments]) -> Fragments:
        """The fragments of ``parts``, in order."""
        return Fragments(*(np.concatenate([getattr(p, f) for p in parts]) for f in _FIELDS))

    def steps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(obs, actions, next_obs)`` of every step of every fragment, flattened in order."""
        n, length = self.mask.shape
        return tuple(  # type: ignore[return-value]
            x.reshape(n * length, *x.shape[2:]) for x in (self.obs, self.actions, self.next_obs)
        )

    def arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """The fields as named arrays (for a checkpoint)."""
        return {f"{prefix}{name}": getattr(self, name) for name in _FIELDS}

    @staticmethod
    def from_arrays(arrays: dict[str, np.ndarray], prefix: str) -> Fragments:
        """The fragments :meth:`arrays` wrote."""
        return Fragments(*(arrays[f"{prefix}{name}"] for name in _FIELDS))


_FIELDS = tuple(f.name for f in dataclasses.fields(Fragments))


def fragment(trajectory: Trajectory, start: int, length: int) -> Fragments:
    """The one fragment of ``length`` steps from step ``start`` of ``trajectory``.

    Past the episode's end the padding repeats the last real step's inputs; the mask keeps them
    out of returns.
    """
    end = min(start + length, len(trajectory.actions))
    pad = length - (end - start)

    def padded(x: np.ndarray) -> np.ndarray:
        return np.concatenate([x, np.repeat(x[-1:], pad, axis=0)])[None] if pad else x[None]

    rewards = trajectory.rewards
    total = np.nan if rewards is None else float(np.sum(rewards[start:end], dtype=np.float64))
    return Fragments(
        padded(trajectory.obs[start:end]),
        padded(trajectory.actions[start:end]),
        padded(trajectory.obs[start + 1 : end + 1]),
        (np.arange(length) < end - start)[None],
        np.array([total]),
    )


def network_returns(network: Any, fragments: Fragments) -> torch.Tensor:
    """One reward network's return of each fragment (its real steps), shape ``(n,)``."""
    r = network(*fragments.steps()).reshape(fragments.mask.shape)
    out: torch.Tensor = (r * torch.from_numpy(fragments.mask).to(r.dtype)).sum(-1)
    return out


def starts(trajectory: Trajectory, length: int) -> int:
    """How many fragments of ``length`` steps start in ``trajectory``.

    An episode that terminated gives one per step (those running past its end are padded with
    the absorbing state); one cut short, by a time limit or the end of the recording, only those
    that fit in it (what came after is unknown).
    """
    n = len(trajectory.actions)
    return n if trajectory.terminated else max(0, n - length + 1)


def sample_fragments(
    trajectories: Sequence[Trajectory], length: int, n: int, rng: np.random.Generator
) -> Fragments:
    """``n`` fragments of ``length`` steps, uniform over every start :func:`starts` allows."""
    counts = np.array([starts(t, length) for t in trajectories], dtype=np.int64)
    if counts.sum() == 0:
        raise UserError(
            f"no fragment of {length} steps fits in episodes of at most "
            f"{max((len(t.actions) for t in trajectories), default=0)} steps that were cut "
            "short; make fragment_length smaller"
        )
    picks = rng.choice(int(counts.sum()), size=n, replace=True)
    bounds = np.cumsum(counts)
    episode = np.searchsorted(bounds, picks, side="right")
    offset = picks - (bounds[episode] - counts[episode])
    return Fragments.concat(
        [
            fragment(trajectories[int(e)], int(s), length)
            for e, s in zip(episode, offset, strict=True)
        ]
    )


class RewardEnsemble(nn.Module):
    """``members`` rewards ``r_k(x)`` over ``(s, a)``, ``(s, s')`` or ``s``.

    Each is a :class:`~apprentice.rewards.discriminator.Discriminator` network, with its own
    initial weights.

    Args:
        observation_space: the env's single observation space.
        action_space: its single action space.
        members: how many rewards.
        reads: what each reads (see :data:`~apprentice.rewards.discriminator.INPUTS`).
        hidden_sizes: hidden widths of each member's MLP.
        activation: its activation.
        seed: seeds the initial weights (member ``k`` with ``seed + k``).
    """

    def __init__(
        self,
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any],
        *,
        members: int = 3,
        reads: str = "state-action",
        hidden_sizes: Sequence[int] = (64, 64),
        activation: str = "tanh",
        seed: int = 0,
    ) -> None:
        super().__init__()
        if members < 1:
            raise UserError(f"a reward ensemble needs at least one member, got {members}")
        self.members = nn.ModuleList(
            Discriminator(
                observation_space,
                action_space,
                reads=reads,
                hidden_sizes=hidden_sizes,
                activation=activation,
                seed=seed + k,
            )
            for k in range(members)
        )
        self.offset: torch.Tensor
        self.scale: torch.Tensor
        self.register_buffer("offset", torch.zeros(()))
        self.register_buffer("scale", torch.ones(()))

    @property
    def first(self) -> Discriminator:
        """Member 0 (the spaces and shape every member shares)."""
        return self.networks()[0]

    def networks(self) -> list[Discriminator]:
        """The members."""
        return [m for m in self.members if isinstance(m, Discriminator)]

    def set_normalization(self, obs: np.ndarray) -> None:
        """Standardise vector observations by the statistics of ``obs`` in every member."""
        for member in self.networks():
            member.set_normalization(obs)

    def forward(self, obs: Any, actions: Any = None, next_obs: Any = None) -> torch.Tensor:
        """Each member's reward of a batch of transitions, shape ``(members, batch)``."""
        return torch.stack([member(obs, actions, next_obs) for member in self.members])

    def fragment_returns(self, fragments: Fragments) -> torch.Tensor:
        """Each member's return of each fragment (its real steps), shape ``(members, n)``."""
        r = self(*fragments.steps()).reshape(len(self.members), *fragments.mask.shape)
        mask = torch.from_numpy(fragments.mask).to(r.dtype)
        returns: torch.Tensor = (r * mask).sum(-1)
        return returns

    def preference_probabilities(self, a: Fragments, b: Fragments) -> torch.Tensor:
        """Each member's ``P(a_i > b_i)``, shape ``(members, n)``."""
        return torch.sigmoid(self.fragment_returns(a) - self.fragment_returns(b))

    def rescale(self, fragments: Fragments) -> None:
        """Set how :class:`EnsembleReward` shifts and divides the mean reward, from ``fragments``.

        A learner sees rewards of about unit size, whatever the fit's scale. Where some fragment
        ran into an episode's end, the reward's level is learned (being alive against the
        absorbing state's 0) and kept: the rewards are divided by their root mean square. Where
        none did, the level means nothing and would only swell the learner's values: the
        rewards are standardised.
        """
        with torch.no_grad():
            r = self(*fragments.steps()).mean(0)
            real = r[torch.from_numpy(fragments.mask.reshape(-1))].double()
            ended = not bool(fragments.mask.all())
            offset = 0.0 if ended else float(real.mean())
            spread = float((real - offset).pow(2).mean().sqrt())
            self.offset.fill_(offset)
            self.scale.fill_(spread if spread > 1e-8 else 1.0)

    def reward(self, obs: Any, actions: Any = None, next_obs: Any = None) -> torch.Tensor:
        """The members' mean reward, shifted and scaled as :meth:`rescale` set."""
        r: torch.Tensor = (self(obs, actions, next_obs).mean(0) - self.offset) / self.scale
        return r


class EnsembleReward:
    """``r(x) = (mean_k r_k(x) - offset) / scale``: a :class:`RewardEnsemble` as a saved reward.

    Args:
        ensemble: the ensemble (copied, so later training of the original does not change it).
        source: what trained it ("preferences", "trex"), recorded in the saved config.
    """

    kind = KIND

    def __init__(self, ensemble: RewardEnsemble, *, source: str = "") -> None:
        self.ensemble = copy.deepcopy(ensemble).eval()
        self.source = source

    @property
    def observation_space(self) -> Any:
        """The observation space the reward reads."""
        return self.ensemble.first.observation_space

    @property
    def action_space(self) -> Any:
        """The action space it was trained with."""
        return self.ensemble.first.action_space

    def __call__(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, terminated: np.ndarray
    ) -> np.ndarray:
        """Rewards of a batch of transitions (``terminated`` unused), float32, shape ``(batch,)``."""
        with torch.no_grad():
            r = self.ensemble.reward(obs, actions, next_obs)
        out: np.ndarray = r.numpy().astype(np.float32)
        return out

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write to folder ``path``; refuses to replace one unless ``overwrite``."""
        first = self.ensemble.first
        config = {
            "kind": KIND,
            "source": self.source,
            "observation_space": space_to_json(first.observation_space),
            "action_space": space_to_json(first.action_space),
            "members": len(self.ensemble.members),
            "reads": first.reads,
            "hidden_sizes": list(first.hidden_sizes),
            "activation": first.activation,
        }
        return write_model(
            Path(path), config, self.ensemble.state_dict(), overwrite=overwrite, noun="reward"
        )


def load_ensemble(
    config: dict[str, Any],
    tensors: dict[str, torch.Tensor],
    observation_space: Any,
    action_space: Any,
) -> EnsembleReward:
    """The :class:`EnsembleReward` a saved config and its tensors describe."""
    from apprentice.saved import load_weights

    ensemble = RewardEnsemble(
        observation_space,
        action_space,
        members=int(config["members"]),
        reads=str(config["reads"]),
        hidden_sizes=tuple(config["hidden_sizes"]),
        activation=str(config["activation"]),
    )
    load_weights(ensemble, tensors)
    return EnsembleReward(ensemble, source=str(config.get("source", "")))
