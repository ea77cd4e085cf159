"""Trust region policy optimisation (Schulman et al. 2015) with a separately trained critic.

Each update maximises the importance-sampled surrogate of the rollout's policy ``pi_old``,

``L(theta) = mean(r A) + c_H mean(H(pi_theta))``,  ``r = pi_theta(a | s) / pi_old(a | s)``,

subject to the trust region ``KL_bar(theta) = mean_s KL(pi_old(.|s) || pi_theta(.|s)) <= delta``.
With ``g = grad L`` and ``F`` the Hessian of ``KL_bar`` at ``theta_old`` (the Fisher matrix),
the quadratic model of the constraint gives the natural-gradient step

``s = F^{-1} g`` (conjugate gradient on Fisher-vector products ``F v = grad((grad KL_bar) . v)``,
damped as ``(F + c I) v``),  ``theta = theta_old + beta s`` with ``beta = sqrt(2 delta / s^T F s)``,

so that the model's KL equals ``delta``. A backtracking line search shrinks ``beta`` until the
true surrogate improves and the true KL is within ``delta``; when no step qualifies the policy is
left unchanged. The critic is then fitted to the GAE returns by ``n_critic_updates`` epochs of
Adam minibatch regression on ``mean((V(s) - R)^2)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import torch
from torch import nn

from apprentice.config import check_fields
from apprentice.errors import UserError
from apprentice.registry import Example, register
from apprentice.rl.common import FlatParams, Rollout, standardize
from apprentice.rl.onpolicy import OnPolicyConfig, OnPolicyLearner


@dataclass(frozen=True, kw_only=True)
class TRPOConfig(OnPolicyConfig):
    """TRPO settings (defaults tuned on CartPole-v1; see also :class:`OnPolicyConfig`).

    ``learning_rate``, ``lr_schedule`` and ``max_grad_norm`` apply to the critic's Adam steps.
    """

    algo: ClassVar[str] = "trpo"

    n_envs: int = 8
    n_steps: int = 128
    gae_lambda: float = 0.98
    learning_rate: float = 1e-3
    vf_coef: float = 0.0
    """Unused: the critic has its own optimizer and loss, so this must stay 0."""
    max_grad_norm: float = 0.0
    max_kl: float = 0.01
    """The trust region ``delta``: bound on the mean ``KL(pi_old || pi_new)`` of a step."""
    cg_iters: int = 15
    """Conjugate-gradient iterations for the natural-gradient direction."""
    cg_damping: float = 0.1
    """``c`` in the damped Fisher-vector product ``(F + c I) v``."""
    line_search_steps: int = 10
    """Step sizes ``beta, beta k, beta k^2, ...`` tried before giving up on an update."""
    line_search_shrink: float = 0.8
    """``k``, the factor the line search shrinks the step by, in ``(0, 1)``."""
    n_critic_updates: int = 10
    """Passes of critic regression over each rollout."""
    critic_batch_size: int = 256
    """Minibatch size (transitions) of the critic's regression."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(
            self,
            positive=(
                "max_kl",
                "cg_iters",
                "line_search_steps",
                "n_critic_updates",
                "critic_batch_size",
            ),
            nonnegative=("cg_damping",),
        )
        if not 0.0 < self.line_search_shrink < 1.0:
            raise UserError(
                f"TRPOConfig.line_search_shrink must be in (0, 1), got {self.line_search_shrink}"
            )
        if self.vf_coef != 0.0:
            raise UserError(
                "TRPOConfig.vf_coef must be 0: TRPO fits its critic by a separate optimizer "
                "(tune learning_rate and n_critic_updates instead)"
            )


def surrogate(
    log_probs: torch.Tensor, old_log_probs: torch.Tensor, advantages: torch.Tensor
) -> torch.Tensor:
    """``mean(exp(log_probs - old_log_probs) A)``: the importance-sampled advantage (maximised)."""
    return (torch.exp(log_probs - old_log_probs) * advantages).mean()


def conjugate_gradient(
    matvec: Callable[[torch.Tensor], torch.Tensor],
    b: torch.Tensor,
    iters: int,
    tol: float = 1e-10,
) -> torch.Tensor:
    """Approximately solve ``M x = b`` for symmetric positive definite ``M`` given as ``matvec``.

    From ``x_0 = 0``, ``r_0 = p_0 = b``, each iteration takes
    ``alpha = r^T r / p^T M p``, ``x += alpha p``, ``r -= alpha M p``,
    ``p = r + (r_new^T r_new / r^T r) p``; it stops after ``iters`` iterations or once
    ``r^T r < tol``. In exact arithmetic ``n`` iterations solve an ``n``-dimensional system.
    """
    x = torch.zeros_like(b)
    r = b.clone()
    p = b.clone()
    rr = torch.dot(r, r)
    for _ in range(iters):
        if rr < tol:
            break
        mp = matvec(p)
        alpha = rr / torch.dot(p, mp)
        x += alpha * p
        r -= alpha * mp
        rr_new = torch.dot(r, r)
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x


class TrustRegionStep(NamedTuple):
    """What :func:`trust_region_step` did."""

    objective: float
    """The objective after the step (before it, when the step was rejected)."""
    kl: float
    """The KL after the step (0 when rejected)."""
    step_fraction: float
    """Accepted fraction of the full step ``beta s`` (``k^i``), 0 when none was accepted."""


def _flat(tensors: Sequence[torch.Tensor]) -> torch.Tensor:
    return torch.cat([t.reshape(-1) for t in tensors])


def _assign(params: Sequence[nn.Parameter], flat: torch.Tensor) -> None:
    with torch.no_grad():
        start = 0
        for p in params:
            p.copy_(flat[start : start + p.numel()].view_as(p))
            start += p.numel()


def trust_region_step(
    params: Sequence[nn.Parameter],
    objective: Callable[[], torch.Tensor],
    kl: Callable[[], torch.Tensor],
    *,
    max_kl: float,
    cg_iters: int,
    cg_damping: float,
    line_search_steps: int,
    line_search_shrink: float,
) -> TrustRegionStep:
    """One TRPO step on ``params`` in place: maximise ``objective()`` s.t. ``kl() <= max_kl``.

    ``objective`` and ``kl`` evaluate (with autograd) at the parameters' current values; ``kl``
    must be the mean ``KL(pi_old || pi_theta)`` from the distribution at entry, so zero there.
    The direction is ``s = (F + c I)^{-1} g`` by :func:`conjugate_gradient`, where
    ``g = grad objective`` and ``F v = grad((grad kl) . v)`` (double backprop); the full step is
    ``beta s`` with ``beta = sqrt(2 max_kl / s^T (F + c I) s)``, and the line search tries
    ``k^i beta s`` for ``i = 0 .. line_search_steps - 1`` (``k = line_search_shrink``), accepting
    the first with a larger objective and ``kl() <= max_kl``. Otherwise the parameters are
    restored.
    """
    params = list(params)
    before = objective()
    grad = _flat(torch.autograd.grad(before, params))
    kl_grad = _flat(torch.autograd.grad(kl(), params, create_graph=True))

    def fisher_vector(v: torch.Tensor) -> torch.Tensor:
        hv = torch.autograd.grad(torch.dot(kl_grad, v), params, retain_graph=True)
        return _flat(hv) + cg_damping * v

    direction = conjugate_gradient(fisher_vector, grad, cg_iters)
    curvature = float(torch.dot(direction, fisher_vector(direction)))
    start = _flat([p.detach() for p in params]).clone()
    base = float(before.detach())
    if not (curvature > 0 and math.isfinite(curvature)):
        return TrustRegionStep(base, 0.0, 0.0)
    full_step = direction * math.sqrt(2.0 * max_kl / curvature)
    with torch.no_grad():
        fraction = 1.0
        for _ in range(line_search_steps):
            _assign(params, start + fraction * full_step)
            new_objective, new_kl = float(objective()), float(kl())
            if new_kl <= max_kl and new_objective > base:
                return TrustRegionStep(new_objective, new_kl, fraction)
            fraction *= line_search_shrink
    _assign(params, start)
    return TrustRegionStep(base, 0.0, 0.0)


class TRPO(OnPolicyLearner):
    """TRPO for Discrete, MultiDiscrete and Box actions; MLP or CNN encoders."""

    config_class = TRPOConfig
    config: TRPOConfig

    def _make_optimizers(self) -> None:
        """Adam for the critic only; the policy moves by :func:`trust_region_step`."""
        self.flat = FlatParams(list(self.value_net.parameters()))
        self.optimizers = {
            "critic": torch.optim.Adam(
                [self.flat.param], lr=self.config.learning_rate, eps=1e-5, fused=True
            )
        }

    def update(self, batch: Rollout) -> dict[str, float]:
        """One trust-region policy step, then ``n_critic_updates`` epochs of critic regression.

        Metrics: ``policy_loss`` (minus the objective after the step), ``value_loss`` (mean over
        the critic's minibatches), ``kl`` (of the accepted step), ``entropy`` (before the step)
        and ``step_fraction`` (the line search's accepted ``k^i``, 0 when it rejected them all).
        """
        cfg, policy = self.config, self.torch_policy
        assert batch.advantages is not None and batch.returns is not None
        obs, actions = batch.flat("obs"), batch.flat("actions")
        old_logp, adv = batch.flat("log_probs"), batch.flat("advantages")
        returns = batch.flat("returns")
        if cfg.normalize_advantage:
            adv = standardize(adv)
        with torch.no_grad():
            old_params = policy.dist_params(obs)
            entropy = float(policy.head.entropy(old_params).mean())

        def objective() -> torch.Tensor:
            params = policy.dist_params(obs)
            value = surrogate(policy.head.log_prob(params, actions), old_logp, adv)
            if cfg.ent_coef > 0:
                value = value + cfg.ent_coef * policy.head.entropy(params).mean()
            return value

        def mean_kl() -> torch.Tensor:
            return policy.head.kl(old_params, policy.dist_params(obs)).mean()

        step = trust_region_step(
            list(self.policy_module.parameters()),
            objective,
            mean_kl,
            max_kl=cfg.max_kl,
            cg_iters=cfg.cg_iters,
            cg_damping=cfg.cg_damping,
            line_search_steps=cfg.line_search_steps,
            line_search_shrink=cfg.line_search_shrink,
        )

        lr = self.set_lr()
        opt = self.optimizers["critic"]
        n, value_loss, steps = len(obs), 0.0, 0
        for _ in range(cfg.n_critic_updates):
            order = torch.randperm(n, generator=self.generator)
            for start in range(0, n, cfg.critic_batch_size):
                idx = order[start : start + cfg.critic_batch_size]
                loss = (self.values(obs[idx]) - returns[idx]).pow(2).mean()
                self.step(loss, opt)
                value_loss += loss.item()
                steps += 1
        return {
            "policy_loss": -step.objective,
            "value_loss": value_loss / max(steps, 1),
            "kl": step.kl,
            "entropy": entropy,
            "step_fraction": step.step_fraction,
            "learning_rate": lr,
        }


register(
    TRPOConfig,
    make=TRPO,
    summary="TRPO (Schulman et al. 2015): natural-gradient steps inside a KL trust region; the "
    "GAIL paper's generator.",
    on_policy=True,
    example=Example(
        env="Pendulum-v1", steps=512, settings=("n_envs=2", "n_steps=64", "n_critic_updates=2")
    ),
)
