"""Proximal policy optimisation (Schulman et al. 2017) with the clipped surrogate objective.

Each update runs ``n_epochs`` passes over the rollout in minibatches of ``batch_size``, minimising

``L = -mean(min(r A, clip(r, 1 - eps, 1 + eps) A)) + vf_coef L_V - ent_coef H``,  ``r = pi / pi_old``,

with advantages from GAE (standardised per minibatch), an optionally clipped value loss, global
gradient-norm clipping and an optional early stop when the approximate KL exceeds ``target_kl``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from apprentice.config import check_fields
from apprentice.errors import UserError
from apprentice.registry import Example, register
from apprentice.rl.common import Rollout, schedule, standardize
from apprentice.rl.onpolicy import OnPolicyConfig, OnPolicyLearner


@dataclass(frozen=True, kw_only=True)
class PPOConfig(OnPolicyConfig):
    """PPO settings (defaults tuned on CartPole-v1; see also :class:`OnPolicyConfig`)."""

    algo: ClassVar[str] = "ppo"

    n_envs: int = 32
    n_steps: int = 32
    gamma: float = 0.98
    gae_lambda: float = 0.8
    learning_rate: float = 1e-3
    lr_schedule: str = "linear"
    n_epochs: int = 10
    """Passes over each rollout."""
    batch_size: int = 512
    """Minibatch size (transitions)."""
    clip_range: float = 0.2
    """The surrogate's ``eps``: the ratio is clipped to ``[1 - eps, 1 + eps]``."""
    clip_schedule: str = "linear"
    """``"constant"`` or ``"linear"`` decay of ``clip_range`` over the run."""
    clip_range_vf: float = 0.0
    """Clip the value prediction's change to this range (0 disables)."""
    target_kl: float = 0.0
    """Stop an update's epochs once the approximate KL exceeds this (0 disables)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(
            self,
            positive=("n_epochs", "batch_size", "clip_range"),
            nonnegative=("clip_range_vf", "target_kl"),
        )
        if self.clip_schedule not in ("constant", "linear"):
            raise UserError(f"clip_schedule: {self.clip_schedule!r} is not 'constant' or 'linear'")


def clipped_surrogate(
    log_probs: torch.Tensor,
    old_log_probs: torch.Tensor,
    advantages: torch.Tensor,
    clip_range: float,
) -> torch.Tensor:
    """``-mean(min(r A, clip(r, 1 - eps, 1 + eps) A))`` with ``r = exp(log_probs - old_log_probs)``."""
    ratio = torch.exp(log_probs - old_log_probs)
    clipped = torch.clamp(ratio, 1.0 - clip_range, 1.0 + clip_range)
    return -torch.min(ratio * advantages, clipped * advantages).mean()


def value_loss(
    values: torch.Tensor, old_values: torch.Tensor, returns: torch.Tensor, clip_range_vf: float
) -> torch.Tensor:
    """``mean((V - R)^2)``; with ``clip_range_vf > 0`` the prediction's change is clipped first."""
    if clip_range_vf > 0:
        values = old_values + torch.clamp(values - old_values, -clip_range_vf, clip_range_vf)
    return (values - returns).pow(2).mean()


class PPO(OnPolicyLearner):
    """PPO for Discrete, MultiDiscrete and Box actions; MLP or CNN encoders."""

    config_class = PPOConfig
    config: PPOConfig

    def update(self, batch: Rollout) -> dict[str, float]:
        """``n_epochs`` of minibatch steps on the clipped objective."""
        cfg, policy = self.config, self.torch_policy
        head = policy.head
        obs, actions = batch.flat("obs"), batch.flat("actions")
        old_logp, adv = batch.flat("log_probs"), batch.flat("advantages")
        returns, old_values = batch.flat("returns"), batch.flat("values")
        n = len(obs)
        lr = self.set_lr()
        clip = schedule(cfg.clip_range, cfg.clip_schedule, self.progress)
        opt = self.optimizers["optimizer"]
        losses: list[torch.Tensor] = []
        for _ in range(cfg.n_epochs):
            order = torch.randperm(n, generator=self.generator)
            for start in range(0, n, cfg.batch_size):
                idx = order[start : start + cfg.batch_size]
                params_mb = policy.dist_params(obs[idx])
                logp = head.log_prob(params_mb, actions[idx])
                a = standardize(adv[idx]) if cfg.normalize_advantage else adv[idx]
                pl = clipped_surrogate(logp, old_logp[idx], a, clip)
                values = self.values(obs[idx])
                vl = value_loss(values, old_values[idx], returns[idx], cfg.clip_range_vf)
                loss = pl + cfg.vf_coef * vl
                if cfg.ent_coef > 0:
                    loss = loss - cfg.ent_coef * head.entropy(params_mb).mean()
                self.step(loss, opt)
                losses.append(torch.stack([pl.detach(), vl.detach()]))
            if (
                cfg.target_kl > 0
                and self._approx_kl(obs, actions, old_logp, clip)[0] > cfg.target_kl
            ):
                break
        kl, clip_fraction, entropy = self._approx_kl(obs, actions, old_logp, clip)
        pl_mean, vl_mean = torch.stack(losses).mean(0).tolist()
        return {
            "policy_loss": pl_mean,
            "value_loss": vl_mean,
            "entropy": entropy,
            "approx_kl": kl,
            "clip_fraction": clip_fraction,
            "learning_rate": lr,
            "clip_range": clip,
            "gradient_steps": float(len(losses)),
        }

    def _approx_kl(
        self, obs: torch.Tensor, actions: torch.Tensor, old_logp: torch.Tensor, clip: float
    ) -> tuple[float, float, float]:
        """Approximate KL ``E[(r - 1) - log r]``, the fraction of clipped ratios, the entropy."""
        policy = self.torch_policy
        with torch.no_grad():
            params = policy.dist_params(obs)
            log_ratio = policy.head.log_prob(params, actions) - old_logp
            ratio = log_ratio.exp()
            kl = ((ratio - 1) - log_ratio).mean().item()
            fraction = ((ratio - 1).abs() > clip).float().mean().item()
            entropy = policy.head.entropy(params).mean().item()
        return kl, fraction, entropy


register(
    PPOConfig,
    make=PPO,
    summary="PPO (Schulman et al. 2017): policy optimisation with the clipped surrogate "
    "objective; the default expert.",
    on_policy=True,
    example=Example(
        env="CartPole-v1",
        steps=512,
        settings=("n_envs=4", "n_steps=32", "batch_size=64", "n_epochs=2"),
    ),
)
