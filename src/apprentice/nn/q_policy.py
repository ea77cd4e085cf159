"""An action-value policy: a Q-network over a ``Discrete`` action space, acting epsilon-greedily.

The network maps an encoded observation (see :class:`~apprentice.nn.torch_policy.ObservationEncoder`)
to one value ``Q(s, a)`` per action. :meth:`QPolicy.act` returns ``argmax_a Q(s, a)`` when
``deterministic``, and otherwise replaces each greedy action, with probability ``epsilon``, by one
drawn uniformly from the action space. ``epsilon`` is saved with the policy and defaults to 0, so a
saved expert acts greedily either way.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from apprentice.errors import UserError
from apprentice.nn.networks import build_network, default_architecture
from apprentice.nn.policy import Policy, check_batch, register_kind
from apprentice.nn.torch_policy import ObservationEncoder
from apprentice.saved import load_weights


def check_epsilon(epsilon: float) -> float:
    """``epsilon`` as a float; a :class:`UserError` unless it lies in ``[0, 1]``."""
    if not 0.0 <= epsilon <= 1.0:
        raise UserError(f"epsilon must be in [0, 1], got {epsilon}")
    return float(epsilon)


class QPolicy(Policy):
    """A Q-network (MLP for vectors, CNN for images) with epsilon-greedy acting.

    Args:
        observation_space: the env's single observation space.
        action_space: the env's single action space; must be ``Discrete``.
        hidden_sizes: hidden layer widths of the MLP (vector observations).
        activation: MLP activation, one of :data:`~apprentice.nn.networks.ACTIVATIONS`.
        architecture: a full architecture dict (see
            :func:`~apprentice.nn.networks.default_architecture`); overrides the two above.
        epsilon: probability of a uniformly random action when not ``deterministic``.
        seed: seeds the initial weights (a forked torch generator, never torch's global one) and
            the NumPy generator of exploration.
    """

    kind = "q"

    def __init__(
        self,
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any],
        *,
        hidden_sizes: Sequence[int] = (64, 64),
        activation: str = "relu",
        architecture: Mapping[str, Any] | None = None,
        epsilon: float = 0.0,
        seed: int | None = None,
    ) -> None:
        if not isinstance(action_space, spaces.Discrete):
            raise UserError(
                f"a Q-network needs a Discrete action space (one value per action), got "
                f"{action_space}; use an actor-critic learner (PPO) for "
                f"{type(action_space).__name__} actions"
            )
        super().__init__(observation_space, action_space)
        self.n_actions = int(action_space.n)
        self.start = int(action_space.start)
        self.architecture = dict(
            architecture or default_architecture(observation_space, hidden_sizes, activation)
        )
        self.epsilon = check_epsilon(epsilon)
        self.encoder = ObservationEncoder(observation_space)
        with torch.random.fork_rng(devices=[]):  # seed the initial weights, not torch globally
            if seed is not None:
                torch.manual_seed(seed)
            self.module = build_network(observation_space, self.n_actions, self.architecture)
        self._rng = np.random.default_rng(seed)

    @property
    def rng(self) -> np.random.Generator:
        """The generator exploration draws from."""
        return self._rng

    def seed(self, seed: int | None) -> None:
        """Reseed exploration (from fresh entropy when ``seed`` is None)."""
        self._rng = np.random.default_rng(seed)

    def parameters(self) -> Any:
        """The trainable parameters (for an optimizer)."""
        return self.module.parameters()

    def encode(self, obs: np.ndarray | torch.Tensor) -> torch.Tensor:
        """Observation batch as the network's float input."""
        return self.encoder(obs, None)

    def q_values(self, obs: np.ndarray | torch.Tensor) -> torch.Tensor:
        """``Q(s, a)`` for a batch of observations, shape ``(batch, n_actions)`` (with gradients)."""
        out: torch.Tensor = self.module(self.encode(obs))
        return out

    def greedy(self, obs: np.ndarray | torch.Tensor) -> np.ndarray:
        """``argmax_a Q(s, a)`` per observation, in the action space's units."""
        with torch.no_grad():
            best = self.q_values(obs).argmax(-1).numpy()
        actions: np.ndarray = (best + self.start).astype(self.action_space.dtype)
        return actions

    def epsilon_greedy(self, obs: np.ndarray, epsilon: float) -> np.ndarray:
        """Greedy actions, each replaced with probability ``epsilon`` by a uniform one."""
        actions = self.greedy(obs)
        if epsilon <= 0.0:
            return actions
        n = len(actions)
        explore = self._rng.random(n) < epsilon
        uniform = self._rng.integers(self.start, self.start + self.n_actions, size=n)
        return np.where(explore, uniform, actions).astype(actions.dtype)

    def act(self, obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        """Greedy actions when ``deterministic``, else epsilon-greedy with :attr:`epsilon`."""
        check_batch(obs, self.observation_space)
        if deterministic:
            return self.greedy(obs)
        return self.epsilon_greedy(obs, self.epsilon)

    def config(self) -> dict[str, Any]:
        """Architecture and ``epsilon``, for :func:`~apprentice.nn.policy.load_policy`."""
        return {"architecture": self.architecture, "epsilon": self.epsilon}

    def tensors(self) -> dict[str, torch.Tensor]:
        """The network's state dict."""
        return dict(self.module.state_dict())


def _load(
    config: Mapping[str, Any],
    tensors: Mapping[str, Any],
    observation_space: gym.Space[Any],
    action_space: gym.Space[Any],
) -> QPolicy:
    policy = QPolicy(
        observation_space,
        action_space,
        architecture=config.get("architecture"),
        epsilon=float(config.get("epsilon", 0.0)),
    )
    load_weights(policy.module, tensors)
    return policy


register_kind("q", _load)
