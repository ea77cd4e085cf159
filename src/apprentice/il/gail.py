"""GAIL (Ho & Ermon 2016): a discriminator's judgement as the reward of any on-policy learner.

Each generator rollout first trains the discriminator (``disc_updates`` Adam steps, minibatches
of expert pairs against the rollout's pairs and, with ``replay_size``, earlier rollouts' pairs
too: seed 004's replay buffer), then is rewarded by it in the form ``reward`` (see
:mod:`apprentice.rewards.discriminator` for the sign convention and the forms). The generator is
an :class:`~apprentice.rl.learner.Learner` driven through its ``reward_fn``: PPO by default, TRPO
as in the paper and seed 003, or any learner you build. Its entropy bonus is the causal-entropy
weight ``lambda`` (``entropy_weight`` overrides the learner's ``ent_coef``). With ``bc``, the
policy is first cloned from the demonstrations (seed 004's warm start).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import VectorEnv

from apprentice.data.dataset import Dataset
from apprentice.errors import UserError
from apprentice.il.bc import BC, BCConfig
from apprentice.nn.policy import Policy
from apprentice.nn.torch_policy import TorchPolicy
from apprentice.rewards.discriminator import (
    REWARD_FORMS,
    Discriminator,
    discriminator_loss,
    gradient_penalty,
    reward_from_logits,
)
from apprentice.rl.common import check_fields, check_network_fields
from apprentice.rl.learner import Callback, Learner

GENERATORS = ("ppo", "trpo", "a2c", "acktr")


@dataclass(frozen=True, kw_only=True)
class GAILConfig:
    """GAIL settings; the generator's own settings are its learner's config."""

    reward: str = "positive"
    """Reward form: ``positive`` (``-log(1 - D)``, seed 000's ``-log D``), ``logit`` or ``negative``."""

    disc_updates: int = 2
    """Discriminator Adam steps per generator rollout."""

    disc_batch_size: int = 256
    """Expert pairs and learner pairs per discriminator step (each)."""

    disc_learning_rate: float = 1e-3
    """Discriminator Adam step size."""

    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden widths of the discriminator's MLP head."""

    activation: str = "tanh"
    """Its activation."""

    gradient_penalty: float = 0.0
    """Weight of the WGAN-GP gradient penalty on the discriminator (0: none)."""

    replay_size: int = 0
    """Learner pairs kept from earlier rollouts for the discriminator (0: this rollout's only)."""

    state_only: bool = False
    """Discriminate ``(s, s')``, for demonstrations without actions."""

    normalize_obs: bool = True
    """Standardise the discriminator's vector observations by the expert's statistics."""

    entropy_weight: float | None = None
    """Causal-entropy weight lambda: replaces the generator's ``ent_coef`` (None keeps it)."""

    generator: str = "ppo"
    """The learner built when none is given: ppo, trpo, a2c or acktr (their default configs)."""

    bc: BCConfig | None = None
    """Warm-start the policy with behaviour cloning on the demonstrations (None: no warm start)."""

    def __post_init__(self) -> None:
        if self.reward not in REWARD_FORMS:
            raise UserError(
                f"GAILConfig.reward: {self.reward!r} is not one of {', '.join(REWARD_FORMS)}"
            )
        if self.generator not in GENERATORS:
            raise UserError(
                f"GAILConfig.generator: {self.generator!r} is not one of {', '.join(GENERATORS)}"
            )
        check_network_fields(self)
        check_fields(
            self,
            positive=("disc_updates", "disc_batch_size", "disc_learning_rate"),
            nonnegative=("gradient_penalty", "replay_size"),
        )
        if self.entropy_weight is not None and self.entropy_weight < 0:
            raise UserError(f"GAILConfig.entropy_weight must be >= 0, got {self.entropy_weight}")


def _generator(config: GAILConfig, seed: int) -> Learner:
    from apprentice.rl.train import learner_class

    cls = learner_class(config.generator)
    gen_config = cls.config_class()
    if config.entropy_weight is not None:
        gen_config = dataclasses.replace(gen_config, ent_coef=config.entropy_weight)
    return cls(gen_config, seed=seed)


class GAIL:
    """Adversarial imitation of ``demos`` by ``learner`` (built from the config when None).

    Args:
        demos: expert trajectories (any length; their actions unused when ``state_only``).
        config: settings; :class:`GAILConfig` defaults when None.
        learner: the generator, an on-policy learner not yet trained, or one to continue.
        seed: seeds the discriminator, its minibatches, the BC warm start and a built learner.
    """

    def __init__(
        self,
        demos: Dataset,
        config: GAILConfig | None = None,
        *,
        learner: Learner | None = None,
        seed: int = 0,
    ) -> None:
        self.config = config or GAILConfig()
        if demos.n_steps == 0:
            raise UserError("GAIL: the demonstrations hold no steps")
        self.demos = demos
        self.seed = seed
        self.learner = learner if learner is not None else _generator(self.config, seed)
        if self.config.entropy_weight is not None and learner is not None:
            if not hasattr(learner.config, "ent_coef"):
                raise UserError(f"GAIL: {type(learner).__name__} has no entropy weight (ent_coef)")
            learner.config = dataclasses.replace(
                learner.config, ent_coef=self.config.entropy_weight
            )
        meta = demos.metadata
        cfg = self.config
        self.discriminator = Discriminator(
            meta.observation_space,
            meta.action_space,
            state_only=cfg.state_only,
            hidden_sizes=cfg.hidden_sizes,
            activation=cfg.activation,
            seed=seed,
        )
        flat = demos.transitions()
        if cfg.normalize_obs:
            self.discriminator.set_normalization(flat.obs)
        with torch.no_grad():
            self._expert = self.discriminator.inputs(flat.obs, flat.actions, flat.next_obs)
        self._optimizer = torch.optim.Adam(self.discriminator.parameters(), cfg.disc_learning_rate)
        self._generator = torch.Generator().manual_seed(seed)
        self._replay: torch.Tensor | None = None
        self.metrics: dict[str, float] = {}
        """The last discriminator update's loss and accuracies."""

    def reward(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, terminated: np.ndarray
    ) -> np.ndarray:
        """The :data:`~apprentice.rl.common.RewardFn` the generator learns from.

        Trains the discriminator on these (the rollout's) pairs first, then rewards them.
        """
        cfg, disc = self.config, self.discriminator
        with torch.no_grad():
            learner_x = disc.inputs(obs, actions, next_obs)
        pool = learner_x if self._replay is None else torch.cat([learner_x, self._replay])
        with torch.enable_grad():
            for _ in range(cfg.disc_updates):
                self._step(pool)
        if cfg.replay_size:
            self._replay = pool[: cfg.replay_size]
        with torch.no_grad():
            rewards = reward_from_logits(disc.head_logits(learner_x), cfg.reward)
        return rewards.numpy()

    def _step(self, pool: torch.Tensor) -> None:
        cfg, disc, g = self.config, self.discriminator, self._generator
        n = cfg.disc_batch_size
        e = self._expert[torch.randint(len(self._expert), (n,), generator=g)]
        lx = pool[torch.randint(len(pool), (n,), generator=g)]
        expert_z, learner_z = disc.head_logits(e), disc.head_logits(lx)
        loss = discriminator_loss(expert_z, learner_z)
        if cfg.gradient_penalty:
            loss = loss + cfg.gradient_penalty * gradient_penalty(disc, e, lx, g)
        self._optimizer.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        self._optimizer.step()
        self.metrics = {
            "disc_loss": float(loss.detach()),
            "disc_expert_accuracy": float((expert_z > 0).float().mean()),
            "disc_learner_accuracy": float((learner_z < 0).float().mean()),
        }

    def learn(
        self,
        env: str | gym.Env[Any, Any] | VectorEnv,
        total_steps: int,
        *,
        callback: Callback | None = None,
        log_dir: str | None = None,
        progress: bool = True,
    ) -> Policy:
        """Train for ``total_steps`` more generator env steps; return the policy."""
        learner = self.learner
        first = learner.env is None and learner.env_steps == 0
        vec = learner.setup(env)
        if first and self.config.bc is not None:
            self._warm_start(self.config.bc)

        def with_disc_metrics(lrn: Learner, metrics: dict[str, float]) -> bool | None:
            metrics.update(self.metrics)
            return None if callback is None else callback(lrn, metrics)

        return learner.learn(
            vec,
            total_steps,
            reward_fn=self.reward,
            callback=with_disc_metrics,
            log_dir=log_dir,
            progress=progress,
        )

    def _warm_start(self, bc_config: BCConfig) -> None:
        policy = self.learner.policy
        if not isinstance(policy, TorchPolicy):
            raise UserError(
                f"GAIL: BC warm start needs a torch policy, not {type(policy).__name__}"
            )
        copy = policy.copy()  # fit a copy: BC re-flattens the parameters it trains
        meta = self.demos.metadata
        BC(meta.observation_space, meta.action_space, bc_config, seed=self.seed, policy=copy).fit(
            self.demos, progress=False
        )
        policy.module.load_state_dict(copy.module.state_dict())  # copies into the learner's views


@dataclass(frozen=True)
class GAILResult:
    """What :func:`gail` produced."""

    policy: Policy
    discriminator: Discriminator
    env_steps: int
    train_s: float


def gail(
    env: str | gym.Env[Any, Any] | VectorEnv,
    demos: Dataset,
    total_steps: int,
    config: GAILConfig | None = None,
    *,
    learner: Learner | None = None,
    seed: int = 0,
    callback: Callback | None = None,
    log_dir: str | None = None,
    progress: bool = True,
) -> GAILResult:
    """Run GAIL for ``total_steps`` generator env steps (see :class:`GAIL`)."""
    start = time.perf_counter()
    run = GAIL(demos, config, learner=learner, seed=seed)
    policy = run.learn(env, total_steps, callback=callback, log_dir=log_dir, progress=progress)
    return GAILResult(
        policy=policy,
        discriminator=run.discriminator,
        env_steps=run.learner.env_steps,
        train_s=time.perf_counter() - start,
    )
