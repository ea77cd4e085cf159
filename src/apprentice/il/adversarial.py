"""Adversarial imitation: what GAIL and AIRL share.

A discriminator learns to tell the expert's transitions from the generator's, and its judgement
is the reward of the generator, any on-policy :class:`~apprentice.rl.learner.Learner` driven
through its ``reward_fn`` (PPO by default, TRPO as in the GAIL paper and the pursuit-game thesis). Each
generator rollout first trains the discriminator (``disc_updates`` Adam steps, each on a
minibatch of expert transitions against one of the rollout's and, with ``replay_size``, earlier
rollouts' transitions: the Duckietown thesis's replay buffer), then is rewarded by it. The entropy bonus is
the causal-entropy weight lambda (``entropy_weight`` overrides the learner's ``ent_coef``). With
``bc``, the policy is first cloned from the demonstrations (the Duckietown thesis's warm start).

:class:`Adversarial` holds that loop; the discriminator is a component of its own
(:class:`~apprentice.rewards.adversary.Adversary`: networks, loss, a public step), which
:class:`~apprentice.il.gail.GAIL`, :class:`~apprentice.il.airl.AIRL` and
:class:`~apprentice.irl.gcl.GCL` each build (what it reads, how it scores a transition) and
which any of them may be given instead. Episodes may have any length; terminated and truncated
stay apart.

**Episode ends** (``absorbing``, on by default). A reward that is never negative (``positive``)
teaches the generator to make episodes long, one never positive (``negative``) to make them short:
right for CartPole or for MountainCar, never for both. Following Kostrikov et al. (2019, DAC),
each terminated transition is followed by the absorbing state after the end, scored by one
learned logit ``z_abs`` and weighted ``1 / (1 - gamma)`` (the discounted time spent there). The
discriminator thus learns whether ending looks like the expert (reaching MountainCar's flag) or
not (dropping CartPole's pole), and every reward is measured from the absorbing state's:
``r = form(z) - form(z_abs)``, which is right for an RL learner that values an episode's end at 0.
Truncated episodes (time limits) have no absorbing state.
"""

from __future__ import annotations

import dataclasses
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import VectorEnv

from apprentice import registry
from apprentice.config import check_fields
from apprentice.data.dataset import Dataset
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.il.bc import BCConfig, check_bc, warm_start
from apprentice.nn.networks import check_network_fields
from apprentice.nn.policy import Policy
from apprentice.nn.torch_policy import TorchPolicy
from apprentice.registry import Algorithm, Example, Kind, Task, Trained, register
from apprentice.rewards.adversary import Adversary, demo_network, distinct_observations, take_rows
from apprentice.rewards.discriminator import REWARD_FORMS, Discriminator
from apprentice.rewards.learned import LearnedReward
from apprentice.rl.common import check_spaces
from apprentice.rl.learner import Callback, Learner

DEFAULT_STEPS = 300_000
"""Generator env steps of a run when none are given."""


@dataclass(frozen=True, kw_only=True)
class AdversarialConfig:
    """Settings GAIL and AIRL share; the generator's own settings are its learner's config."""

    kind: ClassVar[Kind] = "imitation"

    reward: str = "positive"
    """Reward form (see :mod:`apprentice.rewards.discriminator`): positive, logit or negative."""

    disc_updates: int = 2
    """Discriminator Adam steps per generator rollout."""

    disc_batch_size: int = 256
    """Expert transitions and generator transitions per discriminator step (each)."""

    disc_learning_rate: float = 1e-3
    """Discriminator Adam step size."""

    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden widths of the discriminator's MLPs."""

    activation: str = "tanh"
    """Their activation."""

    replay_size: int = 65_536
    """Generator transitions kept from earlier rollouts for the discriminator (0: this one's);
    the Duckietown thesis's replay buffer, here a uniform sample of every rollout so far
    (reservoir sampling). A discriminator that sees only the latest rollouts forgets the
    states the learner left behind, and rewards them again: on fixed-horizon CartPole the
    learner then drops the pole on the side it has not visited for a while (4 demonstrations,
    300k steps: the latest 65536 rows, 1 of 3 seeds at 500; the reservoir, 3 of 3). Image rows
    are capped at :data:`REPLAY_BYTES` in all."""

    replay_fraction: float = 0.5
    """Share of each discriminator step's generator rows drawn from the replay (the rest from
    the latest rollout, so that the discriminator keeps up with the learner: drawn in
    proportion, 1024 of 65536 rows, CartPole-v1 from one demonstration reached 0.72
    normalized after 50k steps, 3 seeds; with 0.5, 0.98. On fixed-horizon CartPole, 3 of 3
    seeds reached 500 with 0.5, 1 of 3 with 0.9)."""

    state_only: bool = False
    """Read states without actions (what this means is the algorithm's; see its docs)."""

    normalize_obs: bool = True
    """Standardise vector observations by the demonstrations' statistics: the discriminator's,
    and the policy's if its learner normalises observations (its statistics then stay fixed)."""

    entropy_weight: float | None = None
    """Causal-entropy weight lambda: replaces the generator's ``ent_coef`` (None keeps it)."""

    generator: str = "ppo"
    """The learner built when none is given, an on-policy one (``apprentice expert config
    --help`` lists them); its defaults, normalising vector observations when
    ``normalize_obs``."""

    bc: BCConfig | None = None
    """Warm-start the policy with behaviour cloning on the demonstrations (None: no warm start)."""

    absorbing: bool = True
    """Score the absorbing state after an episode's end and measure rewards from it (see above)."""

    absorbing_learning_rate: float = 0.1
    """Adam step size of the absorbing state's logit: one number that must go as far as logits do."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        if self.reward not in REWARD_FORMS:
            raise UserError(
                f"{name}.reward: {self.reward!r} is not one of {', '.join(REWARD_FORMS)}"
            )
        generators = [a.name for a in registry.algorithms("learner") if a.on_policy]
        if self.generator not in generators:
            raise UserError(
                f"{name}.generator: {self.generator!r} is not one of {', '.join(generators)}"
            )
        check_network_fields(self)
        check_fields(
            self,
            positive=(
                "disc_updates",
                "disc_batch_size",
                "disc_learning_rate",
                "absorbing_learning_rate",
            ),
            nonnegative=("replay_size",),
            unit=("replay_fraction",),
        )
        if self.entropy_weight is not None and self.entropy_weight < 0:
            raise UserError(f"{name}.entropy_weight must be >= 0, got {self.entropy_weight}")


def checked_config(run: Any, config: Any, demos: Dataset) -> Any:
    """``config``, or ``run.config_class()`` when None; checked with the demonstrations.

    A config of another class, or demonstrations without steps, is a :class:`UserError`: what
    every imitation run's constructor checks first.
    """
    name = type(run).__name__
    config = config if config is not None else run.config_class()
    if not isinstance(config, run.config_class):
        raise UserError(
            f"{name} takes a {run.config_class.__name__}, not a {type(config).__name__}"
        )
    if demos.n_steps == 0:
        raise UserError(f"{name}: the demonstrations hold no steps")
    return config


def build_generator(
    config: AdversarialConfig,
    seed: int,
    observation_space: gym.Space[Any] | None = None,
    action_space: gym.Space[Any] | None = None,
) -> Learner:
    """The learner ``config.generator`` names, with its defaults.

    With ``config.normalize_obs`` and vector observations, its policy standardises them (by the
    demonstrations' statistics, fixed, once :class:`Adversarial` sets it up): MountainCar's
    velocity is ~100x smaller than its position, and a policy that sees it unscaled never
    learns to swing.
    """
    cls = registry.learner(config.generator)
    gen_config: Any = cls.config_class()  # normalize_obs and ent_coef where it has them
    vector = isinstance(observation_space, gym.spaces.Box) and len(observation_space.shape) == 1
    if config.normalize_obs and vector and hasattr(gen_config, "normalize_obs"):
        gen_config = dataclasses.replace(gen_config, normalize_obs=True)
    if config.entropy_weight is not None:
        gen_config = dataclasses.replace(gen_config, ent_coef=config.entropy_weight)
    return cls(gen_config, seed=seed)


@dataclass(frozen=True)
class AdversarialResult:
    """What :func:`~apprentice.il.gail.gail` and :func:`~apprentice.il.airl.airl` produce."""

    policy: Policy
    reward: LearnedReward
    """The learned reward (see :meth:`Adversarial.learned_reward`)."""
    env_steps: int
    train_s: float
    start_policy: Policy | None = None
    """The BC warm start's policy before adversarial training (with ``bc``; else None)."""


class Adversarial(ABC):
    """The adversarial loop of GAIL and AIRL (one level of base class; see the module docs).

    Args:
        demos: expert trajectories, of any lengths.
        config: settings; the subclass's config defaults when None.
        learner: the generator, an on-policy learner not yet trained, or one to continue.
        seed: seeds the discriminator, its minibatches, the BC warm start and a built learner.
    """

    config_class: type[AdversarialConfig] = AdversarialConfig
    name = ""

    def __init__(
        self,
        demos: Dataset,
        config: AdversarialConfig | None = None,
        *,
        learner: Learner | None = None,
        adversary: Adversary | None = None,
        seed: int = 0,
    ) -> None:
        checked: AdversarialConfig = checked_config(self, config, demos)
        self.config = checked
        self.demos, self.seed = demos, seed
        self.learner = (
            learner
            if learner is not None
            else build_generator(self.config, seed, demos.metadata.observation_space)
        )
        if self.config.entropy_weight is not None and learner is not None:
            if not hasattr(learner.config, "ent_coef"):
                raise UserError(
                    f"{type(self).__name__}: {type(learner).__name__} has no entropy weight (ent_coef)"
                )
            has_entropy: Any = learner.config
            learner.config = dataclasses.replace(has_entropy, ent_coef=self.config.entropy_weight)
        self.gamma = self.learner.config.gamma
        self.adversary = adversary if adversary is not None else self.build_adversary()
        """The discriminator (its networks, the absorbing state's logit, its optimizer)."""
        self.start_policy: Policy | None = None
        """The BC warm start's policy, as it was before adversarial training (with ``bc``)."""

    # -- what GAIL and AIRL each define ---------------------------------------------------
    @abstractmethod
    def build_adversary(self) -> Adversary:
        """The algorithm's discriminator, built from its config and the demonstrations."""

    @abstractmethod
    def learned_reward(self) -> LearnedReward:
        """A snapshot of the reward learned so far, to save or to train another learner with."""

    def network(self, reads: str, seed: int) -> Discriminator:
        """A discriminator network of the config's shape, standardised by the demonstrations."""
        cfg = self.config
        return demo_network(
            self.demos,
            reads,
            hidden_sizes=cfg.hidden_sizes,
            activation=cfg.activation,
            normalize_obs=cfg.normalize_obs,
            seed=seed,
        )

    def adversary_settings(self) -> dict[str, Any]:
        """The :class:`~apprentice.rewards.adversary.Adversary` settings of the config."""
        cfg = self.config
        return {
            "gamma": self.gamma,
            "reward": cfg.reward,
            "batch_size": cfg.disc_batch_size,
            "learning_rate": cfg.disc_learning_rate,
            "absorbing": cfg.absorbing,
            "absorbing_learning_rate": cfg.absorbing_learning_rate,
            "replay_size": cfg.replay_size,
            "replay_fraction": cfg.replay_fraction,
            "seed": self.seed,
        }

    def policy_log_prob(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """``log pi(a|s)`` under the generator's current policy (AIRL's and GCL's discriminators)."""
        policy = self.learner.policy
        if not isinstance(policy, TorchPolicy):
            raise UserError(
                f"{type(self).__name__} needs a torch policy's log-probabilities, not "
                f"{type(policy).__name__}"
            )
        with torch.no_grad():
            return policy.log_prob(obs, actions)

    # -- the loop ---------------------------------------------------------------------------
    def reward(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, terminated: np.ndarray
    ) -> np.ndarray:
        """The :data:`~apprentice.rl.common.RewardFn` the generator learns from.

        Trains the discriminator on these (the rollout's) transitions first, then rewards them.
        """
        adv = self.adversary
        with torch.no_grad():
            rows = adv.rows(obs, actions, next_obs, terminated)
        adv.train_on(rows, self.config.disc_updates)
        with torch.no_grad():
            rewards = adv.rewards(take_rows(rows, slice(0, len(obs))))
        return rewards.numpy()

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
        meta = self.demos.metadata
        try:
            check_spaces(vec, meta.observation_space, meta.action_space)
        except UserError as exc:
            raise UserError(
                f"{type(self).__name__}: the env does not match the demonstrations: {exc}"
            ) from exc
        if first and self.config.normalize_obs and getattr(learner, "obs_rms", None) is not None:
            obs = distinct_observations(self.demos)
            obs = obs.reshape(len(obs), -1).astype(np.float64)
            learner.fix_obs_normalization(obs.mean(0), obs.var(0))  # type: ignore[attr-defined]
        if first and self.config.bc is not None:
            warm_start(
                learner.policy, self.demos, self.config.bc, seed=self.seed, who=type(self).__name__
            )
            self.start_policy = learner.policy.copy()  # type: ignore[attr-defined]

        def with_disc_metrics(lrn: Learner, metrics: dict[str, float]) -> bool | None:
            metrics.update(self.adversary.metrics)
            return None if callback is None else callback(lrn, metrics)

        return learner.learn(
            vec,
            total_steps,
            reward_fn=self.reward,
            callback=with_disc_metrics,
            log_dir=log_dir,
            progress=progress,
        )

    @classmethod
    def train(
        cls,
        env: str | gym.Env[Any, Any] | VectorEnv,
        demos: Dataset,
        total_steps: int,
        config: AdversarialConfig | None = None,
        *,
        learner: Learner | None = None,
        seed: int = 0,
        callback: Callback | None = None,
        log_dir: str | None = None,
        progress: bool = True,
    ) -> AdversarialResult:
        """Build a run on ``demos`` and train it for ``total_steps`` generator env steps.

        This is :func:`~apprentice.il.gail.gail` and :func:`~apprentice.il.airl.airl`; the
        arguments are those of the constructor and of :meth:`learn`.
        """
        start = time.perf_counter()
        run = cls(demos, config, learner=learner, seed=seed)
        policy = run.learn(env, total_steps, callback=callback, log_dir=log_dir, progress=progress)
        return AdversarialResult(
            policy=policy,
            reward=run.learned_reward(),
            env_steps=run.learner.env_steps,
            train_s=time.perf_counter() - start,
            start_policy=run.start_policy,
        )


def _check(
    config: AdversarialConfig, env_id: str, demos: Dataset, env_kwargs: Mapping[str, Any]
) -> None:
    """The run contract's ``check``: a BC warm start's settings fit the demonstrations."""
    if config.bc is not None:
        check_bc(config.bc, demos.metadata)


def _trainer(cls: type[Adversarial]) -> Callable[[AdversarialConfig, Task], Trained]:
    """The run contract's ``make(config, task)`` for the adversarial algorithm ``cls``.

    The generator is ``task.learner`` (built by :func:`build_generator` when None), stepping
    its own ``n_envs`` copies of the task's env for ``task.steps`` (default
    :data:`DEFAULT_STEPS`).
    """

    def train(config: AdversarialConfig, task: Task) -> Trained:
        obs_space = task.demonstrations().metadata.observation_space
        learner = task.learner or build_generator(config, task.seed, obs_space)
        log_dir = None if task.log is None or task.log.log_dir is None else str(task.log.log_dir)
        env = make_vec(task.env_id, learner.config.n_envs, **task.env_kwargs)
        try:
            result = cls.train(
                env,
                task.demonstrations(),
                task.steps or DEFAULT_STEPS,
                config,
                learner=learner,
                seed=task.seed,
                callback=task.callback,
                log_dir=log_dir,
                progress=task.progress,
            )
        finally:
            env.close()
        return Trained(
            policy=result.policy,
            reward=result.reward,
            env_steps=result.env_steps,
            start_policy=result.start_policy,
            figures={"learner": {"algo": learner.algo, **dataclasses.asdict(learner.config)}},
            headline=f"{result.env_steps} env steps",
        )

    return train


def register_adversarial(
    cls: type[Adversarial],
    *,
    summary: str,
    example: Example,
    presets: Mapping[str, tuple[str, ...]] | None = None,
) -> Algorithm:
    """Register the adversarial algorithm ``cls`` (its config class names it).

    The run builds its generator (:func:`build_generator`, changed by ``--set learner.*``)
    and gives it :data:`DEFAULT_STEPS` env steps unless ``--steps`` says otherwise.
    """
    return register(
        cls.config_class,
        make=_trainer(cls),
        summary=summary,
        check=_check,
        learner=build_generator,
        learner_steps=DEFAULT_STEPS,
        presets=presets,
        example=example,
    )
