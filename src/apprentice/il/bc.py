"""Behaviour cloning: supervised learning of the demonstrator's actions (the GAIL paper, the self-driving IRL survey, the Duckietown thesis).

The loss on a batch of ``B`` state-action pairs, with ``theta`` the policy's parameters:

* ``nll`` (the default for ``Discrete`` and ``MultiDiscrete`` actions, and an option for ``Box``)::

      L = -1/B sum_i log pi(a_i | s_i) - ent_weight * 1/B sum_i H(pi(. | s_i)) + l2_weight * sum ||theta||^2

* ``mse`` (the default for ``Box`` actions: steering, throttle)::

      L = 1/(B d) sum_i sum_j (mu_j(s_i) - a_ij)^2 + l2_weight * sum ||theta||^2

  where ``mu`` is the Gaussian policy's mean. MSE does not train the policy's ``log_std``; after
  fitting it is set to the per-dimension root-mean-square residual on the training pairs, its
  maximum-likelihood value given the means, so sampled actions spread as the demonstrator's did.

Training is the Duckietown thesis's recipe: the pairs are shuffled and split into training and validation
parts (by steps, so that even one demonstration can be split), Adam on minibatches, and early
stopping: when the validation loss (the data term of ``L``) has not improved for ``patience``
epochs, training stops and the weights of the best epoch are restored.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from apprentice.config import check_fields
from apprentice.data.dataset import Dataset
from apprentice.data.types import Transitions
from apprentice.errors import UserError
from apprentice.nn.heads import GaussianHead
from apprentice.nn.networks import check_network_fields, named_architecture
from apprentice.nn.torch_policy import TorchPolicy
from apprentice.progress import Progress
from apprentice.registry import Example, Kind, Task, Trained, register
from apprentice.rl.common import FlatParams
from apprentice.rl.learner import auto_threads, torch_threads
from apprentice.runlog import RunLog

LOSSES = ("auto", "nll", "mse")

Augment = Callable[[torch.Tensor, torch.Generator], torch.Tensor]
"""``augment(x, generator) -> x'``: a transformation of an encoded training batch (float, images
channel-first in ``[0, 1]``) of the same shape, e.g. random shifts or colour jitter; it draws its
randomness from ``generator``. Applied to training batches only, never to validation."""


@dataclass(frozen=True, kw_only=True)
class BCConfig:
    """Behaviour cloning settings.

    The recipe is the Duckietown thesis's, but its step size, batch and patience (1e-4, 32, 20) were chosen
    for tens of thousands of camera frames. The defaults here are tuned on classic-control
    demonstrations (hundreds to thousands of pairs, ``apprentice bench classic-imitation``); set the
    Duckietown thesis's for large image datasets.
    """

    algo: ClassVar[str] = "bc"
    kind: ClassVar[Kind] = "imitation"

    loss: str = "auto"
    """``auto`` (``nll`` for Discrete/MultiDiscrete actions, ``mse`` for Box), ``nll`` or ``mse``."""

    network: str = "auto"
    """``auto`` (an MLP for vectors, a CNN for images), ``mlp``, ``cnn`` (Nature CNN),
    ``small-cnn`` (the Duckietown thesis's lane-following CNN) or ``pilotnet`` (the self-driving IRL survey's steering network)."""

    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden layer widths of the MLP."""

    activation: str = "tanh"
    """MLP activation: tanh, relu, leaky_relu or elu."""

    normalize_obs: bool = True
    """Standardise vector observations by the training pairs' mean and std (kept in the saved
    policy); images are scaled to [0, 1] instead and ignore this."""

    learning_rate: float = 3e-3
    """Adam step size (the Duckietown thesis: 1e-4, on 32k to 98k camera frames)."""

    batch_size: int = 64
    """Pairs per gradient step (the Duckietown thesis: 32)."""

    epochs: int = 200
    """Most passes over the training pairs."""

    patience: int = 10
    """Stop after this many epochs without a better validation loss (the Duckietown thesis: 20); 0 never
    stops early."""

    val_fraction: float = 0.2
    """Share of the pairs held out for validation (the Duckietown thesis: 20%); 0 trains on all for ``epochs``."""

    ent_weight: float = 0.0
    """Weight of the entropy bonus (``nll`` only)."""

    l2_weight: float = 0.0
    """Weight of the squared L2 norm of the parameters."""

    log_std_init: float = 0.0
    """Initial log standard deviation of a Gaussian policy (Box actions)."""

    threads: int = 0
    """Torch threads while training; 0: one for MLPs (faster for small networks), every core
    for CNNs."""

    def __post_init__(self) -> None:
        if self.loss not in LOSSES:
            raise UserError(f"BCConfig.loss: {self.loss!r} is not one of {', '.join(LOSSES)}")
        check_network_fields(self)
        check_fields(
            self,
            positive=("learning_rate", "batch_size", "epochs"),
            nonnegative=("patience", "ent_weight", "l2_weight", "threads"),
        )
        if not 0.0 <= self.val_fraction < 1.0:
            raise UserError(f"BCConfig.val_fraction must be in [0, 1), got {self.val_fraction}")
        if self.loss == "mse" and self.ent_weight > 0:
            raise UserError(
                "BCConfig.ent_weight applies to the likelihood loss; set loss='nll' or ent_weight=0"
            )


IMAGE_PRESET = ("learning_rate=1e-3", "batch_size=64", "epochs=15", "patience=3")
"""BC on ~10k camera frames (``--preset lane-following``): the Duckietown lane-following
thesis's recipe with a larger step (1e-3, batch 64, 15 epochs, patience 3). It leaves the network
to ``auto`` (the Nature CNN), which drove RGB images best in the lane-following table
(``apprentice bench run lane-following``: bc-cnn); the thesis's ``small-cnn`` drove the
thresholded ones as well (``--set network=small-cnn``)."""


def check_bc(config: BCConfig, metadata: Any) -> None:
    """Errors BC would hit later on demonstrations with this ``metadata``: loss, network."""
    resolve_loss(config.loss, metadata.action_space)
    named_architecture(metadata.observation_space, config.network)


def fit_threads(config: BCConfig, observation_space: gym.Space[Any]) -> int:
    """Torch threads BC trains with: ``config.threads``, or by the network when it is 0."""
    if config.threads > 0:
        return config.threads
    name = named_architecture(observation_space, config.network)["network"]
    return auto_threads(str(name))


def resolve_loss(loss: str, action_space: gym.Space[Any]) -> str:
    """The loss ``loss`` names for ``action_space`` (``auto`` resolved); an error if it does not apply."""
    box = isinstance(action_space, spaces.Box)
    if loss == "auto":
        return "mse" if box else "nll"
    if loss == "mse" and not box:
        raise UserError(
            f"BCConfig.loss='mse' needs continuous (Box) actions, got {action_space}; use 'nll'"
        )
    return loss


def bc_loss(
    policy: TorchPolicy,
    x: torch.Tensor,
    actions: torch.Tensor,
    *,
    loss: str,
    ent_weight: float = 0.0,
    l2_weight: float = 0.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(L, data term)`` of the module docstring on an encoded batch ``x``.

    ``actions`` are in the policy head's form (:meth:`TorchPolicy.to_tensor`); ``loss`` is
    ``nll`` or ``mse``.
    """
    params = policy.params_of_input(x)
    if loss == "mse":
        mean = policy.head.mode(params)
        data = (mean - actions.reshape(mean.shape)).pow(2).mean()
        total = data
    else:
        data = -policy.head.log_prob(params, actions).mean()
        total = data - ent_weight * policy.head.entropy(params).mean() if ent_weight else data
    if l2_weight:
        total = total + l2_weight * sum(p.pow(2).sum() for p in policy.parameters())
    return total, data


@dataclass(frozen=True)
class BCReport:
    """What one :meth:`BC.fit` did."""

    epochs: int
    """Epochs run."""
    best_epoch: int
    """Epoch (from 1) whose weights were kept: the best validation loss, or the last epoch."""
    stopped_early: bool
    train_loss: float
    """Mean data loss over the training batches of the kept epoch."""
    val_loss: float | None
    """Validation data loss of the kept epoch (None without validation)."""
    n_train: int
    n_val: int
    gradient_steps: int
    train_s: float
    history: tuple[tuple[float, float | None], ...]
    """``(train_loss, val_loss)`` per epoch."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict."""
        return asdict(self)


class BC:
    """Behaviour cloning of a :class:`~apprentice.nn.torch_policy.TorchPolicy`.

    Args:
        observation_space: the env's single observation space.
        action_space: the env's single action space (Discrete, MultiDiscrete or Box).
        config: settings; :class:`BCConfig` defaults when None.
        seed: seeds the initial weights, the split, the shuffling and the policy's sampling.
        policy: continue training this policy instead of a fresh one (DAgger's warm start).
    """

    def __init__(
        self,
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any],
        config: BCConfig | None = None,
        *,
        seed: int = 0,
        policy: TorchPolicy | None = None,
    ) -> None:
        self.config = config or BCConfig()
        self.seed = seed
        self.loss = resolve_loss(self.config.loss, action_space)
        if policy is None:
            vector = isinstance(observation_space, spaces.Box) and len(observation_space.shape) != 3
            policy = TorchPolicy(
                observation_space,
                action_space,
                architecture=named_architecture(
                    observation_space,
                    self.config.network,
                    self.config.hidden_sizes,
                    self.config.activation,
                ),
                log_std_init=self.config.log_std_init,
                normalize_obs=self.config.normalize_obs and vector,
                seed=seed,
            )
        elif policy.action_space != action_space or policy.observation_space != observation_space:
            raise UserError(
                f"BC: the policy acts in {policy.observation_space} -> {policy.action_space}, "
                f"the data is {observation_space} -> {action_space}"
            )
        self.policy = policy
        self.generator = torch.Generator().manual_seed(seed)

    def fit(
        self,
        data: Dataset | Transitions,
        *,
        augment: Augment | None = None,
        log: RunLog | None = None,
        log_step: int = 0,
        progress: bool = True,
    ) -> BCReport:
        """Train the policy on ``data``'s state-action pairs; the best weights are kept.

        ``log`` receives ``bc/train_loss`` and ``bc/val_loss`` per epoch, at steps from
        ``log_step`` on.
        """
        cfg = self.config
        obs_np, act_np = _pairs(data, self.policy)
        n = len(obs_np)
        n_val = 0 if cfg.val_fraction == 0 else max(1, round(cfg.val_fraction * n))
        if n - n_val < 1:
            raise UserError(
                f"BC: {n} state-action pair(s) are too few to hold out a validation share; "
                "give more demonstrations or set val_fraction=0"
            )
        policy = self.policy
        obs = torch.from_numpy(np.array(obs_np))  # a writable copy: datasets are read-only
        actions = policy.to_tensor(np.array(act_np))
        order = torch.randperm(n, generator=self.generator)
        val_idx, train_idx = order[:n_val], order[n_val:]
        start = time.perf_counter()
        with torch_threads(fit_threads(cfg, policy.observation_space)):
            self._set_obs_stats(obs[train_idx])
            report = self._train(obs, actions, train_idx, val_idx, augment, log, log_step, progress)
        return BCReport(**{**report, "train_s": time.perf_counter() - start})

    def _set_obs_stats(self, obs: torch.Tensor) -> None:
        module = self.policy.module
        if module.obs_mean is None or module.obs_var is None:
            return
        flat = obs.reshape(len(obs), -1).double()
        module.obs_mean.copy_(flat.mean(0).float())
        module.obs_var.copy_(flat.var(0, unbiased=False).float())

    def _train(
        self,
        obs: torch.Tensor,
        actions: torch.Tensor,
        train_idx: torch.Tensor,
        val_idx: torch.Tensor,
        augment: Augment | None,
        log: RunLog | None,
        log_step: int,
        progress: bool,
    ) -> dict[str, Any]:
        cfg, policy, module = self.config, self.policy, self.policy.module
        flat = FlatParams([p for p in module.parameters() if p.requires_grad])
        optimizer = torch.optim.Adam([flat.param], lr=cfg.learning_rate, fused=True)
        n_train, bs = len(train_idx), cfg.batch_size
        bounds = list(range(0, n_train, bs))
        if len(bounds) > 1 and n_train - bounds[-1] == 1:
            bounds.pop()  # a batch of one pair: batch norm cannot train on it, and it adds noise
        history: list[tuple[float, float | None]] = []
        best: tuple[float, int, dict[str, torch.Tensor]] | None = None
        steps = 0
        stopped = False
        with (
            Progress(cfg.epochs, cfg.algo, unit="epochs", disable=not progress) as bar,
            _acting_mode_after(module),
        ):
            for epoch in range(cfg.epochs):
                module.train()
                perm = train_idx[torch.randperm(n_train, generator=self.generator)]
                total, count = torch.zeros(()), 0
                for lo in bounds:
                    idx = perm[lo : lo + bs] if lo != bounds[-1] else perm[lo:]
                    x = policy.encode(obs[idx])
                    if augment is not None:
                        x = augment(x, self.generator)
                    loss, data_term = bc_loss(
                        policy,
                        x,
                        actions[idx],
                        loss=self.loss,
                        ent_weight=cfg.ent_weight,
                        l2_weight=cfg.l2_weight,
                    )
                    flat.zero_grad()
                    loss.backward()  # type: ignore[no-untyped-call]
                    flat.gather_grad()
                    optimizer.step()
                    total += data_term.detach() * len(idx)
                    count += len(idx)
                    steps += 1
                module.eval()
                train_loss = float(total) / count
                val_loss = self._eval_loss(obs, actions, val_idx) if len(val_idx) else None
                history.append((train_loss, val_loss))
                if log is not None:
                    log.scalar("bc/train_loss", train_loss, log_step + epoch)
                    if val_loss is not None:
                        log.scalar("bc/val_loss", val_loss, log_step + epoch)
                bar.advance()
                if val_loss is not None and (best is None or val_loss < best[0]):
                    best = (val_loss, epoch, _snapshot(module))
                elif best is not None and cfg.patience and epoch - best[1] >= cfg.patience:
                    stopped = True
                    break
        kept = len(history) - 1
        if best is not None:
            kept = best[1]
            module.load_state_dict(best[2])
        if self.loss == "mse" and isinstance(policy.head, GaussianHead):
            self._fit_log_std(obs, actions, train_idx)
        return {
            "epochs": len(history),
            "best_epoch": kept + 1,
            "stopped_early": stopped,
            "train_loss": history[kept][0],
            "val_loss": history[kept][1],
            "n_train": n_train,
            "n_val": len(val_idx),
            "gradient_steps": steps,
            "history": tuple(history),
        }

    def _eval_loss(self, obs: torch.Tensor, actions: torch.Tensor, idx: torch.Tensor) -> float:
        """Data loss over ``idx``, in chunks so that image datasets fit in memory."""
        total = 0.0
        with torch.no_grad():
            for lo in range(0, len(idx), 4096):
                chunk = idx[lo : lo + 4096]
                x = self.policy.encode(obs[chunk])
                _, data = bc_loss(self.policy, x, actions[chunk], loss=self.loss)
                total += float(data) * len(chunk)
        return total / len(idx)

    def _fit_log_std(self, obs: torch.Tensor, actions: torch.Tensor, idx: torch.Tensor) -> None:
        log_std = self.policy.module.log_std
        assert log_std is not None
        sq = torch.zeros_like(log_std)
        with torch.no_grad():
            for lo in range(0, len(idx), 4096):
                chunk = idx[lo : lo + 4096]
                mean = self.policy.head.mode(self.policy.dist_params(obs[chunk]))
                sq += (mean - actions[chunk].reshape(mean.shape)).pow(2).sum(0)
            log_std.copy_(0.5 * torch.log((sq / len(idx)).clamp_min(1e-8)))


@contextlib.contextmanager
def _acting_mode_after(module: torch.nn.Module) -> Iterator[None]:
    """Leave the module in eval mode however the block ends (an interrupt mid-epoch too)."""
    try:
        yield
    finally:
        module.eval()


def warm_start(policy: Any, demos: Dataset, config: BCConfig, *, seed: int, who: str) -> None:
    """Clone ``demos`` into ``policy`` in place (an RL learner's, before it trains).

    ``who`` names the caller in the error a policy that is not a torch policy gets.
    """
    if not isinstance(policy, TorchPolicy):
        raise UserError(f"{who}: BC warm start needs a torch policy, not {type(policy).__name__}")
    copy = policy.copy()  # fit a copy: BC re-flattens the parameters it trains
    meta = demos.metadata
    BC(meta.observation_space, meta.action_space, config, seed=seed, policy=copy).fit(
        demos, progress=False
    )
    policy.module.load_state_dict(copy.module.state_dict())  # copies into the learner's views


def _snapshot(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    """A copy of the module's state (its parameters are views of a flat tensor: clone each)."""
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def _pairs(data: Dataset | Transitions, policy: TorchPolicy) -> tuple[np.ndarray, np.ndarray]:
    """Observations and actions of ``data``, checked against the policy's spaces."""
    if isinstance(data, Dataset):
        meta = data.metadata
        if meta.action_space != policy.action_space or (
            meta.observation_space.shape != policy.observation_space.shape
        ):
            raise UserError(
                f"BC: the dataset holds {meta.observation_space} -> {meta.action_space}, the "
                f"policy acts in {policy.observation_space} -> {policy.action_space}"
            )
        if data.n_steps == 0:
            raise UserError("BC: the dataset holds no steps to learn from")
        data = data.transitions()
    if not isinstance(data, Transitions):
        raise UserError(f"BC.fit: data must be a Dataset or Transitions, got {type(data).__name__}")
    if len(data) == 0:
        raise UserError("BC: no state-action pairs to learn from")
    obs_shape = policy.observation_space.shape
    if data.obs.shape[1:] != obs_shape:
        raise UserError(
            f"BC: observations of shape {data.obs.shape[1:]}, the policy expects {obs_shape}"
        )
    return data.obs, data.actions


def train(config: BCConfig, task: Task) -> Trained:
    """The run contract's ``make``: clone the task's demonstrations."""
    meta = task.demonstrations().metadata
    bc = BC(meta.observation_space, meta.action_space, config, seed=task.seed)
    report = bc.fit(task.demonstrations(), log=task.log, progress=task.progress)
    return Trained(
        policy=bc.policy, figures={"bc": report.to_dict()}, headline=f"{report.epochs} epochs"
    )


register(
    BCConfig,
    make=train,
    summary="Behaviour cloning: supervised learning of the demonstrated actions.",
    check=lambda config, env_id, demos, env_kwargs: check_bc(config, demos.metadata),
    presets={"lane-following": IMAGE_PRESET},
    example=Example(
        env="CartPole-v1", expert="scripted:cartpole", demos=2, steps=None, settings=("epochs=5",)
    ),
)
