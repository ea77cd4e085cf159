"""Soft Actor-Critic (Haarnoja et al. 2018, with the automatic temperature of Haarnoja et al. 2019).

The actor is a tanh-squashed Gaussian; two critics and their Polyak-averaged targets give the
soft, clipped double-Q target

``y = r + gamma (1 - terminated) (min_i Q'_i(s', a') - alpha log pi(a' | s'))``, ``a' ~ pi(. | s')``.

Each gradient step computes three losses from the same parameters and applies them in one Adam
step (as the authors' code does; stable-baselines3 steps them one after another):

- temperature: ``L(alpha) = -mean(log_alpha (log pi(a | s) + H_target))`` with ``a ~ pi(. | s)``
  (held fixed), which raises ``alpha`` while the policy's entropy is below ``H_target``
  (default ``-dim(A)``);
- critics: ``sum_i mean (Q_i(s, a) - y)^2``;
- actor: ``mean(alpha log pi(a | s) - min_i Q_i(s, a))``, reparameterised, the critics held fixed;

then moves the targets, ``theta' <- tau theta + (1 - tau) theta'``, every
``target_update_interval`` steps.

See :mod:`apprentice.rl.offpolicy` for collection, replay and the update-to-data ratio.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch
from torch import nn

from apprentice.config import check_fields
from apprentice.registry import Example, register
from apprentice.rl.offpolicy import (
    OffPolicyActorCritic,
    OffPolicyConfig,
    clipped_double_q_target,
    critic_loss,
)
from apprentice.rl.replay import CriticObjectives, Minibatch, polyak


@dataclass(frozen=True, kw_only=True)
class SACConfig(OffPolicyConfig):
    """SAC settings; the defaults are the SAC paper's (and rl-zoo's MuJoCo ones)."""

    algo: ClassVar[str] = "sac"

    ent_coef: float = 0.0
    """A fixed entropy temperature alpha; 0 (the default) learns it (see ``target_entropy``)."""
    ent_coef_init: float = 1.0
    """Initial alpha when it is learned."""
    target_entropy: float | None = None
    """Entropy the learned temperature steers the policy to; None: ``-dim(A)``."""
    target_update_interval: int = 1
    """Gradient steps between target-network updates."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(
            self, positive=("ent_coef_init", "target_update_interval"), nonnegative=("ent_coef",)
        )


def temperature_loss(
    log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float
) -> torch.Tensor:
    """``-mean(log_alpha (log pi(a | s) + H_target))``, the policy's log-densities held fixed."""
    return -(log_alpha * (log_prob.detach() + target_entropy)).mean()


class SAC(OffPolicyActorCritic):
    """Soft Actor-Critic for bounded ``Box`` actions."""

    config_class = SACConfig
    config: SACConfig

    def _build_extra(self) -> None:
        cfg = self.config
        self.learn_alpha = cfg.ent_coef == 0.0
        self.target_entropy = (
            -float(self.actor.dim) if cfg.target_entropy is None else float(cfg.target_entropy)
        )
        init = cfg.ent_coef_init if self.learn_alpha else cfg.ent_coef
        self.log_alpha = nn.Parameter(torch.tensor(math.log(init)), requires_grad=self.learn_alpha)

    def extra_parameters(self) -> list[nn.Parameter]:
        """The temperature, when it is learned."""
        return [self.log_alpha] if self.learn_alpha else []

    @property
    def alpha(self) -> float:
        """The entropy temperature now."""
        return float(self.log_alpha.detach().exp())

    def fit_critic_with(self, objective: CriticObjectives) -> None:
        """Fit the twin critics to ``objective.actor_critic_loss`` in place of the soft TD loss."""
        self.objective = objective.actor_critic_loss

    def soft_values(self, x: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
        """``Q_i(s, a~pi) - alpha log pi(a|s)`` per critic, the actor held fixed: ``(2, batch)``."""
        with torch.no_grad():
            a, log_prob = self.actor.sample(x, self.generator)
        return self.q_values(x, a) - alpha * log_prob

    def soft_q(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, temperature: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The critics' mean ``Q(s, a)`` and soft value of ``s'`` (``temperature`` unused)."""
        actor, alpha = self.actor, self.log_alpha.detach().exp()
        with torch.no_grad():
            x, next_x = actor.encode(obs), actor.encode(next_obs)
            q = self.q_values(x, actor.to_unit(actions)).mean(0)
            return q, self.soft_values(next_x, alpha).mean(0)

    def explore(self, x: torch.Tensor) -> torch.Tensor:
        """A sample of the squashed Gaussian."""
        return self.actor.sample(x, self.actor.generator)[0]

    def td_objective(self, mb: Minibatch, alpha: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The critics' soft TD loss (see the module docstring) and ``Q_i(s, a)``."""
        with torch.no_grad():
            next_a, next_log_prob = self.actor.sample(mb.next_x, self.generator)
            targets = clipped_double_q_target(
                mb.rewards,
                mb.terminated,
                self.q_values(mb.next_x, next_a, target=True),
                self.config.gamma,
                next_log_prob,
                alpha,
            )
        q = self.q_values(mb.x, mb.actions)
        return critic_loss(q, targets), q

    def _gradient_step(self, mb: Minibatch) -> dict[str, float]:
        cfg, actor, x = self.config, self.actor, mb.x
        pi, log_prob = actor.sample(x, self.generator)
        alpha = self.log_alpha.detach().exp()
        objective = self.objective or SAC.td_objective
        loss_critic, q = objective(self, mb, alpha)
        q_pi = self.q_values(x, pi, frozen=True).min(0).values
        loss_actor = (alpha * log_prob - q_pi).mean()
        loss = loss_critic + loss_actor
        out: dict[str, float] = {}
        if self.learn_alpha:
            loss_alpha = temperature_loss(self.log_alpha, log_prob, self.target_entropy)
            loss = loss + loss_alpha
            out["alpha_loss"] = float(loss_alpha.detach())
        self.step(loss)
        if (self.gradient_steps + 1) % cfg.target_update_interval == 0:
            assert self.critic_target is not None
            polyak(self.critic_target, self.critic, cfg.tau)
        out.update(
            critic_loss=float(loss_critic.detach()),
            actor_loss=float(loss_actor.detach()),
            alpha=float(alpha),
            entropy=-float(log_prob.detach().mean()),
            q_mean=float(q.detach().mean()),
        )
        return out

    def state_tensors(self) -> dict[str, torch.Tensor]:
        """The shared state and ``log_alpha``."""
        return {**super().state_tensors(), "log_alpha": self.log_alpha.detach().clone()}

    def load_state_tensors(self, tensors: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`state_tensors`."""
        super().load_state_tensors(tensors)
        with torch.no_grad():
            self.log_alpha.copy_(tensors["log_alpha"])


register(
    SACConfig,
    make=SAC,
    summary="SAC (Haarnoja et al. 2018): soft actor-critic with an automatic entropy "
    "temperature; Box actions.",
    example=Example(
        env="Pendulum-v1",
        steps=400,
        settings=("learning_starts=100", "batch_size=32", "buffer_size=1000", "hidden_sizes=32"),
    ),
)
