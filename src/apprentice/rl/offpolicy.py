"""What SAC and TD3 share: a squashed actor, twin critics, replay, targets by Polyak averaging.

Each ``collect`` takes ``train_freq`` vector steps (uniformly random actions before
``learning_starts``, the algorithm's exploring actions after) and adds the transitions to the
replay buffer. Each ``update`` then takes as many gradient steps as the update-to-data ratio
owes: ``floor(utd_ratio * (env_steps - learning_starts))`` minus those already taken, so the
ratio holds whatever ``n_envs`` and ``train_freq`` are. Every gradient step draws a uniform
minibatch; with a ``reward_fn`` (given to ``collect``, as adversarial imitation does) its
rewards are recomputed by the current ``reward_fn``, so a learned reward that moves relabels
the transitions collected under its older versions.

The critics are an ensemble of two MLPs evaluated in one batched matrix product per layer
(:class:`TwinCritic`), ``Q_i(s, a)`` with ``a`` in the actor's ``[-1, 1]`` units. Truncated
episodes bootstrap from their true final observation; only ``terminated`` zeroes it.
"""

from __future__ import annotations

import itertools
import math
from abc import abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import VectorEnv
from torch import nn

from apprentice.config import check_fields
from apprentice.data.types import Transitions
from apprentice.errors import UserError
from apprentice.nn.networks import ACTIVATIONS, check_network_fields, input_dim
from apprentice.nn.squashed_policy import SquashedPolicy, check_bounded
from apprentice.nn.state import generator_tensor, load_optimizer_tensors, optimizer_tensors
from apprentice.rl.common import RewardFn, RolloutCollector, RunningMeanStd
from apprentice.rl.learner import LearnerConfig, auto_threads
from apprentice.rl.replay import (
    CriticObjectives,
    Minibatch,
    OffPolicyLearner,
    ReplayBuffer,
    ReplaySource,
    rollout_transitions,
)


@dataclass(frozen=True, kw_only=True)
class OffPolicyConfig(LearnerConfig):
    """Settings SAC and TD3 share."""

    n_envs: int = 1
    """Environment copies stepped together (when the learner makes the env from an id)."""
    learning_rate: float = 3e-4
    """Adam step size of the actor and the critics."""
    buffer_size: int = 1_000_000
    """Transitions the replay buffer holds; the oldest are overwritten first."""
    learning_starts: int = 10_000
    """Env steps of uniformly random acting before the first gradient step."""
    batch_size: int = 256
    """Transitions per minibatch (drawn uniformly, with replacement, from the buffer)."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.005
    """Polyak coefficient of each target-network update."""
    train_freq: int = 8
    """Vector steps per ``collect`` (the gradient steps they owe follow in ``update``)."""
    utd_ratio: float = 1.0
    """Update-to-data ratio: gradient steps per env step (summed over env copies)."""
    hidden_sizes: tuple[int, ...] = (256, 256)
    """Hidden layer widths of the actor and of each critic."""
    activation: str = "relu"
    """MLP activation."""
    normalize_obs: bool = False
    """Standardise observations by running statistics (saved with the policy)."""
    threads: int = 0
    """Torch threads while training; 0: every core for layers 128 wide or more, else one."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(
            self,
            positive=(
                "n_envs",
                "learning_rate",
                "buffer_size",
                "batch_size",
                "train_freq",
                "utd_ratio",
                "tau",
            ),
            unit=("gamma", "tau"),
            nonnegative=("learning_starts", "threads"),
        )
        check_network_fields(self)


CriticObjective = Callable[
    ["OffPolicyActorCritic", Minibatch, torch.Tensor], tuple[torch.Tensor, torch.Tensor]
]
"""A loss replacing the critics' TD loss: ``objective(learner, minibatch, alpha) -> (loss, q)``
with ``q`` the critics' ``Q_i(s, a)``, shape ``(2, batch)``."""


# -- networks -----------------------------------------------------------------------------------
class TwinCritic(nn.Module):
    """``n`` MLP critics ``Q_i(s, a)`` as one module: each layer is one batched matmul.

    Weights are initialised as ``nn.Linear``'s (uniform in ``±1/sqrt(fan_in)``), each member
    independently.
    """

    def __init__(
        self,
        in_dim: int,
        hidden_sizes: Sequence[int],
        activation: str,
        n: int = 2,
    ) -> None:
        super().__init__()
        self.n = n
        sizes = [in_dim, *hidden_sizes, 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in itertools.pairwise(sizes):
            bound = 1.0 / math.sqrt(fan_in)
            self.weights.append(
                nn.Parameter(torch.empty(n, fan_in, fan_out).uniform_(-bound, bound))
            )
            self.biases.append(nn.Parameter(torch.empty(n, 1, fan_out).uniform_(-bound, bound)))
        self.act = ACTIVATIONS[activation]()

    def forward(self, x: torch.Tensor, frozen: bool = False) -> torch.Tensor:
        """``Q_i`` of input rows ``x`` (``(batch, in_dim)``), shape ``(n, batch)``.

        ``frozen``: with the weights detached (gradients reach ``x`` only).
        """
        h = x.unsqueeze(0).expand(self.n, *x.shape)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if frozen:
                w, b = w.detach(), b.detach()
            if i < last:
                h = self.act(torch.baddbmm(b, h, w))
        # the one-unit output layer as a product and a row sum: a batched matmul with one
        # output column (and its backward's outer products) ran 4x slower on MKL (0.22 ms
        # against 0.05 ms at 256x256, one thread)
        q: torch.Tensor = (h * w.transpose(1, 2)).sum(-1) + b[..., 0]
        return q


# -- the loss pieces every off-policy actor-critic shares ----------------------------------------
def clipped_double_q_target(
    rewards: torch.Tensor,
    terminated: torch.Tensor,
    next_q: torch.Tensor,
    gamma: float,
    next_log_prob: torch.Tensor | None = None,
    alpha: float | torch.Tensor = 0.0,
) -> torch.Tensor:
    """``y = r + gamma (1 - terminated) (min_i Q'_i(s', a') - alpha log pi(a' | s'))``.

    Args:
        rewards: ``r``, shape ``(batch,)``.
        terminated: 1 (or True) where ``s'`` is terminal, shape ``(batch,)``.
        next_q: target critics at ``(s', a')``, shape ``(n_critics, batch)``.
        gamma: discount factor.
        next_log_prob: ``log pi(a' | s')`` for SAC's soft target; None for TD3's.
        alpha: SAC's entropy temperature.
    """
    value = next_q.min(0).values
    if next_log_prob is not None:
        value = value - alpha * next_log_prob
    return rewards + gamma * (1.0 - terminated.to(rewards.dtype)) * value


def critic_loss(q: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """``sum_i mean_b (Q_i(s_b, a_b) - y_b)^2`` over critics (rows of ``q``)."""
    return (q - targets.unsqueeze(0)).pow(2).mean(1).sum()


# -- the learner ---------------------------------------------------------------------------------
class OffPolicyActorCritic(OffPolicyLearner):
    """Squashed actor + twin critics trained from replay; subclasses write ``_gradient_step``."""

    config: OffPolicyConfig
    _policy: SquashedPolicy | None
    stochastic_actor: ClassVar[bool] = True
    target_critic: ClassVar[bool] = True
    """Whether the learner keeps Polyak-averaged target critics (CrossQ does not)."""

    def _build(self, observation_space: gym.Space[Any], action_space: gym.Space[Any]) -> None:
        cfg = self.config
        box = check_bounded(action_space, self.algo.upper())
        policy = SquashedPolicy(
            observation_space,
            box,
            stochastic=self.stochastic_actor,
            hidden_sizes=cfg.hidden_sizes,
            activation=cfg.activation,
            normalize_obs=cfg.normalize_obs,
            seed=self.seed,
        )
        policy.seed(self.seed + 1)  # action sampling independent of self.rng's draws
        self._policy = policy
        critic_in = input_dim(observation_space) + policy.dim
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed + 3)
            self.critic = self.make_critic(critic_in)
        self.critic_target: TwinCritic | None = None
        """Polyak-averaged copies of the critics (None for a learner without targets)."""
        if self.target_critic:
            self.critic_target = self.make_critic(critic_in).requires_grad_(False)
            self.critic_target.load_state_dict(self.critic.state_dict())
        self.generator = torch.Generator().manual_seed(self.seed + 2)
        """Draws replay minibatches and the noise of the update."""
        self.buffer = ReplayBuffer(cfg.buffer_size, observation_space, box)
        self.replay: ReplaySource = self.buffer
        """Where minibatches come from (an imitation algorithm may mix demonstrations in)."""
        self.objective: CriticObjective | None = None
        """Replaces the critics' TD loss when set (:meth:`fit_critic_with`; SAC only)."""
        self.obs_rms = RunningMeanStd(policy.module.obs_mean.shape) if cfg.normalize_obs else None  # type: ignore[union-attr]
        self.gradient_steps = 0
        """Gradient steps taken so far."""
        self.reward_fn: RewardFn | None = None
        """The ``reward_fn`` of the last ``collect``; relabels every replayed minibatch."""
        self._build_extra()
        self.optimizer = torch.optim.Adam(
            [*policy.module.parameters(), *self.critic.parameters(), *self.extra_parameters()],
            lr=cfg.learning_rate,
            betas=self.adam_betas(),
            fused=True,
        )
        """One Adam over every trained parameter: each gradient step is one backward pass of the
        summed losses and one optimizer step (see :meth:`step`)."""

    def fit_critic_with(self, objective: CriticObjectives) -> None:
        """Refused: only a learner with a soft value (SAC) fits its critic to another loss."""
        raise UserError(
            f"{self.algo.upper()} has no soft value for a replaced critic objective (IQ-Learn); "
            "use SAC"
        )

    def soft_q(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, temperature: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Refused, as :meth:`fit_critic_with`."""
        self.fit_critic_with(None)  # type: ignore[arg-type]
        raise AssertionError  # unreachable: fit_critic_with raised

    def make_critic(self, in_dim: int) -> TwinCritic:
        """The twin critics over ``in_dim`` inputs (observation and unit action)."""
        return TwinCritic(in_dim, self.config.hidden_sizes, self.config.activation)

    def adam_betas(self) -> tuple[float, float]:
        """Adam's ``(beta1, beta2)``."""
        return (0.9, 0.999)

    def _build_extra(self) -> None:
        """Create the algorithm's own networks (after the shared ones, before the optimizer)."""

    def extra_parameters(self) -> list[nn.Parameter]:
        """The algorithm's own trained parameters besides the actor's and the critics'."""
        return []

    @property
    def actor(self) -> SquashedPolicy:
        """The policy, typed."""
        if self._policy is None:
            raise UserError(
                f"{self.algo.upper()} has no policy yet; call learn() or setup(env) first"
            )
        return self._policy

    def threads(self) -> int:
        """Torch threads: ``config.threads``, or (when 0) every core for layers 128 wide or more.

        A SAC gradient step with (256, 256) networks and 256-row minibatches took 10.9 ms on one
        thread and 6.8 ms on two on this project's 2-core machine (``benchmarks/gradient_steps.py``);
        narrower networks stay on one.
        """
        if self.config.threads > 0:
            return self.config.threads
        return auto_threads("cnn" if max(self.config.hidden_sizes) >= 128 else "mlp")

    def _start(self, env: VectorEnv) -> None:
        self.collector = RolloutCollector(env, seed=int(self.rng.integers(2**31)))

    @abstractmethod
    def explore(self, x: torch.Tensor) -> torch.Tensor:
        """Exploring actions in ``[-1, 1]`` for encoded observations (after ``learning_starts``)."""

    def collect(self, reward_fn: RewardFn | None = None) -> Transitions:
        """``train_freq`` vector steps, added to the replay buffer and returned."""
        if self.env is None:
            raise UserError(f"{self.algo.upper()}.collect: call setup(env) first")
        actor, n = self.actor, self.collector.n_envs
        self.reward_fn = reward_fn

        def act(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            if self.env_steps < self.config.learning_starts:
                a = torch.rand((n, actor.dim), generator=actor.generator) * 2.0 - 1.0
            else:
                a = self.explore(actor.encode(obs))
            self.env_steps += n
            env_a = actor.to_actions(a)
            return env_a, env_a

        rollout = self.collector.collect(act, self.config.train_freq)
        self.episode_stats = self.collector.stats.pop()
        batch = rollout_transitions(rollout, reward_fn)
        self.buffer.add(batch)
        if self.obs_rms is not None and len(batch):
            self.obs_rms.update(batch.obs.reshape(len(batch), -1).astype(np.float64))
            module = actor.module
            module.obs_mean.copy_(torch.from_numpy(self.obs_rms.mean))  # type: ignore[union-attr]
            module.obs_var.copy_(torch.from_numpy(self.obs_rms.var))  # type: ignore[union-attr]
        return batch

    def due_gradient_steps(self) -> int:
        """Gradient steps the update-to-data ratio owes now."""
        cfg = self.config
        if self.env_steps < cfg.learning_starts or self.buffer.size == 0:
            return 0
        owed = math.floor(cfg.utd_ratio * (self.env_steps - cfg.learning_starts) + 1e-9)
        return max(0, owed - self.gradient_steps)

    def update(self, batch: Transitions) -> dict[str, float]:
        """The gradient steps owed (see the module docstring), on minibatches from the buffer."""
        cfg, actor = self.config, self.actor
        out: dict[str, float] = {"buffer_size": float(self.buffer.size)}
        due = self.due_gradient_steps()
        if due == 0:
            return out
        sums: dict[str, float] = {}
        for _ in range(due):
            mb = self.replay.sample(cfg.batch_size, self.generator, self.reward_fn)
            expert = mb.get("expert")
            metrics = self._gradient_step(
                Minibatch(
                    x=actor.encode(mb["obs"]),
                    actions=actor.to_unit(mb["actions"]),
                    rewards=torch.from_numpy(mb["rewards"]),
                    terminated=torch.from_numpy(mb["terminated"]),
                    next_x=actor.encode(mb["next_obs"]),
                    expert=None if expert is None else torch.from_numpy(expert),
                )
            )
            self.gradient_steps += 1
            for k, v in metrics.items():
                sums[k] = sums.get(k, 0.0) + v
        out.update({k: v / due for k, v in sums.items()})
        out["gradient_steps"] = float(due)
        return out

    @abstractmethod
    def _gradient_step(self, mb: Minibatch) -> dict[str, float]:
        """One gradient step on an encoded minibatch; its metrics."""

    def q_values(
        self, x: torch.Tensor, actions: torch.Tensor, *, target: bool = False, frozen: bool = False
    ) -> torch.Tensor:
        """``Q_i(s, a)`` for encoded ``x`` and unit actions, shape ``(2, batch)``.

        ``frozen``: the critics' weights are held fixed, so the value's gradient reaches the
        actions (the actor's loss) and not the critics.
        """
        critic = self.critic_target if target else self.critic
        if critic is None:
            raise UserError(f"{self.algo.upper()} keeps no target critics")
        out: torch.Tensor = critic(torch.cat([x, actions], -1), frozen=frozen)
        return out

    def step(self, loss: torch.Tensor) -> None:
        """One backward pass of ``loss`` (the step's summed losses) and one Adam step.

        The actor's, the critics' and (SAC) the temperature's losses of a gradient step are
        computed from the same parameters and applied together, as in the SAC authors' code;
        the actor's loss reads the critics through :meth:`q_values` with ``frozen``, so each
        loss moves only its own parameters.
        """
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        self.optimizer.step()

    # -- checkpoint state ----------------------------------------------------------------------
    def extra_modules(self) -> dict[str, nn.Module]:
        """The algorithm's own networks to checkpoint (name -> module)."""
        return {}

    def _modules(self) -> dict[str, nn.Module]:
        targets = {} if self.critic_target is None else {"critic_target": self.critic_target}
        return {"critic": self.critic, **targets, **self.extra_modules()}

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"optimizer": self.optimizer}

    def state_tensors(self) -> dict[str, torch.Tensor]:
        """Critics, targets, optimizers, generators and the replay buffer's stored rows."""
        out: dict[str, torch.Tensor] = {}
        for name, module in self._modules().items():
            out.update({f"{name}.{k}": v for k, v in module.state_dict().items()})
        for name, opt in self._optimizers().items():
            out.update(optimizer_tensors(opt, name))
        out["generator.update"] = generator_tensor(self.generator)
        out["generator.policy"] = generator_tensor(self.actor.generator)
        out.update(self.buffer.tensors("buffer"))
        return out

    def load_state_tensors(self, tensors: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`state_tensors`."""
        for name, module in self._modules().items():
            prefix = name + "."
            module.load_state_dict(
                {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
            )
        for name, opt in self._optimizers().items():
            load_optimizer_tensors(opt, tensors, name)
        self.generator.set_state(tensors["generator.update"])
        self.actor.generator.set_state(tensors["generator.policy"])
        self.buffer.load(tensors, "buffer")

    def state_json(self) -> dict[str, Any]:
        """Buffer position, counters and observation statistics."""
        out: dict[str, Any] = {
            "buffer_pos": self.buffer.pos,
            "buffer_size": self.buffer.size,
            "gradient_steps": self.gradient_steps,
        }
        if self.obs_rms is not None:
            out["obs_rms"] = self.obs_rms.state()
        return out

    def load_state_json(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_json` (after :meth:`load_state_tensors`)."""
        pos, size = int(state["buffer_pos"]), int(state["buffer_size"])
        if size != self.buffer.size or not 0 <= pos < self.buffer.capacity:
            raise ValueError(
                f"replay buffer of {self.buffer.size} rows, but position {pos} and size {size}"
            )
        self.buffer.pos = pos
        self.gradient_steps = int(state["gradient_steps"])
        if self.obs_rms is not None and "obs_rms" in state:
            self.obs_rms.load(state["obs_rms"])
