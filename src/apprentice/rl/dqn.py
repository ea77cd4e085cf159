"""Deep Q-learning (Mnih et al. 2015), optionally double (van Hasselt et al. 2016), off-policy.

The learner keeps a replay buffer of transitions ``(s, a, r, s', terminated)`` and fits the
Q-network to one-step TD targets computed with a slowly moving copy of itself, the target
network ``Q'``:

``y = r + gamma (1 - terminated) Q'(s', a*)``, with ``a* = argmax_a Q'(s', a)`` (DQN) or
``a* = argmax_a Q(s', a)`` (double DQN, which chooses with the online net and evaluates with the
target net to curb the max operator's overestimation),

minimising ``mean(huber(Q(s, a) - y))`` (or the squared error) over uniform minibatches. A
truncated episode is bootstrapped from its true final observation: only ``terminated`` zeroes the
bootstrap. The target net follows the online net by Polyak averaging,
``theta' <- tau theta + (1 - tau) theta'`` (``tau = 1`` is a hard copy), once every
``target_update_interval`` env steps.

Each ``collect`` takes ``train_freq`` vector steps with epsilon-greedy actions (uniformly random
ones before ``learning_starts``; then epsilon decays linearly from ``exploration_initial_eps`` to
``exploration_final_eps`` over the first ``exploration_fraction`` of the ``learn`` call) and adds
the transitions to the buffer, with the rewards of ``reward_fn`` when one is given; every
minibatch is relabelled by that ``reward_fn`` when drawn (see :mod:`apprentice.rl.replay`), so
a reward that changes, as a learned one does, reaches the older transitions too. Each
``update`` first applies the target updates due for the env steps just collected, then takes
``gradient_steps`` minibatch steps, as Stable-Baselines3 does (its target updates run during
collection, when the online net does not move).

A step that reaches a terminal state exactly at a time limit (Gymnasium then reports both
flags) is stored as terminated only.

Vector envs in the ``NEXT_STEP`` autoreset mode (Gymnasium's default) and ``SAME_STEP`` are
supported; see :mod:`apprentice.rl.common`.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import VectorEnv
from torch import nn

from apprentice.config import check_fields
from apprentice.data.types import Transitions
from apprentice.errors import UserError
from apprentice.nn.networks import check_network_fields
from apprentice.nn.q_policy import QPolicy
from apprentice.nn.state import generator_tensor, load_optimizer_tensors, optimizer_tensors
from apprentice.registry import Example, register
from apprentice.rl.common import RewardFn, RolloutCollector
from apprentice.rl.learner import LearnerConfig
from apprentice.rl.replay import (
    CriticObjectives,
    OffPolicyLearner,
    ReplayBuffer,
    ReplaySource,
    polyak,
    rollout_transitions,
)

DQNObjective = Callable[["DQN", dict[str, np.ndarray]], tuple[torch.Tensor, torch.Tensor]]
"""A loss replacing DQN's TD loss: ``objective(learner, minibatch) -> (loss, Q(s, a))``."""


@dataclass(frozen=True, kw_only=True)
class DQNConfig(LearnerConfig):
    """DQN settings; the defaults are the rl-zoo's CartPole-v1 ones on 4 env copies.

    DQN on CartPole is seed-sensitive with them (as in stable-baselines3): after 60k steps,
    seeds 0/1/2 scored 227/102/492 (the earlier run of what is now ``apprentice bench run
    rl-vs-sb3``); the test uses a seed that learns.
    """

    algo: ClassVar[str] = "dqn"
    n_envs: int = 4
    """Environment copies stepped together (when the learner makes the env from an id)."""
    learning_rate: float = 2.3e-3
    """Adam step size."""
    buffer_size: int = 100_000
    """Transitions the replay buffer holds; the oldest are overwritten first."""
    learning_starts: int = 1000
    """Env steps of uniformly random acting before the first gradient step."""
    batch_size: int = 64
    """Transitions per minibatch (drawn uniformly, with replacement, from the buffer)."""
    gamma: float = 0.99
    """Discount factor."""
    train_freq: int = 64
    """Vector steps per ``collect``, i.e. between updates (``train_freq * n_envs`` env steps)."""
    gradient_steps: int = 128
    """Minibatch steps per ``update``."""
    target_update_interval: int = 10
    """Env steps between target-network updates (summed over env copies)."""
    tau: float = 1.0
    """Polyak coefficient of each target update; 1.0 copies the online network."""
    exploration_fraction: float = 0.16
    """Fraction of each ``learn`` call over which epsilon decays linearly."""
    exploration_initial_eps: float = 1.0
    """Epsilon at the start of the decay."""
    exploration_final_eps: float = 0.04
    """Epsilon once the decay is over."""
    double_dqn: bool = False
    """Choose the bootstrap action with the online network and value it with the target network."""
    huber: bool = True
    """Huber (smooth L1, delta 1) TD loss; False uses the squared error."""
    max_grad_norm: float = 10.0
    """Gradients are clipped to this global norm (0 disables)."""
    hidden_sizes: tuple[int, ...] = (256, 256)
    """Hidden layer widths of the Q-network MLP (vector observations)."""
    activation: str = "relu"
    """MLP activation."""
    threads: int = 0
    """Torch threads while training; 0: one for MLPs (faster for small networks), every core
    for CNNs."""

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
                "gradient_steps",
                "target_update_interval",
            ),
            unit=(
                "gamma",
                "tau",
                "exploration_fraction",
                "exploration_initial_eps",
                "exploration_final_eps",
            ),
            nonnegative=("learning_starts", "max_grad_norm", "threads"),
        )
        if self.tau == 0:
            raise UserError("DQNConfig.tau must be in (0, 1]; 0 would never update the target")
        check_network_fields(self)


# -- the loss ---------------------------------------------------------------------------------
def td_targets(
    rewards: torch.Tensor,
    terminated: torch.Tensor,
    next_q_target: torch.Tensor,
    next_q_online: torch.Tensor | None,
    gamma: float,
    double: bool,
) -> torch.Tensor:
    """One-step TD targets ``y = r + gamma (1 - terminated) Q'(s', a*)``, shape ``(batch,)``.

    Args:
        rewards: ``r``, shape ``(batch,)``.
        terminated: 1 (or True) where ``s'`` is terminal, shape ``(batch,)``.
        next_q_target: ``Q'(s', .)`` from the target network, shape ``(batch, n_actions)``.
        next_q_online: ``Q(s', .)`` from the online network, shape ``(batch, n_actions)``;
            needed only when ``double``.
        gamma: discount factor.
        double: ``a* = argmax_a Q(s', a)`` (double DQN) instead of ``argmax_a Q'(s', a)``.
    """
    if double:
        if next_q_online is None:
            raise ValueError("double DQN targets need next_q_online")
        best = next_q_online.argmax(-1, keepdim=True)
        next_value = next_q_target.gather(-1, best)[:, 0]
    else:
        next_value = next_q_target.max(-1).values
    return rewards + gamma * (1.0 - terminated.to(rewards.dtype)) * next_value


def td_loss(q_taken: torch.Tensor, targets: torch.Tensor, huber: bool) -> torch.Tensor:
    """``mean(huber(Q(s, a) - y))`` with delta 1, or ``mean((Q(s, a) - y)^2)``.

    ``huber(d) = d^2 / 2`` for ``|d| <= 1`` and ``|d| - 1/2`` beyond.
    """
    if huber:
        return nn.functional.smooth_l1_loss(q_taken, targets)
    return nn.functional.mse_loss(q_taken, targets)


def linear_epsilon(config: DQNConfig, progress: float) -> float:
    """Epsilon at ``progress`` (fraction of the learn call): a line, then flat at the final value."""
    frac = config.exploration_fraction
    done = 1.0 if frac == 0 else min(1.0, progress / frac)
    start, end = config.exploration_initial_eps, config.exploration_final_eps
    return end if done >= 1.0 else start + (end - start) * done


# -- the learner --------------------------------------------------------------------------------
class DQN(OffPolicyLearner):
    """DQN and double DQN for ``Discrete`` actions; MLP or CNN Q-networks."""

    config_class = DQNConfig
    config: DQNConfig
    _policy: QPolicy | None

    def _build(self, observation_space: gym.Space[Any], action_space: gym.Space[Any]) -> None:
        cfg = self.config
        if not isinstance(action_space, spaces.Discrete):
            raise UserError(
                f"DQN needs a Discrete action space, got {action_space}; use PPO for "
                f"{type(action_space).__name__} actions"
            )
        policy = QPolicy(
            observation_space,
            action_space,
            hidden_sizes=cfg.hidden_sizes,
            activation=cfg.activation,
            seed=self.seed,
        )
        policy.seed(self.seed + 1)  # exploration independent of self.rng (also seeded by seed)
        self._policy = policy
        self.target_net = copy.deepcopy(policy.module).requires_grad_(False)
        self.optimizer = torch.optim.Adam(
            policy.module.parameters(), lr=cfg.learning_rate, fused=True
        )
        self.generator = torch.Generator().manual_seed(self.seed + 2)
        """Draws replay minibatches."""
        self.buffer = ReplayBuffer(cfg.buffer_size, observation_space)
        self.replay: ReplaySource = self.buffer
        """Where minibatches come from (an imitation algorithm may mix demonstrations in)."""
        self.objective: DQNObjective | None = None
        """Replaces the TD loss when set (:meth:`fit_critic_with`)."""
        self.target_steps = 0
        """``env_steps`` up to which target updates have been applied."""
        self.gradient_steps = 0
        """Gradient steps taken so far."""
        self.reward_fn: RewardFn | None = None
        """The ``reward_fn`` of the last ``collect``; relabels every replayed minibatch."""

    @property
    def q_policy(self) -> QPolicy:
        """The policy, typed."""
        if self._policy is None:
            raise UserError("DQN has no policy yet; call learn() or setup(env) first")
        return self._policy

    def _start(self, env: VectorEnv) -> None:
        self.collector = RolloutCollector(env, seed=int(self.rng.integers(2**31)))

    @property
    def epsilon(self) -> float:
        """Exploration rate now: 1 before ``learning_starts``, then the linear schedule."""
        if self.env_steps < self.config.learning_starts:
            return 1.0
        return linear_epsilon(self.config, self.progress)

    def collect(self, reward_fn: RewardFn | None = None) -> Transitions:
        """``train_freq`` epsilon-greedy vector steps, added to the replay buffer and returned."""
        if self.env is None:
            raise UserError("DQN.collect: call setup(env) first")
        policy, n = self.q_policy, self.collector.n_envs
        self.reward_fn = reward_fn

        def act(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            a = policy.epsilon_greedy(obs, self.epsilon)  # the schedule moves step by step
            self.env_steps += n
            return a, a

        rollout = self.collector.collect(act, self.config.train_freq)
        self.episode_stats = self.collector.stats.pop()
        batch = rollout_transitions(rollout, reward_fn)
        self.buffer.add(batch)
        return batch

    def update(self, batch: Transitions) -> dict[str, float]:
        """Due target updates, then ``gradient_steps`` TD steps once ``learning_starts`` is reached.

        ``batch`` is already in the replay buffer (``collect`` put it there); minibatches are
        drawn from the whole buffer.
        """
        cfg, policy = self.config, self.q_policy
        due = self.env_steps // cfg.target_update_interval - (
            self.target_steps // cfg.target_update_interval
        )
        if due > 0:  # ``due`` Polyak steps towards a fixed online net, in closed form
            polyak(self.target_net, policy.module, 1.0 - (1.0 - cfg.tau) ** due)
        self.target_steps = self.env_steps
        out = {"epsilon": self.epsilon, "buffer_size": float(self.buffer.size)}
        if self.env_steps <= cfg.learning_starts or self.buffer.size == 0:
            return out
        params = list(policy.module.parameters())
        losses, qs = [], []
        for _ in range(cfg.gradient_steps):
            mb = self.replay.sample(cfg.batch_size, self.generator, self.reward_fn)
            objective = self.objective or DQN.td_objective
            loss, q_taken = objective(self, mb)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()  # type: ignore[no-untyped-call]
            if cfg.max_grad_norm > 0:
                nn.utils.clip_grad_norm_(params, cfg.max_grad_norm, foreach=True)
            self.optimizer.step()
            losses.append(loss.item())
            qs.append(float(q_taken.detach().mean()))
        self.gradient_steps += cfg.gradient_steps
        out.update(
            loss=float(np.mean(losses)), q_mean=float(np.mean(qs)), gradient_steps=len(losses)
        )
        return out

    def fit_critic_with(self, objective: CriticObjectives) -> None:
        """Fit the Q-network to ``objective.q_learning_loss`` in place of the TD loss."""
        self.objective = objective.q_learning_loss

    def soft_q(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, temperature: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``Q(s, a)`` and ``T logsumexp(Q(s', .) / T)``."""
        policy = self.q_policy
        with torch.no_grad():
            a = torch.from_numpy(np.asarray(actions) - policy.start).long()
            q = policy.q_values(obs).gather(1, a[:, None])[:, 0]
            next_q = policy.q_values(next_obs)
            return q, temperature * torch.logsumexp(next_q / temperature, -1)

    def td_objective(self, mb: dict[str, np.ndarray]) -> tuple[torch.Tensor, torch.Tensor]:
        """The TD loss of a minibatch (see the module docstring) and ``Q(s, a)``."""
        cfg, policy = self.config, self.q_policy
        with torch.no_grad():
            next_q_target = self.target_net(policy.encode(mb["next_obs"]))
            next_q_online = policy.q_values(mb["next_obs"]) if cfg.double_dqn else None
            targets = td_targets(
                torch.from_numpy(mb["rewards"]),
                torch.from_numpy(mb["terminated"]),
                next_q_target,
                next_q_online,
                cfg.gamma,
                cfg.double_dqn,
            )
        q_taken = self.q_taken(mb)
        return td_loss(q_taken, targets, cfg.huber), q_taken

    def q_taken(self, mb: dict[str, np.ndarray]) -> torch.Tensor:
        """``Q(s, a)`` of a minibatch's rows."""
        policy = self.q_policy
        actions = torch.from_numpy(mb["actions"] - policy.start)
        return policy.q_values(mb["obs"]).gather(1, actions[:, None])[:, 0]

    # -- checkpoint state ----------------------------------------------------------------------
    def state_tensors(self) -> dict[str, torch.Tensor]:
        """Target network, Adam state, generators and the replay buffer's stored rows."""
        out = {f"target.{k}": v for k, v in self.target_net.state_dict().items()}
        out.update(optimizer_tensors(self.optimizer, "optimizer"))
        out["generator.update"] = generator_tensor(self.generator)
        out.update(self.buffer.tensors("buffer"))
        return out

    def load_state_tensors(self, tensors: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`state_tensors`."""
        self.target_net.load_state_dict(
            {k[len("target.") :]: v for k, v in tensors.items() if k.startswith("target.")}
        )
        load_optimizer_tensors(self.optimizer, tensors, "optimizer")
        self.generator.set_state(tensors["generator.update"])
        self.buffer.load(tensors, "buffer")

    def state_json(self) -> dict[str, Any]:
        """Buffer position and size, counters and the exploration generator's state."""
        return {
            "buffer_pos": self.buffer.pos,
            "buffer_size": self.buffer.size,
            "target_steps": self.target_steps,
            "gradient_steps": self.gradient_steps,
            "exploration_rng": self.q_policy.rng.bit_generator.state,
        }

    def load_state_json(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_json` (after :meth:`load_state_tensors`)."""
        pos, size = int(state["buffer_pos"]), int(state["buffer_size"])
        if size != self.buffer.size or not 0 <= pos < self.buffer.capacity:
            raise ValueError(
                f"replay buffer of {self.buffer.size} rows, but position {pos} and size {size}"
            )
        self.buffer.pos = pos
        self.target_steps = int(state["target_steps"])
        self.gradient_steps = int(state["gradient_steps"])
        self.q_policy.rng.bit_generator.state = state["exploration_rng"]


register(
    DQNConfig,
    make=DQN,
    summary="DQN (Mnih et al. 2015): deep Q-learning with replay and a target network; Discrete "
    "actions.",
    example=Example(
        env="CartPole-v1",
        steps=512,
        settings=(
            "n_envs=1",
            "learning_starts=128",
            "train_freq=16",
            "gradient_steps=8",
            "batch_size=32",
            "buffer_size=1024",
            "hidden_sizes=32",
        ),
    ),
)
