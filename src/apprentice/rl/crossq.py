"""CrossQ (Bhatt et al., ICLR 2024): SAC without target networks, batch-renormalised critics.

SAC needs Polyak-averaged target critics because a critic that bootstraps from itself chases
its own moving output. CrossQ removes them, and with them the lag they put on learning:

- the critics normalise the input of every linear layer by batch renormalisation (Ioffe 2017:
  batch statistics while the running ones warm up, then the batch normalised towards the
  running statistics, with ``r`` and ``d`` clipped to ``rmax = 3`` and ``dmax = 5``);
- ``(s, a)`` and ``(s', a')`` go through the critics in **one** forward pass, so the batch
  statistics are those of both together. The paper's point: ``a' ~ pi(. | s')`` comes from
  the policy, ``a`` from the replay, and normalising them apart makes one half
  out-of-distribution for the other. The target
  ``y = r + gamma (1 - terminated) (min_i Q_i(s', a') - alpha log pi(a' | s'))`` is the second
  half of that pass, held fixed;
- the actor (and the temperature) step every ``policy_delay`` critic steps, reading the critics
  with their running statistics and their weights held fixed; Adam's ``beta1`` is 0.5.

The actor is SAC's tanh-squashed Gaussian without normalisation, so a CrossQ policy saves,
loads and plays as a SAC policy does. The paper also normalises the actor and widens the
critics to 2,048 units on a GPU; on CPUs the default keeps SAC's (256, 256) networks, whose
gradient step cost 1.2x SAC's on one CPU thread (no target pass, but one joint pass of twice
the rows and the renormalisation); on Hopper-v5 it reached 90% of rl-zoo's best score in 70k
env steps (the README's "Continuous control on two cores").

See :mod:`apprentice.rl.offpolicy` for collection, replay and the update-to-data ratio.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch
from torch import nn

from apprentice.config import check_fields
from apprentice.errors import UserError
from apprentice.registry import Example, register
from apprentice.rl.offpolicy import TwinCritic, clipped_double_q_target, critic_loss
from apprentice.rl.replay import CriticObjectives, Minibatch
from apprentice.rl.sac import SAC, SACConfig, temperature_loss

RMAX, DMAX = 3.0, 5.0
"""Batch renormalisation's clips of ``r`` (the std ratio) and ``d`` (the mean shift)."""


@dataclass(frozen=True, kw_only=True)
class CrossQConfig(SACConfig):
    """CrossQ settings; the defaults are the paper's, with SAC's network sizes (see the module)."""

    algo: ClassVar[str] = "crossq"

    learning_rate: float = 1e-3
    """Adam step size of the actor, the critics and the temperature."""
    learning_starts: int = 5000
    """Env steps of uniformly random acting before the first gradient step."""
    adam_beta1: float = 0.5
    """Adam's first-moment decay (the paper's 0.5; SAC's is 0.9)."""
    policy_delay: int = 3
    """Critic steps per actor (and temperature) step."""
    bn_momentum: float = 0.01
    """Weight of each batch in the running statistics (the paper's 0.99 decay)."""
    bn_eps: float = 1e-3
    """Added to variances before their square root."""
    renorm_warmup: int = 100_000
    """Critic steps that normalise by batch statistics alone, before renormalising."""
    tau: float = 0.005
    """Unused: CrossQ keeps no target critics to average."""
    target_update_interval: int = 1
    """Unused: CrossQ keeps no target critics to update."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(
            self,
            positive=("policy_delay", "bn_eps"),
            unit=("adam_beta1", "bn_momentum"),
            nonnegative=("renorm_warmup",),
        )


class RenormTwinCritic(TwinCritic):
    """:class:`TwinCritic` with batch renormalisation before each linear layer.

    Each member keeps its own statistics, scale and shift per feature; ``steps`` counts the
    batches the statistics have seen. ``frozen`` (the actor's loss) normalises by the running
    statistics and updates nothing.
    """

    steps: torch.Tensor

    def __init__(
        self,
        in_dim: int,
        hidden_sizes: Sequence[int],
        activation: str,
        *,
        momentum: float,
        eps: float,
        warmup: int,
        n: int = 2,
    ) -> None:
        super().__init__(in_dim, hidden_sizes, activation, n)
        self.momentum, self.eps, self.warmup = momentum, eps, warmup
        widths = [in_dim, *hidden_sizes]
        self.scales = nn.ParameterList(nn.Parameter(torch.ones(n, 1, w)) for w in widths)
        self.shifts = nn.ParameterList(nn.Parameter(torch.zeros(n, 1, w)) for w in widths)
        for i, w in enumerate(widths):
            self.register_buffer(f"mean{i}", torch.zeros(n, 1, w))
            self.register_buffer(f"var{i}", torch.ones(n, 1, w))
        self.register_buffer("steps", torch.zeros((), dtype=torch.int64))

    def normalise(self, i: int, h: torch.Tensor, frozen: bool, renorm: bool) -> torch.Tensor:
        """Layer ``i``'s input ``h`` (``(n, batch, width)``), batch-renormalised.

        ``scale (r (h - mean_B) / std_B + d) + shift`` is computed as ``h * a + c`` with
        per-feature ``a`` and ``c``: one pass over ``h`` forward (two with its statistics), a
        few backward, where the textbook sequence of operations made CrossQ's gradient step
        about twice SAC's on CPUs.
        """
        mean: torch.Tensor = getattr(self, f"mean{i}")
        var: torch.Tensor = getattr(self, f"var{i}")
        scale, shift = self.scales[i], self.shifts[i]
        if frozen:
            a = scale.detach() * torch.rsqrt(var + self.eps)
            c = shift.detach() - mean * a
        else:
            batch_var, batch_mean = torch.var_mean(h, dim=1, keepdim=True, correction=0)
            inv = torch.rsqrt(batch_var + self.eps)
            if renorm:
                running_std = torch.sqrt(var + self.eps)
                r = (torch.sqrt(batch_var.detach() + self.eps) / running_std).clamp(
                    1.0 / RMAX, RMAX
                )
                d = ((batch_mean.detach() - mean) / running_std).clamp(-DMAX, DMAX)
                a = scale * inv * r
                c = shift + scale * d - batch_mean * a
            else:
                a = scale * inv
                c = shift - batch_mean * a
            with torch.no_grad():
                mean.lerp_(batch_mean, self.momentum)
                var.lerp_(batch_var, self.momentum)
        out: torch.Tensor = torch.addcmul(c, h, a)
        return out

    def forward(self, x: torch.Tensor, frozen: bool = False) -> torch.Tensor:
        """``Q_i`` of input rows ``x``, shape ``(n, batch)``; not ``frozen``: one training batch."""
        renorm = int(self.steps) >= self.warmup
        h = x.unsqueeze(0).expand(self.n, *x.shape)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if frozen:
                w, b = w.detach(), b.detach()
            h = self.normalise(i, h, frozen, renorm)
            if i < last:
                h = self.act(torch.baddbmm(b, h, w))
        if not frozen:
            self.steps.add_(1)
        q: torch.Tensor = (h * w.transpose(1, 2)).sum(-1) + b[..., 0]
        return q


class CrossQ(SAC):
    """CrossQ for bounded ``Box`` actions (see the module docstring)."""

    config_class = CrossQConfig
    config: CrossQConfig
    target_critic = False

    def make_critic(self, in_dim: int) -> TwinCritic:
        """Batch-renormalised twin critics."""
        cfg = self.config
        return RenormTwinCritic(
            in_dim,
            cfg.hidden_sizes,
            cfg.activation,
            momentum=cfg.bn_momentum,
            eps=cfg.bn_eps,
            warmup=cfg.renorm_warmup,
        )

    def adam_betas(self) -> tuple[float, float]:
        """``(adam_beta1, 0.999)``."""
        return (self.config.adam_beta1, 0.999)

    def fit_critic_with(self, objective: CriticObjectives) -> None:
        """Refused: CrossQ has no target critics for a replaced critic objective."""
        raise UserError(
            "CrossQ has no target critics for a replaced critic objective (IQ-Learn); use SAC"
        )

    def soft_q(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, temperature: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Refused, as :meth:`fit_critic_with`."""
        self.fit_critic_with(None)  # type: ignore[arg-type]
        raise AssertionError  # unreachable: fit_critic_with raised

    def _gradient_step(self, mb: Minibatch) -> dict[str, float]:
        cfg, actor, x, n = self.config, self.actor, mb.x, len(mb.x)
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():
            next_a, next_log_prob = actor.sample(mb.next_x, self.generator)
        joint = torch.cat([torch.cat([x, mb.actions], -1), torch.cat([mb.next_x, next_a], -1)])
        q_all = self.critic(joint)
        q, next_q = q_all[:, :n], q_all[:, n:].detach()
        targets = clipped_double_q_target(
            mb.rewards, mb.terminated, next_q, cfg.gamma, next_log_prob, alpha
        )
        loss = loss_critic = critic_loss(q, targets)
        out = {
            "critic_loss": float(loss_critic.detach()),
            "q_mean": float(q.detach().mean()),
            "alpha": float(alpha),
        }
        if (self.gradient_steps + 1) % cfg.policy_delay == 0:
            pi, log_prob = actor.sample(x, self.generator)
            q_pi = self.q_values(x, pi, frozen=True).min(0).values
            loss_actor = (alpha * log_prob - q_pi).mean()
            loss = loss + loss_actor
            out.update(
                actor_loss=float(loss_actor.detach()), entropy=-float(log_prob.detach().mean())
            )
            if self.learn_alpha:
                loss_alpha = temperature_loss(self.log_alpha, log_prob, self.target_entropy)
                loss = loss + loss_alpha
                out["alpha_loss"] = float(loss_alpha.detach())
        self.step(loss)
        return out


register(
    CrossQConfig,
    make=CrossQ,
    summary="CrossQ (Bhatt et al. 2024): SAC without target networks, batch-renormalised "
    "critics over (s, a) and (s', a') together; Box actions.",
    example=Example(
        env="Pendulum-v1",
        steps=400,
        settings=("learning_starts=100", "batch_size=32", "buffer_size=1000", "hidden_sizes=32"),
    ),
)
