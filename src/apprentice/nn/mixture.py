"""A mixture of stochastic policies: ``pi(a | s) = sum_k w_k pi_k(a | s)`` (policy aggregation).

SMILe and SEARN execute such a mixture: at every step one component is drawn with probability
``w_k`` and acts. :meth:`MixturePolicy.act` does exactly that when sampling. Its most likely
action (``deterministic=True``) is the argmax of the mixture's action probabilities for
``Discrete`` actions, the argmax of each dimension's mixture marginal for ``MultiDiscrete``
(the joint mode over the product space is not computed), and the weighted mean of the components'
means for ``Box``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from apprentice.errors import DataError, UserError
from apprentice.nn.heads import CategoricalHead
from apprentice.nn.policy import Policy, check_batch, register_kind
from apprentice.nn.torch_policy import TorchPolicy


class MixturePolicy(Policy):
    """Components (torch policies over the same spaces) and their weights, which sum to one.

    Args:
        components: the policies; each keeps its own network, none is copied.
        weights: non-negative, normalised to sum to one.
        seed: seeds the draws of components and actions.
    """

    kind = "mixture"

    def __init__(
        self,
        components: Sequence[TorchPolicy],
        weights: Sequence[float],
        *,
        seed: int | None = None,
    ) -> None:
        if not components:
            raise UserError("MixturePolicy: needs at least one component")
        if len(weights) != len(components):
            raise UserError(
                f"MixturePolicy: {len(weights)} weights for {len(components)} components"
            )
        w = np.asarray(weights, dtype=np.float64)
        if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise UserError(
                f"MixturePolicy: weights must be non-negative with a positive sum, got {list(weights)}"
            )
        first = components[0]
        for c in components:
            if not isinstance(c, TorchPolicy):
                raise UserError(
                    f"MixturePolicy: components must be TorchPolicy, got {type(c).__name__}"
                )
            if (
                c.observation_space != first.observation_space
                or c.action_space != first.action_space
            ):
                raise UserError("MixturePolicy: all components must act in the same spaces")
        super().__init__(first.observation_space, first.action_space)
        self.components = list(components)
        self.weights = w / w.sum()
        self._generator = torch.Generator()
        self.seed(seed)

    def seed(self, seed: int | None) -> None:
        """Reseed the draws (from fresh entropy when None)."""
        if seed is None:
            self._generator.seed()
        else:
            self._generator.manual_seed(seed)

    def _params(self, obs: np.ndarray) -> list[torch.Tensor]:
        return [c.dist_params(obs) for c in self.components]

    def action_probs(self, obs: np.ndarray) -> np.ndarray:
        """Mixture action probabilities, shape ``(batch, n)`` for ``Discrete(n)``.

        For ``MultiDiscrete(nvec)`` each dimension's marginal, concatenated: ``(batch, sum(nvec))``.
        """
        check_batch(obs, self.observation_space)
        head = self.components[0].head
        if not isinstance(head, CategoricalHead):
            raise UserError("MixturePolicy.action_probs: needs Discrete or MultiDiscrete actions")
        with torch.no_grad():
            total = torch.zeros((), dtype=torch.float64)
            for w, params in zip(self.weights, self._params(obs), strict=True):
                chunks = torch.split(params.double(), head.nvec, -1)  # float64: sums to one
                total = total + float(w) * torch.cat([torch.softmax(c, -1) for c in chunks], -1)
        return total.numpy()

    def act(self, obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        """A component drawn per row acts (sampled), or the mixture's most likely action."""
        n = check_batch(obs, self.observation_space)
        first = self.components[0]
        head = first.head
        space = self.action_space
        if deterministic:
            if isinstance(head, CategoricalHead):
                probs = torch.from_numpy(self.action_probs(obs))
                a = torch.stack([c.argmax(-1) for c in torch.split(probs, head.nvec, -1)], -1)
                return first.to_actions(a[:, 0] if head.scalar else a)
            with torch.no_grad():
                means = [head.mode(p) for p in self._params(obs)]
                mean = sum(float(w) * m for w, m in zip(self.weights, means, strict=True))
            assert isinstance(mean, torch.Tensor)
            return first.to_actions(mean)
        with torch.no_grad():
            weights = torch.from_numpy(self.weights)
            pick = torch.multinomial(weights, n, replacement=True, generator=self._generator)
            samples = torch.stack([head.sample(p, self._generator) for p in self._params(obs)])
            a = samples[pick, torch.arange(n)]
        if isinstance(space, spaces.Discrete | spaces.MultiDiscrete | spaces.Box):
            return first.to_actions(a)
        raise UserError(f"MixturePolicy: unsupported action space {space}")  # pragma: no cover

    def config(self) -> dict[str, Any]:
        """Weights and each component's config."""
        return {
            "weights": self.weights.tolist(),
            "components": [c.config() for c in self.components],
        }

    def tensors(self) -> dict[str, torch.Tensor]:
        """Each component's tensors, prefixed ``k.`` for component ``k``."""
        return {
            f"{k}.{name}": t
            for k, c in enumerate(self.components)
            for name, t in c.tensors().items()
        }


def _load(
    config: Mapping[str, Any],
    tensors: Mapping[str, Any],
    observation_space: gym.Space[Any],
    action_space: gym.Space[Any],
) -> MixturePolicy:
    parts = config.get("components")
    weights = config.get("weights")
    if not isinstance(parts, list) or not isinstance(weights, list) or len(parts) != len(weights):
        raise DataError("a mixture config needs lists 'components' and 'weights' of one length")
    components = []
    for k, part in enumerate(parts):
        prefix = f"{k}."
        own = {name[len(prefix) :]: t for name, t in tensors.items() if name.startswith(prefix)}
        components.append(TorchPolicy.from_saved(part, own, observation_space, action_space))
    return MixturePolicy(components, weights)


register_kind("mixture", _load)
