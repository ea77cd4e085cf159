"""A stochastic policy with a torch network: categorical, multi-categorical or diagonal Gaussian.

The distribution follows the action space:

* ``Discrete(n)``: categorical over ``n`` logits;
* ``MultiDiscrete(nvec)``: independent categoricals, one per dimension (e.g. one per team player);
  ``log_prob`` sums over dimensions;
* ``Box``: diagonal Gaussian with mean from the network and a learned, state-independent
  ``log_std``; sampled actions are clipped to the bounds by :meth:`TorchPolicy.act` only.

``Discrete`` observations are one-hot encoded; other observations are flattened to float.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from torch import nn
from torch.distributions import Categorical, Distribution, Independent, Normal

from apprentice.errors import DataError, UserError
from apprentice.nn.networks import flat_dim, mlp
from apprentice.nn.policy import Policy, check_batch, register_kind


class MultiCategorical(Distribution):
    """Independent categoricals over the dimensions of a ``MultiDiscrete`` space."""

    arg_constraints: dict[str, Any] = {}  # noqa: RUF012 - torch's interface

    def __init__(self, logits: torch.Tensor, nvec: Sequence[int]) -> None:
        self.parts = [
            Categorical(logits=chunk) for chunk in torch.split(logits, list(nvec), dim=-1)
        ]
        super().__init__(batch_shape=logits.shape[:-1], validate_args=False)

    def sample(
        self,
        sample_shape: torch.Size | list[int] | tuple[int, ...] = torch.Size(),  # noqa: B008
    ) -> torch.Tensor:
        """One index per dimension, stacked on the last axis."""
        return torch.stack([p.sample(sample_shape) for p in self.parts], dim=-1)

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        """Sum of the per-dimension log-probabilities."""
        return torch.stack([p.log_prob(value[..., i]) for i, p in enumerate(self.parts)], -1).sum(
            -1
        )

    def entropy(self) -> torch.Tensor:
        """Sum of the per-dimension entropies."""
        return torch.stack([p.entropy() for p in self.parts], dim=-1).sum(-1)

    @property
    def mode(self) -> torch.Tensor:
        """Most likely index per dimension."""
        return torch.stack([p.probs.argmax(-1) for p in self.parts], dim=-1)


class PolicyModule(nn.Module):
    """The policy's trainable part: the network, and ``log_std`` for Box actions."""

    def __init__(self, net: nn.Module, log_std: torch.Tensor | None) -> None:
        super().__init__()
        self.net = net
        self.log_std: nn.Parameter | None = None if log_std is None else nn.Parameter(log_std)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The network's output for encoded observations."""
        out: torch.Tensor = self.net(x)
        return out


def _out_dim(space: gym.Space[Any]) -> int:
    if isinstance(space, spaces.Discrete):
        return int(space.n)
    if isinstance(space, spaces.MultiDiscrete):
        if space.nvec.ndim != 1:
            raise UserError(
                f"TorchPolicy: MultiDiscrete action spaces must be 1-D, got {space.nvec.shape}"
            )
        return int(space.nvec.sum())
    if isinstance(space, spaces.Box):
        return flat_dim(space.shape)
    raise UserError(
        f"TorchPolicy: {type(space).__name__} action spaces are not supported "
        "(use Discrete, MultiDiscrete or Box)"
    )


class TorchPolicy(Policy):
    """An MLP policy; the network is ``net`` and for Box actions ``log_std`` is a parameter."""

    kind = "torch"

    def __init__(
        self,
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any],
        *,
        hidden_sizes: Sequence[int] = (64, 64),
        activation: str = "tanh",
        log_std_init: float = 0.0,
        seed: int | None = None,
    ) -> None:
        super().__init__(observation_space, action_space)
        self.hidden_sizes = tuple(int(h) for h in hidden_sizes)
        self.activation = activation
        if isinstance(observation_space, spaces.Discrete):
            in_dim = int(observation_space.n)
        elif isinstance(observation_space, spaces.Box | spaces.MultiDiscrete | spaces.MultiBinary):
            in_dim = flat_dim(observation_space.shape)
        else:
            raise UserError(
                f"TorchPolicy: {type(observation_space).__name__} observation spaces are not supported"
            )
        log_std = None
        if isinstance(action_space, spaces.Box):
            log_std = torch.full((flat_dim(action_space.shape),), float(log_std_init))
        with torch.random.fork_rng(devices=[]):  # seed the initial weights, not torch globally
            if seed is not None:
                torch.manual_seed(seed)
            net = mlp(in_dim, _out_dim(action_space), self.hidden_sizes, activation)
        self.module = PolicyModule(net, log_std)
        self._generator = torch.Generator()
        self.seed(seed)

    def parameters(self) -> Any:
        """The trainable parameters (for an optimizer)."""
        return self.module.parameters()

    def seed(self, seed: int | None) -> None:
        """Reseed action sampling (from fresh entropy when ``seed`` is None)."""
        if seed is None:
            self._generator.seed()
        else:
            self._generator.manual_seed(seed)

    def encode(self, obs: np.ndarray | torch.Tensor) -> torch.Tensor:
        """Observation batch as the network's float input, shape ``(batch, in_dim)``."""
        x = torch.as_tensor(np.asarray(obs) if not isinstance(obs, torch.Tensor) else obs)
        if isinstance(self.observation_space, spaces.Discrete):
            return nn.functional.one_hot(
                x.long() - int(self.observation_space.start), int(self.observation_space.n)
            ).float()
        return x.reshape(x.shape[0], -1).float()

    def distribution(self, obs: np.ndarray | torch.Tensor) -> Distribution:
        """The action distribution for each observation of the batch."""
        out = self.module(self.encode(obs))
        space = self.action_space
        if isinstance(space, spaces.Discrete):
            return Categorical(logits=out)
        if isinstance(space, spaces.MultiDiscrete):
            return MultiCategorical(out, [int(n) for n in space.nvec])
        log_std = self.module.log_std
        assert isinstance(log_std, torch.Tensor)
        std = torch.exp(log_std).expand_as(out)
        return Independent(Normal(out, std), 1)

    def log_prob(
        self, obs: np.ndarray | torch.Tensor, actions: np.ndarray | torch.Tensor
    ) -> torch.Tensor:
        """Log-probability of ``actions`` (in the action space's units) under the policy."""
        dist = self.distribution(obs)
        a = torch.as_tensor(
            np.asarray(actions) if not isinstance(actions, torch.Tensor) else actions
        )
        space = self.action_space
        if isinstance(space, spaces.Discrete):
            a = a.long() - int(space.start)
        elif isinstance(space, spaces.MultiDiscrete):
            a = a.long() - torch.as_tensor(space.start)
        else:
            a = a.reshape(a.shape[0], -1).float()
        return dist.log_prob(a)

    def act(self, obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        """Sampled (or most likely, when ``deterministic``) actions as a NumPy batch."""
        space = self.action_space
        check_batch(obs, self.observation_space)
        with torch.no_grad():
            dist = self.distribution(obs)
            if deterministic:
                a = dist.mode
            elif isinstance(space, spaces.Box):
                mean, std = dist.mean, dist.stddev
                a = mean + std * torch.randn(mean.shape, generator=self._generator)
            elif isinstance(space, spaces.Discrete):
                probs = dist.probs  # type: ignore[attr-defined]
                a = torch.multinomial(probs, 1, generator=self._generator)[:, 0]
            else:
                assert isinstance(dist, MultiCategorical)
                a = torch.stack(
                    [
                        torch.multinomial(p.probs, 1, generator=self._generator)[:, 0]
                        for p in dist.parts
                    ],
                    dim=-1,
                )
        actions = a.numpy()
        if isinstance(space, spaces.Discrete):
            return (actions + int(space.start)).astype(space.dtype)
        if isinstance(space, spaces.MultiDiscrete):
            return (actions + space.start).astype(space.dtype)
        assert isinstance(space, spaces.Box)
        actions = actions.reshape(len(actions), *space.shape)
        return np.asarray(np.clip(actions, space.low, space.high), dtype=space.dtype)

    def config(self) -> dict[str, Any]:
        """Architecture, for :func:`~apprentice.nn.policy.load_policy`."""
        return {
            "network": "mlp",
            "hidden_sizes": list(self.hidden_sizes),
            "activation": self.activation,
        }

    def tensors(self) -> dict[str, torch.Tensor]:
        """The module's state dict."""
        return dict(self.module.state_dict())


def _load(
    config: Mapping[str, Any],
    tensors: Mapping[str, Any],
    observation_space: gym.Space[Any],
    action_space: gym.Space[Any],
) -> TorchPolicy:
    policy = TorchPolicy(
        observation_space,
        action_space,
        hidden_sizes=config.get("hidden_sizes", (64, 64)),
        activation=config.get("activation", "tanh"),
    )
    try:
        policy.module.load_state_dict(dict(tensors))
    except RuntimeError as exc:
        detail = " ".join(str(exc).split())[:300]
        raise DataError(f"model.safetensors does not match config.json ({detail})") from exc
    return policy


register_kind("torch", _load)
