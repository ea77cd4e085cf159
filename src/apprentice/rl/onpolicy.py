"""What PPO, A2C, TRPO and ACKTR share: a policy and a value network, rollouts, GAE.

Each algorithm subclasses :class:`OnPolicyLearner` and writes only its optimizers
(``_make_optimizers``) and its ``update``; this module holds no loss.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import VectorEnv
from torch import nn

from apprentice.config import check_fields
from apprentice.errors import UserError
from apprentice.nn.networks import build_network, check_network_fields
from apprentice.nn.state import generator_tensor, load_optimizer_tensors, optimizer_tensors
from apprentice.nn.torch_policy import TorchPolicy
from apprentice.rl.common import (
    FlatParams,
    RewardFn,
    RewardScaler,
    Rollout,
    RolloutCollector,
    RunningMeanStd,
    apply_reward_fn,
    gae,
    policy_sampler,
    schedule,
)
from apprentice.rl.learner import Learner, LearnerConfig


@dataclass(frozen=True, kw_only=True)
class OnPolicyConfig(LearnerConfig):
    """Settings every on-policy learner has."""

    n_envs: int = 8
    """Environment copies stepped together (when the learner makes the env from an id)."""
    n_steps: int = 32
    """Steps per env copy in each rollout; a rollout is ``n_envs * n_steps`` transitions."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE's lambda: 1 gives Monte Carlo advantages, 0 one-step TD errors."""
    learning_rate: float = 3e-4
    """Optimizer step size (the critic's, for TRPO)."""
    lr_schedule: str = "constant"
    """``"constant"``, or ``"linear"`` decay to 0 over each ``learn`` call."""
    ent_coef: float = 0.0
    """Weight of the entropy bonus."""
    vf_coef: float = 0.5
    """Weight of the value loss."""
    max_grad_norm: float = 0.5
    """Gradients are clipped to this global norm (0 disables)."""
    normalize_advantage: bool = True
    """Standardise advantages (per minibatch for PPO, per rollout otherwise)."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden layer widths of the policy and value MLPs (vector observations)."""
    activation: str = "tanh"
    """MLP activation."""
    log_std_init: float = 0.0
    """Initial log standard deviation of a Gaussian (Box) policy."""
    normalize_obs: bool = False
    """Standardise vector observations by running statistics (saved with the policy)."""
    normalize_reward: bool = False
    """Divide rewards by the running std of the discounted return."""
    threads: int = 0
    """Torch threads while training; 0: one for MLPs (faster for small networks), every core
    for CNNs."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(
            self,
            positive=("n_envs", "n_steps", "learning_rate"),
            unit=("gamma", "gae_lambda"),
            nonnegative=("ent_coef", "vf_coef", "max_grad_norm", "threads"),
        )
        if self.lr_schedule not in ("constant", "linear"):
            raise UserError(f"lr_schedule: {self.lr_schedule!r} is not 'constant' or 'linear'")
        check_network_fields(self)


class OnPolicyLearner(Learner):
    """Policy + value network trained from fresh rollouts; subclasses write ``update``."""

    config: OnPolicyConfig
    _policy: TorchPolicy | None

    def _build(self, observation_space: gym.Space[Any], action_space: gym.Space[Any]) -> None:
        cfg = self.config
        policy = TorchPolicy(
            observation_space,
            action_space,
            hidden_sizes=cfg.hidden_sizes,
            activation=cfg.activation,
            log_std_init=cfg.log_std_init,
            normalize_obs=cfg.normalize_obs,
            seed=self.seed,
        )
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed + 1)
            self.value_net = build_network(observation_space, 1, policy.architecture)
        self._policy = policy
        self.obs_rms = RunningMeanStd(policy.module.obs_mean.shape) if cfg.normalize_obs else None  # type: ignore[union-attr]
        self.generator = torch.Generator().manual_seed(self.seed + 2)
        """Draws minibatch orders (and any other randomness of the update)."""
        self._pending_obs: torch.Tensor | None = None
        self.reward_scaler: RewardScaler | None = None
        self._make_optimizers()

    def fix_obs_normalization(self, mean: np.ndarray, var: np.ndarray) -> None:
        """Standardise observations by these fixed statistics (e.g. demonstrations') from now on.

        Needs ``normalize_obs``; the running statistics stop updating (and are not saved).
        """
        if self.obs_rms is None:
            raise UserError(
                f"{type(self).__name__}: fix_obs_normalization needs normalize_obs=True"
            )
        module = self.policy_module
        module.obs_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))  # type: ignore[operator]
        module.obs_var.copy_(torch.as_tensor(var, dtype=torch.float32))  # type: ignore[operator]
        self.obs_rms = None
        self._pending_obs = None

    def _make_optimizers(self) -> None:
        """Create ``self.optimizers`` (name -> optimizer) over policy and value parameters.

        The default is Adam over :attr:`flat`, all parameters as one flat tensor (see
        :class:`~apprentice.rl.common.FlatParams`); use :meth:`step` with it.
        """
        self.flat = FlatParams([*self.policy_module.parameters(), *self.value_net.parameters()])
        self.optimizers: dict[str, torch.optim.Optimizer] = {
            "optimizer": torch.optim.Adam(
                [self.flat.param], lr=self.config.learning_rate, eps=1e-5, fused=True
            )
        }

    def step(self, loss: torch.Tensor, optimizer: torch.optim.Optimizer) -> torch.Tensor:
        """Backpropagate, clip the global gradient norm, step; return the norm before clipping.

        ``optimizer`` must be over :attr:`flat` (as the default optimizers are).
        """
        self.flat.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        grad = self.flat.gather_grad()
        norm: torch.Tensor = torch.linalg.vector_norm(grad)
        if self.config.max_grad_norm > 0:
            grad.mul_(torch.clamp(self.config.max_grad_norm / (norm + 1e-6), max=1.0))
        optimizer.step()
        return norm

    @property
    def policy_module(self) -> nn.Module:
        """The policy's trainable module."""
        assert self._policy is not None
        return self._policy.module

    @property
    def torch_policy(self) -> TorchPolicy:
        """The policy, typed."""
        assert self._policy is not None
        return self._policy

    def _start(self, env: VectorEnv) -> None:
        self.collector = RolloutCollector(env, seed=int(self.rng.integers(2**31)), stagger=True)
        if self.config.normalize_reward:
            if self.reward_scaler is None:
                self.reward_scaler = RewardScaler(env.num_envs, self.config.gamma)
            self.reward_scaler.ret = np.zeros(env.num_envs)

    def values(self, obs: torch.Tensor | np.ndarray) -> torch.Tensor:
        """``V(s)`` for a batch of observations, shape ``(batch,)``."""
        out: torch.Tensor = self.value_net(self.torch_policy.encode(obs))
        return out[:, 0]

    def set_lr(self) -> float:
        """Set every optimizer's step size from the schedule; return it."""
        lr = schedule(self.config.learning_rate, self.config.lr_schedule, self.progress)
        for opt in self.optimizers.values():
            for group in opt.param_groups:
                group["lr"] = lr
        return lr

    def collect(self, reward_fn: RewardFn | None = None) -> Rollout:
        """One rollout with log-probabilities, values, advantages and returns filled in."""
        if self.env is None:
            raise UserError(f"{type(self).__name__}.collect: call setup(env) first")
        self._fold_obs_stats()
        cfg, policy = self.config, self.torch_policy
        rollout = self.collector.collect(policy_sampler(policy), cfg.n_steps)
        self.env_steps += rollout.rewards.size
        self.episode_stats = self.collector.stats.pop()
        if reward_fn is not None:
            apply_reward_fn(rollout, reward_fn)
        if self.reward_scaler is not None:
            self.reward_scaler(rollout)
        steps, n = rollout.rewards.shape
        with torch.no_grad():
            flat_obs = rollout.obs.reshape(-1, *rollout.obs.shape[2:])
            params = policy.dist_params(flat_obs[: steps * n])
            actions = rollout.actions.reshape(steps * n, *rollout.actions.shape[2:])
            rollout.log_probs = policy.head.log_prob(params, actions).reshape(steps, n)
            values = self.values(flat_obs).reshape(steps + 1, n)
            next_values = values[1:].clone()
            if rollout.final_obs:
                keys = list(rollout.final_obs)
                finals = np.stack([rollout.final_obs[k] for k in keys])
                fixed = self.values(finals)
                for (t, i), v in zip(keys, fixed, strict=True):
                    next_values[t, i] = v
        dones = rollout.terminated | rollout.truncated
        adv = gae(
            rollout.rewards,
            values[:-1].numpy(),
            next_values.numpy(),
            rollout.terminated.astype(np.float32),
            dones.astype(np.float32),
            cfg.gamma,
            cfg.gae_lambda,
        )
        rollout.values = values[:-1]
        rollout.advantages = torch.from_numpy(adv)
        rollout.returns = rollout.advantages + rollout.values
        if self.obs_rms is not None:
            self._pending_obs = rollout.flat("obs")
        return rollout

    def _fold_obs_stats(self) -> None:
        """Fold the last rollout's observations into the normaliser (after its update used them)."""
        if self.obs_rms is None or self._pending_obs is None:
            return
        self.obs_rms.update(self._pending_obs.reshape(len(self._pending_obs), -1).double().numpy())
        module = self.policy_module
        module.obs_mean.copy_(torch.from_numpy(self.obs_rms.mean))  # type: ignore[operator]
        module.obs_var.copy_(torch.from_numpy(self.obs_rms.var))  # type: ignore[operator]
        self._pending_obs = None

    # -- checkpoint state ------------------------------------------------------------------
    def state_tensors(self) -> dict[str, torch.Tensor]:
        """Value network, optimizers, generators (and the policy's sampling generator)."""
        out = {f"value.{k}": v for k, v in self.value_net.state_dict().items()}
        for name, opt in self.optimizers.items():
            out.update(optimizer_tensors(opt, name))
        if self._pending_obs is not None:
            out["pending_obs"] = self._pending_obs
        out["generator.update"] = generator_tensor(self.generator)
        out["generator.policy"] = generator_tensor(self.torch_policy.generator)
        return out

    def load_state_tensors(self, tensors: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`state_tensors`."""
        self.value_net.load_state_dict(
            {k[len("value.") :]: v for k, v in tensors.items() if k.startswith("value.")}
        )
        for name, opt in self.optimizers.items():
            load_optimizer_tensors(opt, tensors, name)
        self._pending_obs = tensors.get("pending_obs")
        self.generator.set_state(tensors["generator.update"])
        self.torch_policy.generator.set_state(tensors["generator.policy"])

    def state_json(self) -> dict[str, Any]:
        """Normalisation statistics (as they are: a pending rollout is saved, not folded in)."""
        out: dict[str, Any] = {}
        if self.obs_rms is not None:
            out["obs_rms"] = self.obs_rms.state()
        if self.reward_scaler is not None:
            out["reward_rms"] = self.reward_scaler.rms.state()
        return out

    def load_state_json(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_json`."""
        if self.obs_rms is not None and "obs_rms" in state:
            self.obs_rms.load(state["obs_rms"])
        if self.config.normalize_reward and "reward_rms" in state:
            self.reward_scaler = RewardScaler(1, self.config.gamma)
            self.reward_scaler.rms.load(state["reward_rms"])
