"""A stochastic policy with a torch network: categorical, multi-categorical or diagonal Gaussian.

The distribution follows the action space (see :mod:`apprentice.nn.heads`):

* ``Discrete(n)``: categorical over ``n`` logits;
* ``MultiDiscrete(nvec)``: independent categoricals, one per dimension (e.g. one per team player);
  ``log_prob`` sums over dimensions;
* ``Box``: diagonal Gaussian with mean from the network and a learned, state-independent
  ``log_std``; sampled actions are clipped to the bounds by :meth:`TorchPolicy.act` only.

Observations are encoded by :meth:`TorchPolicy.encode`: ``Discrete`` ones one-hot, images
channel-first and (for ``uint8``) scaled to ``[0, 1]``, vectors flattened to float and, with
``normalize_obs``, standardised by running statistics kept in the module (so they are saved and
loaded with the weights).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from apprentice.errors import UserError
from apprentice.nn.heads import ActionHead, CategoricalHead, GaussianHead
from apprentice.nn.networks import build_network, default_architecture, flat_dim, image_layout
from apprentice.nn.policy import Policy, check_batch, register_kind
from apprentice.saved import load_weights

OBS_CLIP = 10.0
"""Normalised observations are clipped to ``[-OBS_CLIP, OBS_CLIP]``."""


def action_head(space: gym.Space[Any]) -> ActionHead:
    """The distribution head for an action space."""
    if isinstance(space, spaces.Discrete):
        return CategoricalHead([int(space.n)], scalar=True)
    if isinstance(space, spaces.MultiDiscrete):
        if space.nvec.ndim != 1:
            raise UserError(f"MultiDiscrete action spaces must be 1-D, got {space.nvec.shape}")
        return CategoricalHead([int(n) for n in space.nvec], scalar=False)
    if isinstance(space, spaces.Box):
        return GaussianHead(flat_dim(space.shape))
    raise UserError(
        f"{type(space).__name__} action spaces are not supported "
        "(use Discrete, MultiDiscrete or Box)"
    )


class ObservationEncoder:
    """Observation batch -> float network input, shared by a policy and its learner's critics."""

    def __init__(self, space: gym.Space[Any]) -> None:
        self.space = space
        self.layout = image_layout(space)
        # uint8 images are scaled to [0, 1] by their space's top value: 255 for camera frames,
        # 1 for binary masks
        self.scale = None
        if self.layout is not None and space.dtype == np.uint8:
            self.scale = 1.0 / max(1.0, float(np.max(space.high)))  # type: ignore[attr-defined]

    def __call__(
        self, obs: np.ndarray | torch.Tensor, stats: tuple[torch.Tensor, torch.Tensor] | None
    ) -> torch.Tensor:
        """Encoded batch; ``stats = (mean, var)`` standardises vector observations."""
        if isinstance(obs, torch.Tensor):
            x = obs
        else:
            array = np.ascontiguousarray(obs)
            x = torch.from_numpy(array if array.flags.writeable else array.copy())
        space = self.space
        if isinstance(space, spaces.Discrete):
            return nn.functional.one_hot(x.long() - int(space.start), int(space.n)).float()
        if self.layout is not None:
            x = x.float() if self.scale is None else x.float() * self.scale
            return x.permute(0, 3, 1, 2) if self.layout == "hwc" else x
        x = x.reshape(x.shape[0], -1).float()
        if stats is not None:
            mean, var = stats
            x = ((x - mean) * torch.rsqrt(var + 1e-8)).clamp(-OBS_CLIP, OBS_CLIP)
        return x


class PolicyModule(nn.Module):
    """The policy's saved part: the network, ``log_std`` for Box actions, observation statistics."""

    def __init__(self, net: nn.Module, log_std: torch.Tensor | None, obs_dim: int | None) -> None:
        super().__init__()
        self.net = net
        self.log_std: nn.Parameter | None = None if log_std is None else nn.Parameter(log_std)
        self.obs_mean: torch.Tensor | None
        self.obs_var: torch.Tensor | None
        if obs_dim is None:
            self.obs_mean = self.obs_var = None
        else:
            self.register_buffer("obs_mean", torch.zeros(obs_dim))
            self.register_buffer("obs_var", torch.ones(obs_dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The network's output for encoded observations."""
        out: torch.Tensor = self.net(x)
        return out


class ModulePolicy(Policy):
    """What a policy around a :class:`PolicyModule` shares.

    Its parameters, sampling generator, observation statistics and encoding; the subclass sets
    ``self.module``, ``self.encoder`` and ``self._generator``.
    """

    module: PolicyModule
    encoder: ObservationEncoder
    _generator: torch.Generator

    def parameters(self) -> Any:
        """The trainable parameters (for an optimizer)."""
        return self.module.parameters()

    @property
    def generator(self) -> torch.Generator:
        """The generator action sampling draws from."""
        return self._generator

    def seed(self, seed: int | None) -> None:
        """Reseed action sampling (from fresh entropy when ``seed`` is None)."""
        if seed is None:
            self._generator.seed()
        else:
            self._generator.manual_seed(seed)

    def obs_stats(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        """``(mean, var)`` of the observation normaliser, or None without one."""
        m = self.module
        if m.obs_mean is None or m.obs_var is None:
            return None
        return m.obs_mean, m.obs_var

    def encode(self, obs: np.ndarray | torch.Tensor) -> torch.Tensor:
        """Observation batch as the network's float input."""
        return self.encoder(obs, self.obs_stats())


class TorchPolicy(ModulePolicy):
    """A policy network (MLP for vectors, CNN for images) and its action distribution.

    Args:
        observation_space: the env's single observation space.
        action_space: the env's single action space.
        hidden_sizes: hidden layer widths of the MLP (vector observations).
        activation: MLP activation, one of :data:`~apprentice.nn.networks.ACTIVATIONS`.
        architecture: a full architecture dict (see
            :func:`~apprentice.nn.networks.default_architecture`); overrides the two above.
        log_std_init: initial ``log_std`` of a Gaussian policy.
        normalize_obs: standardise vector observations by statistics a learner maintains.
        seed: seeds the initial weights and action sampling (never torch's global generator).
    """

    kind = "torch"

    def __init__(
        self,
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any],
        *,
        hidden_sizes: Sequence[int] = (64, 64),
        activation: str = "tanh",
        architecture: Mapping[str, Any] | None = None,
        log_std_init: float = 0.0,
        normalize_obs: bool = False,
        seed: int | None = None,
    ) -> None:
        super().__init__(observation_space, action_space)
        self.architecture = dict(
            architecture or default_architecture(observation_space, hidden_sizes, activation)
        )
        self.head = action_head(action_space)
        self.encoder = ObservationEncoder(observation_space)
        if normalize_obs and (
            self.encoder.layout is not None or not isinstance(observation_space, spaces.Box)
        ):
            raise UserError("normalize_obs applies to vector (Box) observations only")
        self.normalize_obs = normalize_obs
        box = isinstance(action_space, spaces.Box)
        n_out = self.head.n_params // 2 if box else self.head.n_params
        with torch.random.fork_rng(devices=[]):  # seed the initial weights, not torch globally
            if seed is not None:
                torch.manual_seed(seed)
            net = build_network(observation_space, n_out, self.architecture)
        log_std = torch.full((n_out,), float(log_std_init)) if box else None
        obs_dim = flat_dim(observation_space.shape or ()) if normalize_obs else None
        self.module = PolicyModule(net, log_std, obs_dim)
        self.module.eval()  # acting mode (batch norm uses its running statistics); BC trains in train()
        self._generator = torch.Generator()
        self.seed(seed)

    def dist_params(self, obs: np.ndarray | torch.Tensor) -> torch.Tensor:
        """Distribution parameters per observation (logits, or ``[mean, log_std]``)."""
        return self.params_of_input(self.encode(obs))

    def params_of_input(self, x: torch.Tensor) -> torch.Tensor:
        """Distribution parameters for an already encoded batch (see :meth:`encode`)."""
        out: torch.Tensor = self.module(x)
        log_std = self.module.log_std
        if log_std is None:
            return out
        return torch.cat([out, log_std.expand_as(out)], -1)

    def to_tensor(self, actions: np.ndarray | torch.Tensor) -> torch.Tensor:
        """Actions in the space's units -> the head's form (indices from 0, or floats)."""
        a = actions if isinstance(actions, torch.Tensor) else torch.from_numpy(np.asarray(actions))
        space = self.action_space
        if isinstance(space, spaces.Discrete):
            return a.long() - int(space.start)
        if isinstance(space, spaces.MultiDiscrete):
            return a.long() - torch.as_tensor(space.start)
        return a.reshape(a.shape[0], -1).float()

    def to_actions(self, a: torch.Tensor) -> np.ndarray:
        """The head's actions -> a NumPy batch in the space's units (Box actions clipped)."""
        space = self.action_space
        actions = a.numpy()
        if isinstance(space, spaces.Discrete | spaces.MultiDiscrete):
            shifted: np.ndarray = (actions + space.start).astype(space.dtype)
            return shifted
        assert isinstance(space, spaces.Box)
        actions = actions.reshape(len(actions), *space.shape)
        return np.asarray(np.clip(actions, space.low, space.high), dtype=space.dtype)

    def log_prob(
        self, obs: np.ndarray | torch.Tensor, actions: np.ndarray | torch.Tensor
    ) -> torch.Tensor:
        """Log-probability of ``actions`` (in the action space's units) under the policy."""
        log_prob: torch.Tensor = self.head.log_prob(self.dist_params(obs), self.to_tensor(actions))
        return log_prob

    def act(self, obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        """Sampled (or most likely, when ``deterministic``) actions as a NumPy batch."""
        check_batch(obs, self.observation_space)
        with torch.no_grad():
            params = self.dist_params(obs)
            a = (
                self.head.mode(params)
                if deterministic
                else self.head.sample(params, self._generator)
            )
        return self.to_actions(a)

    def config(self) -> dict[str, Any]:
        """Architecture, for :func:`~apprentice.nn.policy.load_policy`."""
        return {"architecture": self.architecture, "normalize_obs": self.normalize_obs}

    def tensors(self) -> dict[str, torch.Tensor]:
        """The module's state dict."""
        return dict(self.module.state_dict())

    def copy(self) -> TorchPolicy:
        """An independent policy with the same architecture, weights and sampling state."""
        twin = TorchPolicy.from_saved(
            self.config(), self.tensors(), self.observation_space, self.action_space
        )
        twin.generator.set_state(self.generator.get_state())
        return twin

    @classmethod
    def from_saved(
        cls,
        config: Mapping[str, Any],
        tensors: Mapping[str, Any],
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any],
    ) -> TorchPolicy:
        """Rebuild a policy from its :meth:`config` and :meth:`tensors` (what ``load_policy`` does)."""
        policy = cls(
            observation_space,
            action_space,
            architecture=config.get("architecture"),
            normalize_obs=bool(config.get("normalize_obs", False)),
        )
        load_weights(policy.module, tensors)
        return policy


register_kind("torch", TorchPolicy.from_saved)
