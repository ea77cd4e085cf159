"""An actor for bounded continuous actions: a tanh-squashed Gaussian (SAC) or deterministic (TD3).

The network maps an observation to ``u`` (and, when stochastic, a state-dependent ``log_std``,
clamped to ``[LOG_STD_MIN, LOG_STD_MAX]``); the action in ``[-1, 1]`` is ``tanh(u)`` (for a
Gaussian, ``tanh(u)`` with ``u ~ N(mean, std^2)``), then mapped affinely onto the ``Box``'s bounds.
The log-density of a squashed sample carries the change of variables,

``log pi(a | s) = log N(u; mean, std) - sum_i log(1 - tanh(u_i)^2)``,

with ``log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2 u))`` (stable for large ``|u|``).
Observations are encoded as :class:`~apprentice.nn.torch_policy.TorchPolicy` encodes them
(vector observations optionally standardised by statistics kept in the module).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from apprentice.errors import UserError
from apprentice.nn.networks import build_network, default_architecture, flat_dim, image_layout
from apprentice.nn.policy import check_batch, register_kind
from apprentice.nn.torch_policy import ModulePolicy, ObservationEncoder, PolicyModule
from apprentice.saved import load_weights

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
"""Bounds of a stochastic actor's ``log_std`` (as in the SAC authors' code)."""
_LOG_2PI = math.log(2 * math.pi)


def check_bounded(space: gym.Space[Any], who: str) -> spaces.Box:
    """``space`` as a finite ``Box``, or a :class:`UserError` saying what ``who`` needs."""
    if not isinstance(space, spaces.Box):
        raise UserError(
            f"{who} needs a Box (continuous) action space, got {space}; use PPO or DQN for "
            f"{type(space).__name__} actions"
        )
    if not (np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))):
        raise UserError(
            f"{who} squashes actions into the action space's bounds, and {space} has infinite "
            "ones; give the env finite bounds (gymnasium.wrappers.ClipAction) or use PPO"
        )
    return space


def squash_correction(u: torch.Tensor) -> torch.Tensor:
    """``sum_i log(1 - tanh(u_i)^2)`` per row, computed stably."""
    return (2.0 * (math.log(2.0) - u - nn.functional.softplus(-2.0 * u))).sum(-1)


class SquashedPolicy(ModulePolicy):
    """A tanh-squashed actor for a bounded ``Box`` action space.

    Args:
        observation_space: the env's single observation space (vectors).
        action_space: a ``Box`` with finite bounds.
        stochastic: a Gaussian before the squash (SAC); False: a deterministic actor (TD3),
            whose ``act`` ignores ``deterministic``.
        hidden_sizes: hidden layer widths of the MLP.
        activation: MLP activation.
        architecture: a full architecture dict; overrides the two above.
        normalize_obs: standardise observations by statistics a learner maintains.
        seed: seeds the initial weights and action sampling (never torch's global generator).
    """

    kind = "squashed"

    def __init__(
        self,
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any],
        *,
        stochastic: bool = True,
        hidden_sizes: Sequence[int] = (256, 256),
        activation: str = "relu",
        architecture: Mapping[str, Any] | None = None,
        normalize_obs: bool = False,
        seed: int | None = None,
    ) -> None:
        box = check_bounded(action_space, "a squashed actor")
        if image_layout(observation_space) is not None:
            raise UserError(
                f"a squashed actor (SAC, TD3) reads vector observations, and {observation_space} "
                "holds images; use PPO for image observations"
            )
        super().__init__(observation_space, action_space)
        self.stochastic = bool(stochastic)
        self.architecture = dict(
            architecture or default_architecture(observation_space, hidden_sizes, activation)
        )
        self.dim = flat_dim(box.shape)
        self.encoder = ObservationEncoder(observation_space)
        self.normalize_obs = normalize_obs
        self.low = torch.as_tensor(box.low, dtype=torch.float32).reshape(-1)
        self.half = torch.as_tensor((box.high - box.low) / 2.0, dtype=torch.float32).reshape(-1)
        n_out = 2 * self.dim if self.stochastic else self.dim
        with torch.random.fork_rng(devices=[]):
            if seed is not None:
                torch.manual_seed(seed)
            net = build_network(observation_space, n_out, self.architecture)
        obs_dim = flat_dim(observation_space.shape or ()) if normalize_obs else None
        self.module = PolicyModule(net, None, obs_dim)
        self.module.eval()
        self._generator = torch.Generator()
        self.seed(seed)

    def mean_log_std(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Pre-squash mean (and clamped ``log_std`` when stochastic) for encoded input ``x``."""
        out: torch.Tensor = self.module(x)
        if not self.stochastic:
            return out, None
        mean, log_std = out[:, : self.dim], out[:, self.dim :]
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def deterministic(self, x: torch.Tensor) -> torch.Tensor:
        """``tanh(mean)`` in ``[-1, 1]`` for encoded input ``x``."""
        return torch.tanh(self.mean_log_std(x)[0])

    def sample(
        self, x: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised squashed sample in ``[-1, 1]`` and its log-density (stochastic only)."""
        mean, log_std = self.mean_log_std(x)
        if log_std is None:
            raise UserError("a deterministic actor has no distribution to sample")
        eps = torch.randn(mean.shape, generator=generator)
        u = mean + log_std.exp() * eps
        log_prob = (-0.5 * eps.pow(2) - log_std).sum(-1) - 0.5 * _LOG_2PI * self.dim
        return torch.tanh(u), log_prob - squash_correction(u)

    def to_actions(self, a: torch.Tensor) -> np.ndarray:
        """Actions in ``[-1, 1]`` -> a NumPy batch in the space's units."""
        box = self.action_space
        assert isinstance(box, spaces.Box)
        env = (self.low + (a.clamp(-1.0, 1.0) + 1.0) * self.half).numpy()
        out: np.ndarray = np.clip(env.reshape(len(a), *box.shape), box.low, box.high)
        return out.astype(box.dtype)

    def to_unit(self, actions: np.ndarray | torch.Tensor) -> torch.Tensor:
        """Actions in the space's units -> ``[-1, 1]``, shape ``(batch, dim)``."""
        a = torch.as_tensor(np.asarray(actions), dtype=torch.float32).reshape(len(actions), -1)
        return ((a - self.low) / torch.clamp(self.half, min=1e-12) - 1.0).clamp(-1.0, 1.0)

    def act(self, obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        """Sampled (or ``tanh(mean)`` when ``deterministic`` or the actor is) actions."""
        check_batch(obs, self.observation_space)
        with torch.no_grad():
            x = self.encode(obs)
            if deterministic or not self.stochastic:
                a = self.deterministic(x)
            else:
                a = self.sample(x, self._generator)[0]
        return self.to_actions(a)

    def config(self) -> dict[str, Any]:
        """Architecture and flags, for :func:`~apprentice.nn.policy.load_policy`."""
        return {
            "architecture": self.architecture,
            "stochastic": self.stochastic,
            "normalize_obs": self.normalize_obs,
        }

    def tensors(self) -> dict[str, torch.Tensor]:
        """The module's state dict."""
        return dict(self.module.state_dict())


def _load(
    config: Mapping[str, Any],
    tensors: Mapping[str, Any],
    observation_space: gym.Space[Any],
    action_space: gym.Space[Any],
) -> SquashedPolicy:
    policy = SquashedPolicy(
        observation_space,
        action_space,
        stochastic=bool(config.get("stochastic", True)),
        architecture=config.get("architecture"),
        normalize_obs=bool(config.get("normalize_obs", False)),
    )
    load_weights(policy.module, tensors)
    return policy


register_kind("squashed", _load)
