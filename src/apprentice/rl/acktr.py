"""ACKTR: actor-critic with Kronecker-factored trust region (Wu et al. 2017).

An A2C objective over each rollout,

``L = -mean(A log pi(a | s)) + c_V mean((V(s) - R)^2) - c_H mean(H(pi(. | s)))``,

is minimised by natural-gradient steps. Actor and critic are separate networks here, so each
gets its own K-FAC preconditioner and trust region (the paper's Section 3.2 for disjoint
networks). The Fisher matrix of each ``nn.Linear`` / ``nn.Conv2d`` layer is approximated by K-FAC (Martens & Grosse 2015; Grosse &
Martens 2016 for convolutions) as a Kronecker product ``F_l = A (x) G`` of the second moments of
the layer's inputs ``a`` (with a homogeneous 1 for the bias) and of the log-likelihood gradients
``g`` with respect to its outputs. The log-likelihood is the model's own: ``log pi(a~ | s)`` for
actions ``a~`` sampled from the policy, and ``log N(v~ | V(s), 1)`` for ``v~ = V(s) + N(0, 1)``
for the critic (whose output is read as a unit-variance Gaussian). See :class:`KFAC`.

With ``Delta = F^{-1} grad L`` (damped), the step ``theta -= eta Delta`` uses momentum SGD and
the paper's trust region: ``eta = min(eta_max, sqrt(2 delta / (Delta^T F Delta)))``, so that the
quadratic model of the KL a step causes stays within ``delta`` (``kl_clip``). Parameters outside
those layers (a Gaussian policy's ``log_std``) take plain momentum-SGD steps, ``Delta = grad L``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import nn
from torch.nn import functional

from apprentice.config import check_fields
from apprentice.errors import UserError
from apprentice.registry import Example, register
from apprentice.rl.common import Rollout, standardize
from apprentice.rl.onpolicy import OnPolicyConfig, OnPolicyLearner


@dataclass(frozen=True, kw_only=True)
class ACKTRConfig(OnPolicyConfig):
    """ACKTR settings (defaults tuned on CartPole-v1; see also :class:`OnPolicyConfig`).

    ``learning_rate`` is ``eta_max``, the step size before the trust region shrinks it.
    """

    algo: ClassVar[str] = "acktr"

    n_envs: int = 16
    n_steps: int = 16
    learning_rate: float = 0.25
    ent_coef: float = 0.01
    max_grad_norm: float = 0.0
    """Unused: ACKTR bounds its steps by ``kl_clip``, so this must stay 0."""
    kl_clip: float = 0.0002
    """``delta``: the bound on the quadratic-model KL ``eta^2 Delta^T F Delta / 2`` of a step.

    The paper's 0.001 is too loose on CartPole: momentum and the running factors' lag let the
    actual per-update KL run one to two orders of magnitude above it (see the ``kl`` metric)."""
    momentum: float = 0.9
    """Momentum of the SGD steps on the preconditioned gradient, in ``[0, 1)``."""
    kfac_damping: float = 0.01
    """``lambda``: Tikhonov damping added to each Kronecker factor, ``(A + lambda I)``."""
    stat_decay: float = 0.99
    """Running averages keep this much of the old factors per update, in ``[0, 1)``."""
    kfac_update: int = 10
    """Refresh the factors' eigendecompositions (their damped inverses) every this many updates."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(
            self,
            positive=("kl_clip", "kfac_damping", "kfac_update"),
            unit=("momentum", "stat_decay"),
        )
        for name in ("momentum", "stat_decay"):
            if getattr(self, name) == 1.0:
                raise UserError(f"ACKTRConfig.{name} must be below 1, got 1.0")
        if self.max_grad_norm != 0.0:
            raise UserError(
                "ACKTRConfig.max_grad_norm must be 0: ACKTR bounds each step by kl_clip instead"
            )


def trust_region_lr(lr: float, kl_clip: float, curvature: float) -> float:
    """``min(lr, sqrt(2 kl_clip / curvature))`` with ``curvature = Delta^T F Delta``.

    A step ``eta Delta`` changes the policy by ``KL ~ eta^2 Delta^T F Delta / 2``; this is the
    largest ``eta <= lr`` that keeps that below ``kl_clip`` (``lr`` when ``curvature <= 0``).
    """
    if not curvature > 0:
        return lr
    return min(lr, math.sqrt(2.0 * kl_clip / curvature))


def _patches(layer: nn.Conv2d, x: torch.Tensor) -> torch.Tensor:
    """The conv's input patches, one row per (image, output position): ``(B * T, C k_h k_w)``."""
    padding = layer.padding
    assert not isinstance(padding, str)  # refused by KFAC
    cols = functional.unfold(
        x, layer.kernel_size, dilation=layer.dilation, padding=padding, stride=layer.stride
    )
    return cols.transpose(1, 2).reshape(-1, cols.shape[1])


class _Factors:
    """One layer's running factors and their eigendecompositions."""

    def __init__(self) -> None:
        self.A: torch.Tensor | None = None
        self.G: torch.Tensor | None = None
        self.eig: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor] | None = None
        """``(Q_A, d_A, Q_G, d_G)`` at the last refresh."""


class KFAC:
    """K-FAC preconditioner for every ``nn.Linear`` and ``nn.Conv2d`` layer of some modules.

    Usage per update: run the forward pass inside :meth:`capture` (forward hooks record each
    layer's input and output), call :meth:`update_stats` with a log-likelihood summed over the
    batch (its gradients with respect to the layer outputs give ``g``), backpropagate the loss,
    then :meth:`precondition` replaces each layer's gradient by its natural gradient.

    For a layer with ``W`` of shape ``(out, in)`` and bias ``b`` (a conv's ``W`` reshaped to
    ``(out, C k_h k_w)``), per batch of ``B`` samples:

    * Linear: ``A^ = (1/B) sum_i a_i a_i^T`` with ``a_i = [x_i, 1]``;
      ``G^ = (1/B) sum_i g_i g_i^T`` with ``g_i = d log p_i / d s_i`` the output's gradient.
    * Conv2d (KFC, assuming spatially homogeneous, uncorrelated derivatives): ``a_{i,t}`` is the
      input patch at output position ``t`` of ``T`` (plus a 1); ``A^ = (1/BT) sum_{i,t} a a^T``
      averages over positions and ``G^ = (1/B) sum_{i,t} g_{i,t} g_{i,t}^T`` sums over them,
      so that ``A (x) G = T A_bar (x) G_bar`` with ``A_bar``, ``G_bar`` the per-position means
      (KFC's ``Omega (x) Gamma``).

    Running averages ``A = d A + (1 - d) A^`` (``d = stat_decay``, starting at the first
    estimate). Every ``update_every`` calls the eigendecompositions ``A = Q_A diag(d_A) Q_A^T``,
    ``G = Q_G diag(d_G) Q_G^T`` are refreshed; between refreshes the last ones are used. The
    preconditioned gradient with factored Tikhonov damping ``lambda`` is

    ``Delta = (G + lambda I)^{-1} [grad W, grad b] (A + lambda I)^{-1}
    = Q_G [(Q_G^T grad Q_A) / ((d_G + lambda)(d_A + lambda)^T)] Q_A^T``.

    Each layer must be applied once per captured forward pass.
    """

    def __init__(
        self,
        modules: Iterable[nn.Module],
        *,
        damping: float,
        stat_decay: float,
        update_every: int,
    ) -> None:
        modules = list(modules)
        self.damping = damping
        self.stat_decay = stat_decay
        self.update_every = update_every
        self.steps = 0
        """Calls of :meth:`update_stats` so far."""
        self.layers: list[nn.Linear | nn.Conv2d] = []
        for module in modules:
            for layer in module.modules():
                if isinstance(layer, nn.Conv2d) and (
                    layer.groups != 1
                    or layer.padding_mode != "zeros"
                    or isinstance(layer.padding, str)
                ):
                    raise UserError(
                        f"ACKTR's K-FAC supports Conv2d with groups=1 and integer zero padding; "
                        f"got {layer}"
                    )
                if isinstance(layer, nn.Linear | nn.Conv2d):
                    self.layers.append(layer)
                    layer.register_forward_hook(self._record)
        self.factors = [_Factors() for _ in self.layers]
        self._capturing = False
        self._records: dict[nn.Module, tuple[torch.Tensor, torch.Tensor]] = {}
        covered = {id(p) for layer in self.layers for p in layer.parameters()}
        self.other_params = [
            p for module in modules for p in module.parameters() if id(p) not in covered
        ]
        """Parameters outside the K-FAC layers (e.g. a Gaussian ``log_std``): left as they are."""

    def _record(self, layer: nn.Module, inputs: tuple[Any, ...], output: torch.Tensor) -> None:
        if self._capturing:
            self._records[layer] = (inputs[0].detach(), output)

    @contextmanager
    def capture(self) -> Iterator[None]:
        """Record layer inputs and outputs of the forward passes run inside this block."""
        self._capturing, self._records = True, {}
        try:
            yield
        finally:
            self._capturing = False

    def update_stats(self, log_likelihood: torch.Tensor) -> None:
        """Fold the captured batch into the running factors (refreshing eigens when due).

        ``log_likelihood`` is a sum over samples of ``log p(y~_i | x_i)`` with ``y~`` sampled
        from the model, built on the captured forward pass (kept for a later backward).
        """
        seen = [i for i, layer in enumerate(self.layers) if layer in self._records]
        outputs = [self._records[self.layers[i]][1] for i in seen]
        grads: Sequence[torch.Tensor | None] = torch.autograd.grad(
            log_likelihood, outputs, retain_graph=True, allow_unused=True
        )
        for i, grad in zip(seen, grads, strict=True):
            if grad is None:
                continue
            layer = self.layers[i]
            a_new, g_new = self.batch_factors(layer, self._records[layer][0], grad)
            f = self.factors[i]
            d = self.stat_decay
            f.A = a_new if f.A is None else d * f.A + (1 - d) * a_new
            f.G = g_new if f.G is None else d * f.G + (1 - d) * g_new
        if self.steps % self.update_every == 0:
            for f in self.factors:
                if f.A is not None and f.G is not None:
                    d_a, q_a = torch.linalg.eigh(f.A)
                    d_g, q_g = torch.linalg.eigh(f.G)
                    # contiguous, as a loaded checkpoint's are: the same layout, the same bits
                    f.eig = (
                        q_a.contiguous(),
                        d_a.clamp(min=0.0),
                        q_g.contiguous(),
                        d_g.clamp(min=0.0),
                    )
        self.steps += 1
        self._records = {}

    @staticmethod
    def batch_factors(
        layer: nn.Linear | nn.Conv2d, x: torch.Tensor, grad_out: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(A^, G^)`` of one batch for a layer's input ``x`` and output gradient (see class)."""
        batch = x.shape[0]
        if isinstance(layer, nn.Conv2d):
            a = _patches(layer, x)
            g = grad_out.permute(0, 2, 3, 1).reshape(-1, grad_out.shape[1])
        else:
            a, g = x.reshape(-1, x.shape[-1]), grad_out.reshape(-1, grad_out.shape[-1])
        if layer.bias is not None:
            a = torch.cat([a, a.new_ones(len(a), 1)], 1)
        return a.T @ a / len(a), g.T @ g / batch

    def precondition(self) -> float:
        """Replace the K-FAC layers' ``.grad`` by ``Delta``; return ``Delta^T F Delta``.

        ``Delta^T F Delta = sum <grad, Delta>`` over every parameter, the other parameters
        counting with ``F = I`` (their gradients are left as they are). Layers never captured
        keep their gradient and count likewise.
        """
        total = 0.0
        for layer, f in zip(self.layers, self.factors, strict=True):
            weight = layer.weight
            if weight.grad is None:
                continue
            grad = weight.grad.reshape(weight.shape[0], -1)
            bias = layer.bias
            if bias is not None:
                if bias.grad is None:
                    bias.grad = torch.zeros_like(bias)
                grad = torch.cat([grad, bias.grad[:, None]], 1)
            if f.eig is None:
                total += float((grad * grad).sum())
                continue
            q_a, d_a, q_g, d_g = f.eig
            lam = self.damping
            delta = (
                q_g @ ((q_g.T @ grad @ q_a) / ((d_g + lam)[:, None] * (d_a + lam)[None])) @ q_a.T
            )
            total += float((grad * delta).sum())
            if bias is not None and bias.grad is not None:
                bias.grad.copy_(delta[:, -1])
                delta = delta[:, :-1]
            weight.grad.copy_(delta.reshape(weight.shape))
        for p in self.other_params:
            if p.grad is not None:
                total += float((p.grad * p.grad).sum())
        return total

    def state_tensors(self, prefix: str) -> dict[str, torch.Tensor]:
        """Factors, eigendecompositions and the step count as named tensors."""
        out = {f"{prefix}.steps": torch.tensor(self.steps)}
        for i, f in enumerate(self.factors):
            if f.A is not None and f.G is not None:
                out[f"{prefix}.{i}.A"], out[f"{prefix}.{i}.G"] = f.A, f.G
            if f.eig is not None:
                for name, t in zip(("QA", "dA", "QG", "dG"), f.eig, strict=True):
                    out[f"{prefix}.{i}.{name}"] = t
        return out

    def load_state_tensors(self, tensors: dict[str, torch.Tensor], prefix: str) -> None:
        """Restore :meth:`state_tensors`."""
        self.steps = int(tensors[f"{prefix}.steps"])
        for i, f in enumerate(self.factors):
            key = f"{prefix}.{i}"
            f.A = tensors[f"{key}.A"].clone() if f"{key}.A" in tensors else None
            f.G = tensors[f"{key}.G"].clone() if f"{key}.G" in tensors else None
            f.eig = None
            if f"{key}.QA" in tensors:
                q_a, d_a, q_g, d_g = (
                    tensors[f"{key}.{n}"].clone() for n in ("QA", "dA", "QG", "dG")
                )
                f.eig = (q_a, d_a, q_g, d_g)


class ACKTR(OnPolicyLearner):
    """ACKTR for Discrete, MultiDiscrete and Box actions; MLP or CNN encoders."""

    config_class = ACKTRConfig
    config: ACKTRConfig

    def _make_optimizers(self) -> None:
        """Momentum SGD for actor and critic, each stepping along its own K-FAC natural gradient."""
        cfg = self.config
        self.kfacs: dict[str, KFAC] = {}
        self.optimizers = {}
        for name, module in (("actor", self.policy_module), ("critic", self.value_net)):
            self.kfacs[name] = KFAC(
                [module],
                damping=cfg.kfac_damping,
                stat_decay=cfg.stat_decay,
                update_every=cfg.kfac_update,
            )
            self.optimizers[name] = torch.optim.SGD(
                module.parameters(), lr=cfg.learning_rate, momentum=cfg.momentum
            )

    def update(self, batch: Rollout) -> dict[str, float]:
        """One K-FAC natural-gradient step each for actor and critic, scaled to the trust region.

        Besides the losses it reports ``kl``, the mean ``KL(pi_old || pi_new)`` the actor's step
        actually caused on the batch, and ``effective_lr_actor`` / ``effective_lr_critic``
        (each ``eta``).
        """
        cfg, policy, head = self.config, self.torch_policy, self.torch_policy.head
        assert batch.advantages is not None and batch.returns is not None
        obs, actions = batch.flat("obs"), batch.flat("actions")
        adv, returns = batch.flat("advantages"), batch.flat("returns")
        if cfg.normalize_advantage:
            adv = standardize(adv)
        lr = self.set_lr()
        with self.kfacs["actor"].capture():
            params = policy.dist_params(obs)
        with self.kfacs["critic"].capture():
            values = self.values(obs)
        entropy = head.entropy(params).mean()
        policy_loss = -(adv * head.log_prob(params, actions)).mean()
        value_loss = (values - returns).pow(2).mean()
        loss = policy_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy

        sampled = head.sample(params.detach(), self.generator)
        targets = values.detach() + torch.randn(values.shape, generator=self.generator)
        self.kfacs["actor"].update_stats(head.log_prob(params, sampled).sum())
        self.kfacs["critic"].update_stats(-0.5 * (values - targets).pow(2).sum())

        for opt in self.optimizers.values():
            opt.zero_grad(set_to_none=True)
        torch.autograd.backward(loss)
        out = {
            "policy_loss": policy_loss.item(),
            "value_loss": value_loss.item(),
            "entropy": entropy.item(),
            "learning_rate": lr,
        }
        for name, kfac in self.kfacs.items():
            eta = trust_region_lr(lr, cfg.kl_clip, kfac.precondition())
            scale = eta / lr if lr > 0 else 0.0
            opt = self.optimizers[name]
            grads = [p.grad for g in opt.param_groups for p in g["params"] if p.grad is not None]
            if not math.isfinite(scale) or not all(bool(torch.isfinite(g).all()) for g in grads):
                # a degenerate factor (a batch of identical inputs, say) gives no usable step:
                # skip it rather than write NaN into the network
                out[f"effective_lr_{name}"] = 0.0
                out[f"skipped_{name}"] = 1.0
                continue
            for grad in grads:
                grad.mul_(scale)
            opt.step()
            out[f"effective_lr_{name}"] = eta
        with torch.no_grad():
            out["kl"] = float(head.kl(params.detach(), policy.dist_params(obs)).mean())
        return out

    def state_tensors(self) -> dict[str, torch.Tensor]:
        """The base state plus the K-FAC factors."""
        out = super().state_tensors()
        for name, kfac in self.kfacs.items():
            out.update(kfac.state_tensors(f"kfac.{name}"))
        return out

    def load_state_tensors(self, tensors: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`state_tensors`."""
        super().load_state_tensors(tensors)
        for name, kfac in self.kfacs.items():
            kfac.load_state_tensors(tensors, f"kfac.{name}")


register(
    ACKTRConfig,
    make=ACKTR,
    summary="ACKTR (Wu et al. 2017): actor-critic with Kronecker-factored natural gradients.",
    on_policy=True,
    example=Example(env="CartPole-v1", steps=512, settings=("n_envs=4", "n_steps=16")),
)
