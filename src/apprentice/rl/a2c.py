"""Synchronous advantage actor-critic (A2C; Mnih et al. 2016, synchronous variant).

One gradient step per rollout on

``L = -mean(log pi(a|s) A) + vf_coef mean((V(s) - R)^2) - ent_coef H``,

with ``n_steps``-step (GAE with ``lambda``) advantages, RMSprop as in the paper and gradient-norm
clipping.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from apprentice.config import check_fields
from apprentice.registry import Example, register
from apprentice.rl.common import FlatParams, Rollout, standardize
from apprentice.rl.onpolicy import OnPolicyConfig, OnPolicyLearner


@dataclass(frozen=True, kw_only=True)
class A2CConfig(OnPolicyConfig):
    """A2C settings (see :class:`OnPolicyConfig`); defaults are the paper's, tuned for CartPole."""

    algo: ClassVar[str] = "a2c"

    n_envs: int = 16
    n_steps: int = 8
    gamma: float = 0.99
    gae_lambda: float = 1.0
    learning_rate: float = 7e-4
    lr_schedule: str = "constant"
    normalize_advantage: bool = False
    rms_alpha: float = 0.99
    """RMSprop's smoothing constant."""
    rms_eps: float = 1e-5
    """RMSprop's epsilon."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, positive=("rms_eps",), unit=("rms_alpha",))


def policy_gradient_loss(log_probs: torch.Tensor, advantages: torch.Tensor) -> torch.Tensor:
    """``-mean(log pi(a|s) A)``, the advantages held constant."""
    return -(log_probs * advantages.detach()).mean()


class A2C(OnPolicyLearner):
    """A2C for Discrete, MultiDiscrete and Box actions; MLP or CNN encoders."""

    config_class = A2CConfig
    config: A2CConfig

    def _make_optimizers(self) -> None:
        cfg = self.config
        self.flat = FlatParams([*self.policy_module.parameters(), *self.value_net.parameters()])
        self.optimizers = {
            "optimizer": torch.optim.RMSprop(
                [self.flat.param], lr=cfg.learning_rate, alpha=cfg.rms_alpha, eps=cfg.rms_eps
            )
        }

    def update(self, batch: Rollout) -> dict[str, float]:
        """One gradient step on the whole rollout."""
        cfg, policy = self.config, self.torch_policy
        obs, actions = batch.flat("obs"), batch.flat("actions")
        adv, returns = batch.flat("advantages"), batch.flat("returns")
        if cfg.normalize_advantage:
            adv = standardize(adv)
        lr = self.set_lr()
        params_out = policy.dist_params(obs)
        pl = policy_gradient_loss(policy.head.log_prob(params_out, actions), adv)
        entropy = policy.head.entropy(params_out).mean()
        vl = (self.values(obs) - returns).pow(2).mean()
        loss = pl + cfg.vf_coef * vl - cfg.ent_coef * entropy
        norm = self.step(loss, self.optimizers["optimizer"])
        return {
            "policy_loss": pl.item(),
            "value_loss": vl.item(),
            "entropy": entropy.item(),
            "grad_norm": norm.item(),
            "learning_rate": lr,
        }


register(
    A2CConfig,
    make=A2C,
    summary="A2C (Mnih et al. 2016): synchronous advantage actor-critic.",
    on_policy=True,
    example=Example(env="CartPole-v1", steps=512, settings=("n_envs=4", "n_steps=8")),
)
