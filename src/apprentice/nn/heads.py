"""Action distributions as plain tensor functions: fast enough for the inner loops of learners.

A head turns the network's output row ("distribution parameters") into log-probabilities,
entropies, samples, modes and closed-form KL divergences without building
``torch.distributions`` objects (whose argument checks cost more than the maths at small batch).

* :class:`CategoricalHead` for ``Discrete(n)`` (``nvec = [n]``) and ``MultiDiscrete(nvec)``:
  the parameters are the concatenated logits; dimensions are independent, so log-probabilities,
  entropies and KLs are sums over them.
* :class:`GaussianHead` for ``Box``: the parameters are ``[mean, log_std]`` (``2 * dim`` columns),
  a diagonal Gaussian.

Actions are tensors of indices from 0 (categorical, shape ``(batch, len(nvec))``, or ``(batch,)``
for ``Discrete``) or floats of shape ``(batch, dim)``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence

import torch

_LOG_2PI = math.log(2 * math.pi)


class ActionHead(ABC):
    """Distribution maths over a batch of parameter rows."""

    n_params: int
    """Columns of the network output this head reads."""

    @abstractmethod
    def log_prob(self, params: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """``log pi(a | s)`` per row, shape ``(batch,)``."""

    @abstractmethod
    def entropy(self, params: torch.Tensor) -> torch.Tensor:
        """Entropy per row, shape ``(batch,)``."""

    @abstractmethod
    def sample(self, params: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        """One action per row."""

    @abstractmethod
    def mode(self, params: torch.Tensor) -> torch.Tensor:
        """The most likely action per row."""

    @abstractmethod
    def kl(self, p: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """``KL(p || q)`` per row for two parameter batches of the same shape."""


class CategoricalHead(ActionHead):
    """Independent categoricals, one per entry of ``nvec`` (a single one for ``Discrete``)."""

    def __init__(self, nvec: Sequence[int], *, scalar: bool) -> None:
        self.nvec = [int(n) for n in nvec]
        self.scalar = scalar
        """Actions are ``(batch,)`` rather than ``(batch, len(nvec))`` (a ``Discrete`` space)."""
        self.n_params = sum(self.nvec)

    def _log_probs(self, params: torch.Tensor) -> list[torch.Tensor]:
        if len(self.nvec) == 1:
            return [torch.log_softmax(params, -1)]
        return [torch.log_softmax(c, -1) for c in torch.split(params, self.nvec, -1)]

    def log_prob(self, params: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Sum over dimensions of the chosen logit's log-softmax."""
        a = actions.long().reshape(len(actions), -1)
        parts = [
            lp.gather(-1, a[:, i : i + 1])[:, 0] for i, lp in enumerate(self._log_probs(params))
        ]
        return parts[0] if len(parts) == 1 else torch.stack(parts, -1).sum(-1)

    def entropy(self, params: torch.Tensor) -> torch.Tensor:
        """``-sum_k p_k log p_k``, summed over dimensions."""
        return sum((-(lp.exp() * lp).sum(-1) for lp in self._log_probs(params)), torch.zeros(()))

    def sample(self, params: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        """Inverse-CDF sampling, one uniform draw per dimension."""
        chunks = [params] if len(self.nvec) == 1 else torch.split(params, self.nvec, -1)
        u = torch.rand((len(params), len(self.nvec)), generator=generator)
        cols = []
        for i, logits in enumerate(chunks):
            cdf = torch.softmax(logits, -1).cumsum(-1)
            idx = torch.searchsorted(cdf, u[:, i : i + 1].contiguous() * cdf[:, -1:])
            cols.append(idx.clamp_(max=logits.shape[-1] - 1))
        out = cols[0] if len(cols) == 1 else torch.cat(cols, -1)
        return out[:, 0] if self.scalar else out

    def mode(self, params: torch.Tensor) -> torch.Tensor:
        """Argmax per dimension."""
        chunks = [params] if len(self.nvec) == 1 else torch.split(params, self.nvec, -1)
        out = torch.stack([c.argmax(-1) for c in chunks], -1)
        return out[:, 0] if self.scalar else out

    def kl(self, p: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """``sum_k p_k (log p_k - log q_k)``, summed over dimensions."""
        return sum(
            (
                (lp.exp() * (lp - lq)).sum(-1)
                for lp, lq in zip(self._log_probs(p), self._log_probs(q), strict=True)
            ),
            torch.zeros(()),
        )


class GaussianHead(ActionHead):
    """Diagonal Gaussian; parameters ``[mean (dim), log_std (dim)]``."""

    def __init__(self, dim: int) -> None:
        self.dim = int(dim)
        self.n_params = 2 * self.dim

    def _split(self, params: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return params[:, : self.dim], params[:, self.dim :]

    def log_prob(self, params: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """``sum_i -((a_i - mu_i) / sigma_i)^2 / 2 - log sigma_i - log(2 pi) / 2``."""
        mean, log_std = self._split(params)
        z = (actions.reshape(mean.shape) - mean) * torch.exp(-log_std)
        return (-0.5 * z.pow(2) - log_std).sum(-1) - 0.5 * _LOG_2PI * self.dim

    def entropy(self, params: torch.Tensor) -> torch.Tensor:
        """``sum_i log sigma_i + (1 + log 2 pi) / 2``."""
        return self._split(params)[1].sum(-1) + 0.5 * (1.0 + _LOG_2PI) * self.dim

    def sample(self, params: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        """``mu + sigma * eps`` with ``eps ~ N(0, I)``."""
        mean, log_std = self._split(params)
        return mean + torch.exp(log_std) * torch.randn(mean.shape, generator=generator)

    def mode(self, params: torch.Tensor) -> torch.Tensor:
        """The mean."""
        return self._split(params)[0]

    def kl(self, p: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """``sum_i log(s_q / s_p) + (s_p^2 + (mu_p - mu_q)^2) / (2 s_q^2) - 1/2``."""
        mp, lp = self._split(p)
        mq, lq = self._split(q)
        var_ratio = torch.exp(2 * (lp - lq))
        return (lq - lp + 0.5 * (var_ratio + (mp - mq).pow(2) * torch.exp(-2 * lq)) - 0.5).sum(-1)
