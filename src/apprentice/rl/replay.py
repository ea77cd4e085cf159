"""What the off-policy learners (DQN, SAC, TD3) share: a replay buffer and Polyak averaging.

The buffer keeps transitions ``(s, a, r, s', terminated)`` in preallocated NumPy arrays and draws
uniform minibatches. Given a ``reward_fn`` when sampling, it relabels the minibatch with it: an
adversarial or IRL reward changes while the buffer still holds transitions collected under its
older versions, so the learner must see the current reward of every replayed transition, not
the one stored when it was collected.

:class:`OffPolicyLearner` is what imitation may change in an off-policy learner, through its
methods: where minibatches come from (:meth:`~OffPolicyLearner.draw_from`: a
:class:`MixedReplay` puts a share of demonstrations in every minibatch, SQIL's and IQ-Learn's
balanced sampling, with an ``expert`` column saying which rows are), the loss its critic fits
(:meth:`~OffPolicyLearner.fit_critic_with`: IQ-Learn's objective) and the soft values it reads
back (:meth:`~OffPolicyLearner.soft_q`); DAC trains its discriminator on the learner's own
:attr:`~OffPolicyLearner.buffer`.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from apprentice.data.types import Transitions
from apprentice.rl.common import RewardFn, Rollout, call_reward_fn
from apprentice.rl.learner import Learner


def polyak(target: nn.Module, online: nn.Module, tau: float) -> None:
    """``theta' <- tau theta + (1 - tau) theta'`` over parameters and float buffers."""
    pairs = list(zip(target.state_dict().values(), online.state_dict().values(), strict=True))
    blend = [(t, o) for t, o in pairs if tau < 1.0 and t.is_floating_point()]
    with torch.no_grad():
        for t, o in pairs:
            if tau >= 1.0 or not t.is_floating_point():
                t.copy_(o)
        if blend:  # one fused lerp over every tensor
            torch._foreach_lerp_([t for t, _ in blend], [o for _, o in blend], tau)


def rollout_transitions(rollout: Rollout, reward_fn: RewardFn | None) -> Transitions:
    """A rollout's real transitions (``NEXT_STEP`` reset steps left out), rewards by ``reward_fn``.

    A step that reaches a terminal state exactly at a time limit is terminated only: a terminal
    state is terminal, limit or not.
    """
    valid = rollout.valid
    obs, next_obs = rollout.obs[:-1].numpy()[valid], rollout.next_obs()[valid]
    actions, terminated = rollout.env_actions[valid], rollout.terminated[valid]
    if reward_fn is not None:
        rewards = call_reward_fn(reward_fn, obs, actions, next_obs, terminated)
    else:
        rewards = rollout.rewards[valid]
    return Transitions(
        obs=obs,
        actions=actions,
        next_obs=next_obs,
        terminated=terminated,
        truncated=rollout.truncated[valid] & ~terminated,
        rewards=rewards,
    )


class ReplayBuffer:
    """A circular buffer of transitions in preallocated NumPy arrays.

    Args:
        capacity: transitions held; the oldest are overwritten first.
        observation_space: the env's single observation space.
        action_space: the env's single action space (default: scalar integer actions, DQN's).
    """

    FIELDS = ("obs", "actions", "rewards", "next_obs", "terminated")

    def __init__(
        self,
        capacity: int,
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any] | None = None,
    ) -> None:
        shape = tuple(observation_space.shape or ())
        dtype = observation_space.dtype or np.float32
        self.capacity = capacity
        self.obs = np.zeros((capacity, *shape), dtype=dtype)
        self.next_obs = np.zeros((capacity, *shape), dtype=dtype)
        if action_space is None:
            self.actions = np.zeros(capacity, dtype=np.int64)
        else:
            act_shape = tuple(action_space.shape or ())
            self.actions = np.zeros((capacity, *act_shape), dtype=action_space.dtype or np.int64)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=bool)
        self.pos = 0
        """Index the next transition is written to."""
        self.size = 0
        """Transitions held (at most ``capacity``)."""

    def add(self, batch: Transitions) -> None:
        """Append ``batch`` (which must carry rewards), overwriting the oldest rows once full."""
        if batch.rewards is None:
            raise ValueError("replay buffer: transitions without rewards")
        n = len(batch)
        if n == 0:
            return
        idx = (self.pos + np.arange(n)) % self.capacity
        if n > self.capacity:  # only the newest ``capacity`` survive
            idx, keep = idx[-self.capacity :], slice(n - self.capacity, n)
        else:
            keep = slice(0, n)
        for name in self.FIELDS:
            getattr(self, name)[idx] = getattr(batch, name)[keep]
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.capacity, self.size + n)

    def sample(
        self, batch_size: int, generator: torch.Generator, reward_fn: RewardFn | None = None
    ) -> dict[str, np.ndarray]:
        """A uniform minibatch (with replacement); ``reward_fn`` relabels its rewards."""
        idx = torch.randint(self.size, (batch_size,), generator=generator).numpy()
        out = {name: getattr(self, name)[idx] for name in self.FIELDS}
        if reward_fn is not None:
            out["rewards"] = call_reward_fn(
                reward_fn, out["obs"], out["actions"], out["next_obs"], out["terminated"]
            )
        return out

    def tensors(self, prefix: str) -> dict[str, torch.Tensor]:
        """The stored rows of every field (row ``i`` is slot ``i``)."""
        return {
            f"{prefix}.{name}": torch.from_numpy(getattr(self, name)[: self.size].copy())
            for name in self.FIELDS
        }

    def load(self, tensors: dict[str, torch.Tensor], prefix: str) -> None:
        """Restore the rows of :meth:`tensors`; the write position follows them until set."""
        sizes = {len(tensors[f"{prefix}.{name}"]) for name in self.FIELDS}
        if len(sizes) != 1 or (size := sizes.pop()) > self.capacity:
            raise ValueError(f"replay buffer rows {sizes} do not fit a buffer of {self.capacity}")
        for name in self.FIELDS:
            getattr(self, name)[:size] = tensors[f"{prefix}.{name}"].numpy()
        self.size, self.pos = size, size % self.capacity


class ReplaySource(Protocol):
    """What a learner draws minibatches from (:class:`ReplayBuffer` or :class:`MixedReplay`)."""

    def sample(
        self, batch_size: int, generator: torch.Generator, reward_fn: RewardFn | None = None
    ) -> dict[str, np.ndarray]:
        """A minibatch of :attr:`ReplayBuffer.FIELDS` (and ``expert``, where it mixes)."""
        ...


class MixedReplay:
    """Minibatches with ``round(fraction * batch_size)`` rows from the demonstrations.

    The rest come from the learner's ``buffer``. With ``labels = (learner, expert)`` every
    buffer row is rewarded ``learner`` and every demonstrated row ``expert`` (SQIL: 0 and 1);
    without, ``reward_fn`` (or the demonstrations' own rewards, or 0) label them. Every
    minibatch has a boolean ``expert`` column, True for the demonstrated rows (first).

    Args:
        buffer: the learner's replay buffer.
        demos: the demonstrated transitions (actions in the buffer's dtype).
        fraction: share of each minibatch drawn from ``demos``, in ``[0, 1]``.
        labels: constant rewards of buffer rows and demonstrated rows, or None.
    """

    def __init__(
        self,
        buffer: ReplayBuffer,
        demos: Transitions,
        fraction: float,
        labels: tuple[float, float] | None = None,
    ) -> None:
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"MixedReplay: fraction must be in [0, 1], got {fraction}")
        if len(demos) == 0:
            raise ValueError("MixedReplay: the demonstrations hold no transitions")
        self.buffer, self.fraction, self.labels = buffer, float(fraction), labels
        self.demos: dict[str, np.ndarray] = {
            "obs": np.asarray(demos.obs, dtype=buffer.obs.dtype),
            "actions": np.asarray(demos.actions, dtype=buffer.actions.dtype).reshape(
                len(demos), *buffer.actions.shape[1:]
            ),
            "next_obs": np.asarray(demos.next_obs, dtype=buffer.obs.dtype),
            "terminated": np.asarray(demos.terminated, dtype=bool),
            "rewards": (
                np.zeros(len(demos), np.float32)
                if demos.rewards is None
                else np.asarray(demos.rewards, np.float32)
            ),
        }

    def sample(
        self, batch_size: int, generator: torch.Generator, reward_fn: RewardFn | None = None
    ) -> dict[str, np.ndarray]:
        """Demonstrated rows, then buffer rows (see the class docs)."""
        n_demo = round(self.fraction * batch_size) if self.buffer.size else batch_size
        idx = torch.randint(len(self.demos["obs"]), (n_demo,), generator=generator).numpy()
        demo = {name: self.demos[name][idx] for name in ReplayBuffer.FIELDS}
        parts = [demo]
        if n_demo < batch_size:
            parts.append(self.buffer.sample(batch_size - n_demo, generator))
        out = {name: np.concatenate([p[name] for p in parts]) for name in ReplayBuffer.FIELDS}
        out["expert"] = np.arange(batch_size) < n_demo
        if self.labels is not None:
            out["rewards"] = np.where(out["expert"], self.labels[1], self.labels[0]).astype(
                np.float32
            )
        elif reward_fn is not None:
            out["rewards"] = call_reward_fn(
                reward_fn, out["obs"], out["actions"], out["next_obs"], out["terminated"]
            )
        return out


@dataclass(frozen=True)
class Minibatch:
    """A replayed minibatch, encoded: observations as the networks read them, unit actions."""

    x: torch.Tensor
    """Encoded observations ``s``."""
    actions: torch.Tensor
    """Actions in the actor's ``[-1, 1]`` units."""
    rewards: torch.Tensor
    terminated: torch.Tensor
    next_x: torch.Tensor
    """Encoded next observations ``s'``."""
    expert: torch.Tensor | None = None
    """True for demonstrated rows, where the replay mixes them in (None: it does not)."""


class CriticObjectives(Protocol):
    """A loss that replaces an off-policy learner's TD loss, for each kind of learner.

    A Q-learner (DQN) calls :meth:`q_learning_loss` on its raw minibatches, an actor-critic
    (SAC) :meth:`actor_critic_loss` on its encoded ones, so the objective is written once per
    kind and no caller asks which kind a learner is.
    """

    def q_learning_loss(
        self, learner: Any, mb: dict[str, np.ndarray]
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(loss, Q(s, a))`` of a DQN minibatch."""
        ...

    def actor_critic_loss(
        self, learner: Any, mb: Minibatch, alpha: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(loss, Q_i(s, a))`` of an actor-critic minibatch, ``alpha`` its entropy weight."""
        ...


class OffPolicyLearner(Learner):
    """A learner that fits from a replay of its transitions (DQN, SAC, TD3, CrossQ).

    The public interface off-policy imitation (DAC, SQIL, IQ-Learn) uses, and nothing else of
    the learner: see the module docstring.
    """

    buffer: ReplayBuffer
    """The learner's own transitions, as collected."""
    replay: ReplaySource
    """Where its minibatches come from: :attr:`buffer` unless :meth:`draw_from` replaced it."""

    def draw_from(self, source: ReplaySource) -> None:
        """Draw every minibatch from ``source`` (a :class:`MixedReplay` of :attr:`buffer`)."""
        self.replay = source

    def mixed_replay(
        self, demos: Transitions, fraction: float, labels: tuple[float, float] | None = None
    ) -> MixedReplay:
        """:attr:`buffer` with ``fraction`` of every minibatch from ``demos`` (see MixedReplay)."""
        return MixedReplay(self.buffer, demos, fraction, labels)

    @abstractmethod
    def fit_critic_with(self, objective: CriticObjectives) -> None:
        """Fit the critic to ``objective`` in place of the TD loss (raise if it cannot)."""

    @abstractmethod
    def soft_q(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, temperature: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``Q(s, a)`` and the soft value ``V(s')`` of a batch, without gradients.

        A Q-learner's soft value is ``T logsumexp(Q(s', .) / T)`` at ``temperature`` ``T``; an
        actor-critic's ``E_a~pi[Q(s', a) - alpha log pi(a|s')]`` at its own ``alpha`` (the
        critics' mean, ``temperature`` unused).
        """
