"""Twin Delayed DDPG (Fujimoto et al. 2018): a deterministic actor, twin critics, three fixes.

Each gradient step fits both critics to the clipped double-Q target of a smoothed target action,

``a' = clip(mu'(s') + clip(eps, -c, c), -1, 1)``, ``eps ~ N(0, sigma^2)``,
``y = r + gamma (1 - terminated) min_i Q'_i(s', a')``,

and every ``policy_delay`` steps (the delayed actor) adds the actor's loss ``-mean Q_1(s,
mu(s))`` (the critics held fixed; both losses applied in one Adam step) and then moves the
actor's and the critics' targets by Polyak averaging. Exploration adds
``N(0, action_noise^2)`` to ``mu(s)`` (in the actor's ``[-1, 1]`` units) and clips.

See :mod:`apprentice.rl.offpolicy` for collection, replay and the update-to-data ratio.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import ClassVar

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
from apprentice.rl.replay import Minibatch, polyak


@dataclass(frozen=True, kw_only=True)
class TD3Config(OffPolicyConfig):
    """TD3 settings; the defaults are the TD3 paper's (and rl-zoo's MuJoCo ones)."""

    algo: ClassVar[str] = "td3"

    learning_rate: float = 1e-3
    """Adam step size of the actor and the critics."""
    policy_delay: int = 2
    """Critic steps per actor (and target) step."""
    target_policy_noise: float = 0.2
    """Std of the target smoothing noise, in ``[-1, 1]`` action units."""
    target_noise_clip: float = 0.5
    """The smoothing noise is clipped to ``±target_noise_clip``."""
    action_noise: float = 0.1
    """Std of the Gaussian exploration noise, in ``[-1, 1]`` action units."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(
            self,
            positive=("policy_delay",),
            nonnegative=("target_policy_noise", "target_noise_clip", "action_noise"),
        )


def smoothed_target_actions(
    target_actions: torch.Tensor, noise: torch.Tensor, noise_clip: float
) -> torch.Tensor:
    """``clip(mu'(s') + clip(noise, -c, c), -1, 1)``: TD3's target policy smoothing."""
    return (target_actions + noise.clamp(-noise_clip, noise_clip)).clamp(-1.0, 1.0)


class TD3(OffPolicyActorCritic):
    """TD3 for bounded ``Box`` actions."""

    config_class = TD3Config
    config: TD3Config
    stochastic_actor = False

    def _build_extra(self) -> None:
        self.actor_target = copy.deepcopy(self.actor.module).requires_grad_(False)

    def explore(self, x: torch.Tensor) -> torch.Tensor:
        """``clip(mu(s) + N(0, action_noise^2), -1, 1)``."""
        mu = self.actor.deterministic(x)
        noise = torch.randn(mu.shape, generator=self.actor.generator) * self.config.action_noise
        return (mu + noise).clamp(-1.0, 1.0)

    def _gradient_step(self, mb: Minibatch) -> dict[str, float]:
        cfg, actor = self.config, self.actor
        x, actions, rewards, terminated, next_x = (
            mb.x,
            mb.actions,
            mb.rewards,
            mb.terminated,
            mb.next_x,
        )
        with torch.no_grad():
            mu_next = torch.tanh(self.actor_target(next_x))
            noise = torch.randn(mu_next.shape, generator=self.generator) * cfg.target_policy_noise
            next_a = smoothed_target_actions(mu_next, noise, cfg.target_noise_clip)
            targets = clipped_double_q_target(
                rewards, terminated, self.q_values(next_x, next_a, target=True), cfg.gamma
            )
        q = self.q_values(x, actions)
        loss = critic_loss(q, targets)
        out = {"critic_loss": float(loss.detach()), "q_mean": float(q.detach().mean())}
        delayed = (self.gradient_steps + 1) % cfg.policy_delay == 0
        if delayed:
            actor_loss = -self.q_values(x, actor.deterministic(x), frozen=True)[0].mean()
            loss = loss + actor_loss
            out["actor_loss"] = float(actor_loss.detach())
        self.step(loss)
        if delayed:
            assert self.critic_target is not None
            polyak(self.critic_target, self.critic, cfg.tau)
            polyak(self.actor_target, actor.module, cfg.tau)
        return out

    def extra_modules(self) -> dict[str, nn.Module]:
        """The actor's target."""
        return {"actor_target": self.actor_target}


register(
    TD3Config,
    make=TD3,
    summary="TD3 (Fujimoto et al. 2018): twin critics, target smoothing, a delayed "
    "deterministic actor; Box actions.",
    example=Example(
        env="Pendulum-v1",
        steps=400,
        settings=("learning_starts=100", "batch_size=32", "buffer_size=1000", "hidden_sizes=32"),
    ),
)
