"""Imitation on off-policy learners: SQIL and IQ-Learn (DAC, adversarial, is :mod:`apprentice.il.dac`).

Both put the demonstrations into the learner's minibatches (:class:`~apprentice.rl.replay.
MixedReplay`: ``demo_fraction`` of every minibatch is demonstrated transitions, the rest the
learner's own replay) and change what the learner fits:

- **SQIL** (Reddy, Dragan & Levine 2020, "soft Q imitation learning"): rewards are constants,
  1 for every demonstrated transition and 0 for every one of the learner's; the learner is an
  ordinary DQN (Discrete actions) or SAC / TD3 (Box) on those labels.
- **IQ-Learn** (Garg et al. 2021, "inverse soft-Q learning"): no reward and no discriminator;
  the learner's critic ``Q`` is fitted to the inverse soft-Q objective (:func:`iq_loss`) with
  the chi-square regulariser, and the reward it implies is read back from it:
  ``r(s, a) = Q(s, a) - gamma (1 - terminated) V(s')``, where ``V`` is the soft value
  (``T logsumexp(Q / T)`` over Discrete actions with temperature ``T``; ``E_a~pi[min_i Q_i(s, a)
  - alpha log pi(a|s)]`` with SAC's actor for Box actions). The exported reward is a network
  fitted to that ``r`` on demonstrated and replayed transitions, so it loads and runs without
  the learner (``apprentice expert train ENV --reward OUT/reward``). An episode's end leads to
  DAC's absorbing state (``absorbing``), whose value the objective sets: valued at 0, an end
  the expert never reaches would be the best thing the learner could do.

Learners: ``generator=auto`` takes DQN for Discrete actions and SAC for Box ones (their
defaults); SQIL also runs on TD3. IQ-Learn's Discrete learner acts epsilon-greedily as DQN does
(the objective is off-policy; the original samples the soft-max policy).

A run saves a checkpoint (:meth:`OffPolicyImitation.save`) that :meth:`OffPolicyImitation.load`
continues exactly; ``apprentice train ... --resume`` does so from the last one.
"""

from __future__ import annotations

import dataclasses
import json
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import VectorEnv

from apprentice import registry
from apprentice.config import check_fields
from apprentice.data.dataset import Dataset
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.il.adversarial import checked_config
from apprentice.nn.policy import Policy
from apprentice.registry import Example, Kind, Task, Trained, register
from apprentice.rewards.adversary import distinct_observations
from apprentice.rewards.discriminator import Discriminator
from apprentice.rewards.learned import LearnedReward
from apprentice.rl.common import RewardFn, check_spaces
from apprentice.rl.learner import Callback, Learner, load_learner
from apprentice.rl.replay import Minibatch, MixedReplay, OffPolicyLearner

DEFAULT_STEPS = 300_000
"""Learner env steps of a run when none are given."""
CHECKPOINT = "checkpoint"
"""The folder under a run's rounds folder that holds its last checkpoint."""


def pick_generator(name: str, action_space: gym.Space[Any] | None, allowed: tuple[str, ...]) -> str:
    """The learner ``name`` names; ``auto``: DQN for Discrete actions, SAC for Box ones."""
    if name == "auto":
        if isinstance(action_space, spaces.Discrete):
            name = "dqn"
        elif isinstance(action_space, spaces.Box):
            name = "sac"
        else:
            raise UserError(
                f"off-policy imitation: {type(action_space).__name__} actions have no off-policy "
                "learner here (Discrete: DQN; bounded Box: SAC or TD3)"
            )
    if name not in allowed:
        raise UserError(f"generator {name!r} is not one of auto, {', '.join(allowed)}")
    return name


@dataclass(frozen=True, kw_only=True)
class OffPolicyImitationConfig:
    """Settings SQIL and IQ-Learn share; the learner's own are its config (``learner.*``)."""

    kind: ClassVar[Kind] = "imitation"
    generators: ClassVar[tuple[str, ...]] = ("dqn", "sac", "td3", "crossq")
    """The off-policy learners the algorithm runs on."""
    learner_settings: ClassVar[dict[str, dict[str, Any]]] = {
        "dqn": {"learning_rate": 1e-4, "gradient_steps": 64}
    }
    """What a built learner changes from its defaults: DQN's CartPole step size (2.3e-3)
    diverges on SQIL's constant labels and IQ-Learn's objective (CartPole-v1 from 4
    demonstrations, 100k steps: SQIL 0.03 normalized at 2.3e-3, 1.00 at 1e-4, which is
    stable-baselines3's DQN default)."""

    generator: str = "auto"
    """The off-policy learner: auto (DQN for Discrete actions, SAC for Box ones) or one of
    :attr:`generators`, with its defaults."""

    demo_fraction: float = 0.5
    """Share of every minibatch drawn from the demonstrations (the rest from the replay)."""

    checkpoint_every: int = 50_000
    """Env steps between the checkpoints a run saves (``--resume`` continues the last)."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        if self.generator not in ("auto", *self.generators):
            raise UserError(
                f"{name}.generator: {self.generator!r} is not one of auto, "
                f"{', '.join(self.generators)}"
            )
        check_fields(self, unit=("demo_fraction",), positive=("checkpoint_every",))


class OffPolicyImitation(ABC):
    """An off-policy learner trained on demonstrations mixed into its replay (see the module).

    Args:
        demos: expert trajectories.
        config: settings; the subclass's config defaults when None.
        learner: the off-policy learner (DQN, SAC, TD3), untrained or to continue; built from
            ``config.generator`` when None.
        seed: seeds a built learner.
    """

    config_class: ClassVar[type[OffPolicyImitationConfig]] = OffPolicyImitationConfig

    def __init__(
        self,
        demos: Dataset,
        config: OffPolicyImitationConfig | None = None,
        *,
        learner: Learner | None = None,
        seed: int = 0,
    ) -> None:
        checked: OffPolicyImitationConfig = checked_config(self, config, demos)
        self.config = checked
        self.demos, self.seed = demos, seed
        meta = demos.metadata
        built = learner or self.build_learner(
            self.config, seed, meta.observation_space, meta.action_space
        )
        allowed = self.config.generators
        if built.algo not in allowed or not isinstance(built, OffPolicyLearner):
            raise UserError(f"{type(self).__name__} runs on {', '.join(allowed)}, not {built.algo}")
        self.learner: OffPolicyLearner = built
        """The off-policy learner, changed only through its public interface."""
        self._installed = False

    @classmethod
    def build_learner(
        cls,
        config: OffPolicyImitationConfig,
        seed: int,
        observation_space: gym.Space[Any] | None = None,
        action_space: gym.Space[Any] | None = None,
    ) -> Learner:
        """The learner ``config.generator`` names (``auto``: by the action space), its defaults."""
        name = pick_generator(config.generator, action_space, config.generators)
        learner_cls = registry.learner(name)
        settings = config.learner_settings.get(name, {})
        return learner_cls(learner_cls.config_class(**settings), seed=seed)

    # -- what each algorithm defines -----------------------------------------------------------
    @abstractmethod
    def install(self) -> None:
        """Point the (set-up) learner's replay and objective at the demonstrations."""

    def reward_fn(self) -> RewardFn | None:
        """The reward the learner collects and replays with (None: the replay's labels)."""
        return None

    def after_update(self, learner: Learner, metrics: dict[str, float]) -> None:  # noqa: B027 - a hook
        """Called after each learner update (DAC trains its discriminator here)."""

    def learned_reward(self) -> LearnedReward | None:
        """The reward learned, if the algorithm has one."""
        return None

    def extra_state(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        """The algorithm's own state to checkpoint: tensors and JSON."""
        return {}, {}

    def load_extra_state(self, tensors: dict[str, torch.Tensor], state: dict[str, Any]) -> None:  # noqa: B027
        """Restore :meth:`extra_state`."""

    # -- the loop -------------------------------------------------------------------------------
    def mixed_replay(self, labels: tuple[float, float] | None) -> MixedReplay:
        """The learner's buffer with ``demo_fraction`` demonstrated rows in every minibatch."""
        return self.learner.mixed_replay(
            self.demos.transitions(), self.config.demo_fraction, labels
        )

    def setup(self, env: str | gym.Env[Any, Any] | VectorEnv) -> VectorEnv:
        """Set the learner up on ``env`` (checked against the demonstrations) and install."""
        vec = self.learner.setup(env)
        meta = self.demos.metadata
        try:
            check_spaces(vec, meta.observation_space, meta.action_space)
        except UserError as exc:
            raise UserError(
                f"{type(self).__name__}: the env does not match the demonstrations: {exc}"
            ) from exc
        if not self._installed:
            self.install()
            self._installed = True
        return vec

    def _callback(self, callback: Callback | None) -> Callback:
        def after(learner: Learner, metrics: dict[str, float]) -> bool | None:
            self.after_update(learner, metrics)
            return None if callback is None else callback(learner, metrics)

        return after

    def learn(
        self,
        env: str | gym.Env[Any, Any] | VectorEnv,
        total_steps: int,
        *,
        callback: Callback | None = None,
        log_dir: str | None = None,
        progress: bool = True,
    ) -> Policy:
        """Train the learner for ``total_steps`` more env steps; return its policy."""
        vec = self.setup(env)
        return self.learner.learn(
            vec,
            total_steps,
            reward_fn=self.reward_fn(),
            callback=self._callback(callback),
            log_dir=log_dir,
            progress=progress,
        )

    def resume(
        self,
        env: str | gym.Env[Any, Any] | VectorEnv,
        *,
        callback: Callback | None = None,
        log_dir: str | None = None,
        progress: bool = True,
    ) -> Policy:
        """Finish the ``learn`` call a checkpoint was saved in (see :meth:`Learner.resume`)."""
        self.setup(env)
        return self.learner.resume(
            self.learner.env if self.learner.env is not None else env,
            reward_fn=self.reward_fn(),
            callback=self._callback(callback),
            log_dir=log_dir,
            progress=progress,
        )

    # -- checkpoints ----------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write a checkpoint folder: the learner's checkpoint and the algorithm's own state."""
        from safetensors.torch import save_file

        folder = Path(path)
        folder.mkdir(parents=True, exist_ok=True)
        tensors, state = self.extra_state()
        save_file(
            {k: v.detach().contiguous().clone() for k, v in tensors.items()},
            folder / "imitation.safetensors",
        )
        (folder / "imitation.json").write_text(json.dumps(state, indent=2) + "\n")
        self.learner.save(folder / "learner", overwrite=True)  # written last: marks it whole
        return folder

    @classmethod
    def load(
        cls,
        path: str | Path,
        demos: Dataset,
        config: OffPolicyImitationConfig | None = None,
        *,
        seed: int = 0,
    ) -> OffPolicyImitation:
        """A run continued from the checkpoint :meth:`save` wrote in ``path``."""
        from safetensors.torch import load_file

        folder = Path(path)
        if not (folder / "learner").is_dir():
            raise UserError(f"{folder}: not a checkpoint of {cls.__name__} (no learner/)")
        run = cls(demos, config, learner=load_learner(folder / "learner"), seed=seed)
        run.load_extra_state(
            load_file(folder / "imitation.safetensors"),
            json.loads((folder / "imitation.json").read_text()),
        )
        return run


VALUE_LOSSES = ("value", "v0")
"""How IQ-Learn's value term is estimated (see :func:`iq_loss`)."""


def iq_loss(
    q: torch.Tensor,
    v: torch.Tensor,
    next_v: torch.Tensor,
    terminated: torch.Tensor,
    expert: torch.Tensor,
    gamma: float,
    chi2: float,
    value_loss: str = "value",
    absorbing: bool = False,
) -> tuple[torch.Tensor, dict[str, float]]:
    """IQ-Learn's inverse soft-Q objective with the chi-square regulariser, and its parts.

    With ``y = gamma V(s')`` (0 after a terminated transition) and the implied reward
    ``r = Q(s, a) - y``::

        L = -mean_expert r + value term + 1 / (4 chi2) * mean_all r^2

    (Garg et al. 2021, eq. 10, the chi-square divergence's regulariser on demonstrated and
    replayed rows alike). The value term, ``(1 - gamma) E[V(s0)]`` in the paper, is estimated as
    its code does: ``value_loss="value"``, ``mean_all (V(s) - y)`` over every row (the telescoped
    sum along the rows' trajectories); ``"v0"``, ``(1 - gamma) mean_expert V(s)``, the
    demonstrated states taken as the starts of the rest of their episodes.

    With ``absorbing``, a terminated transition leads to DAC's absorbing state instead of
    nothing: ``y = gamma V_abs``, and each such row is followed by one of the absorbing state's
    own, ``Q = V = V_abs``, weighted ``1 / (1 - gamma)`` (the discounted time spent there from
    its first visit) and
    demonstrated if its row is. ``V_abs`` is the value that minimises ``L`` on this minibatch
    (``L`` is quadratic in it: :func:`absorbing_value`), held fixed for the gradient. Without
    it, an episode's end is worth 0 whatever the expert does; with ``value_loss="value"`` the
    learner's states are pushed below 0, so ending early pays (on Hopper-v5 from 4
    demonstrations SAC learned to fall within 8-12 steps).
    """
    term = terminated.to(torch.bool)
    y = gamma * torch.where(term, torch.zeros_like(next_v), next_v)
    weight = torch.ones_like(q)
    if absorbing and bool(term.any()):
        v_abs = absorbing_value(q, term, expert, gamma, chi2, value_loss)
        y = torch.where(term, gamma * v_abs, y)
        n = int(term.sum())
        fill = v_abs.expand(n)
        q = torch.cat([q, fill])
        v = torch.cat([v, fill])
        y = torch.cat([y, gamma * fill])
        expert = torch.cat([expert, expert[term]])
        weight = torch.cat([weight, q.new_full((n,), 1.0 / (1.0 - gamma))])
    reward = q - y
    expert_w = weight * expert
    expert_term = -(expert_w * reward).sum() / expert_w.sum()
    if value_loss == "v0":
        value_term = (1.0 - gamma) * (expert_w * v).sum() / expert_w.sum()
    else:
        value_term = (weight * (v - y)).sum() / weight.sum()
    regulariser = (weight * reward.pow(2)).sum() / weight.sum() / (4.0 * chi2)
    loss = expert_term + value_term + regulariser
    return loss, {
        "iq_expert_reward": float(-expert_term.detach()),
        "iq_value": float(value_term.detach()),
        "iq_chi2": float(regulariser.detach()),
    }


def absorbing_value(
    q: torch.Tensor,
    terminated: torch.Tensor,
    expert: torch.Tensor,
    gamma: float,
    chi2: float,
    value_loss: str,
) -> torch.Tensor:
    """The absorbing state's ``V_abs`` that minimises :func:`iq_loss` on a minibatch (detached).

    ``V_abs`` enters the loss through the ``k`` terminated rows (``k_e`` of them demonstrated),
    their absorbing rows (weight ``w = 1 / (1 - gamma)``) and the weight totals ``N`` (all rows)
    and ``N_e`` (demonstrated ones). Its linear coefficient is
    ``c = (1 - gamma) (k / N - k_e / N_e)`` (``value``; ``v0``: ``-(1 - gamma) k_e / N_e`` from
    the expert term, ``+ k_e / N_e`` from the value term), the regulariser adds
    ``(sum_T (q_i - gamma V)^2 + (1 - gamma) k V^2) / (4 chi2 N)``, and setting the derivative
    to 0 gives ``V_abs = (gamma sum_T q_i - 2 chi2 N c) / (k (gamma^2 - gamma + 1))``, a
    minimum (the regulariser's curvature is positive). Needs ``k >= 1`` and ``gamma < 1``; a
    statistic of the minibatch, so it varies from one to the next.
    """
    q, terminated, expert = q.detach(), terminated.to(torch.bool), expert.to(torch.bool)
    k = terminated.sum().to(q.dtype)
    k_e = (terminated & expert).sum().to(q.dtype)
    w = 1.0 / (1.0 - gamma)
    n_all = len(q) + w * k
    n_e = expert.sum().to(q.dtype) + w * k_e
    share_e = torch.where(n_e > 0, k_e / n_e.clamp(min=1e-12), q.new_zeros(()))
    c = gamma * share_e if value_loss == "v0" else (1.0 - gamma) * (k / n_all - share_e)
    return (gamma * q[terminated].sum() - 2.0 * chi2 * n_all * c) / (k * (gamma**2 - gamma + 1.0))


def soft_value(q_all: torch.Tensor, temperature: float) -> torch.Tensor:
    """``T logsumexp(Q(s, .) / T)``: the soft value over Discrete actions."""
    return temperature * torch.logsumexp(q_all / temperature, -1)


@dataclass(frozen=True, kw_only=True)
class SQILConfig(OffPolicyImitationConfig):
    """SQIL settings."""

    algo: ClassVar[str] = "sqil"


class SQIL(OffPolicyImitation):
    """Soft Q imitation learning: reward 1 for demonstrated transitions, 0 for the learner's."""

    config_class = SQILConfig
    name = "sqil"

    def install(self) -> None:
        """Demonstrated rows labelled 1 and replayed ones 0 in every minibatch."""
        self.learner.draw_from(self.mixed_replay((0.0, 1.0)))


@dataclass(frozen=True, kw_only=True)
class IQLearnConfig(OffPolicyImitationConfig):
    """IQ-Learn settings."""

    algo: ClassVar[str] = "iq-learn"
    generators: ClassVar[tuple[str, ...]] = ("dqn", "sac")

    chi2: float = 0.5
    """The chi-square regulariser's ``alpha``: the objective adds ``mean r^2 / (4 alpha)``."""

    value_loss: str = "value"
    """How the objective's value term is estimated (:func:`iq_loss`): ``value``, over
    demonstrated and replayed rows, or ``v0``, over demonstrated states only (the IQ-Learn
    code's Hopper setting; on the homing task of our tests it does not learn)."""

    absorbing: bool = True
    """A terminated transition leads to the absorbing state, whose value the objective sets
    (:func:`iq_loss`), not to a value of 0."""

    temperature: float = 0.01
    """Soft-value temperature ``T`` over Discrete actions (SAC's own ``alpha`` for Box)."""

    reward_steps: int = 2000
    """Adam steps fitting the exported reward network to the implied reward."""

    reward_hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden widths of that network."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, positive=("chi2", "temperature"), nonnegative=("reward_steps",))
        if self.value_loss not in VALUE_LOSSES:
            raise UserError(
                f"IQLearnConfig.value_loss: {self.value_loss!r} is not one of "
                f"{', '.join(VALUE_LOSSES)}"
            )


class IQLearn(OffPolicyImitation):
    """Inverse soft-Q learning on DQN (Discrete actions) or SAC (Box); see the module docs."""

    config_class = IQLearnConfig
    config: IQLearnConfig
    name = "iq-learn"

    def install(self) -> None:
        """Demonstrations in every minibatch; the critic fitted to the inverse soft-Q objective."""
        learner = self.learner
        if self.config.absorbing and float(learner.config.gamma) >= 1.0:
            raise UserError(
                "IQ-Learn: absorbing states need the learner's gamma below 1 (their weight is "
                "1 / (1 - gamma)); set learner.gamma=0.99 or absorbing=false"
            )
        learner.fit_critic_with(self)
        learner.draw_from(self.mixed_replay(None))

    def q_learning_loss(
        self, learner: Any, mb: dict[str, np.ndarray]
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """:func:`iq_loss` with the soft value over Discrete actions (online network both ends)."""
        policy, cfg = learner.q_policy, self.config
        q_all = policy.q_values(mb["obs"])
        actions = torch.from_numpy(mb["actions"] - policy.start)
        q = q_all.gather(1, actions[:, None])[:, 0]
        next_v = soft_value(policy.q_values(mb["next_obs"]), cfg.temperature)
        loss, self.metrics = iq_loss(
            q,
            soft_value(q_all, cfg.temperature),
            next_v,
            torch.from_numpy(mb["terminated"]),
            torch.from_numpy(mb["expert"]),
            learner.config.gamma,
            cfg.chi2,
            cfg.value_loss,
            cfg.absorbing,
        )
        return loss, q

    def actor_critic_loss(
        self, learner: Any, mb: Minibatch, alpha: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """:func:`iq_loss` on each critic, with SAC's soft value."""
        if mb.expert is None:
            raise UserError("IQ-Learn needs demonstrations mixed into the replay")
        q = learner.q_values(mb.x, mb.actions)
        v = learner.soft_values(mb.x, alpha)
        next_v = learner.soft_values(mb.next_x, alpha)
        total = torch.zeros(())
        for i in range(len(q)):
            loss, self.metrics = iq_loss(
                q[i],
                v[i],
                next_v[i],
                mb.terminated,
                mb.expert,
                learner.config.gamma,
                self.config.chi2,
                self.config.value_loss,
                self.config.absorbing,
            )
            total = total + loss
        return total, q

    def implied_reward(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        expert: np.ndarray,
    ) -> torch.Tensor:
        """``Q(s, a) - y`` of a minibatch, ``y`` as :func:`iq_loss` has it.

        The critics' mean for SAC; ``expert`` marks the demonstrated rows, which set the
        absorbing state's value (:func:`absorbing_value`).
        """
        learner, cfg = self.learner, self.config
        gamma = float(learner.config.gamma)
        done = torch.from_numpy(np.asarray(terminated, dtype=bool))
        demonstrated = torch.from_numpy(np.asarray(expert, dtype=bool))
        q, next_v = learner.soft_q(obs, actions, next_obs, cfg.temperature)
        with torch.no_grad():
            after = torch.zeros_like(next_v)
            if cfg.absorbing and bool(done.any()):
                after = absorbing_value(
                    q, done, demonstrated, gamma, cfg.chi2, cfg.value_loss
                ).expand_as(next_v)
        return q - gamma * torch.where(done, after, next_v)

    def learned_reward(self) -> LearnedReward:
        """A network fitted to :meth:`implied_reward` on demonstrated and replayed transitions."""
        cfg, meta = self.config, self.demos.metadata
        net = Discriminator(
            meta.observation_space,
            meta.action_space,
            reads="state-action",
            hidden_sizes=cfg.reward_hidden_sizes,
            activation="tanh",
            seed=self.seed,
        )
        net.set_normalization(distinct_observations(self.demos))
        generator = torch.Generator().manual_seed(self.seed)
        replay = self.mixed_replay(None)
        optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
        for _ in range(cfg.reward_steps):
            mb = replay.sample(256, generator)
            target = self.implied_reward(
                mb["obs"], mb["actions"], mb["next_obs"], mb["terminated"], mb["expert"]
            )
            loss = (net(mb["obs"], mb["actions"]) - target).pow(2).mean()
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
        return LearnedReward(net, form="logit", source=self.name)


def offpolicy_trainer(
    cls: type[OffPolicyImitation],
) -> Callable[[OffPolicyImitationConfig, Task], Trained]:
    """The run contract's ``make(config, task)`` for ``cls``: resumable from ``task.folder``."""

    def train(config: OffPolicyImitationConfig, task: Task) -> Trained:
        meta = task.demonstrations().metadata
        ckpt = None if task.folder is None else task.folder / CHECKPOINT
        resuming = ckpt is not None and (ckpt / "learner").is_dir()
        if resuming:
            assert ckpt is not None
            run = cls.load(ckpt, task.demonstrations(), config, seed=task.seed)
        else:
            learner = task.learner or cls.build_learner(
                config, task.seed, meta.observation_space, meta.action_space
            )
            run = cls(task.demonstrations(), config, learner=learner, seed=task.seed)
        log_dir = None if task.log is None or task.log.log_dir is None else str(task.log.log_dir)
        env = make_vec(task.env_id, run.learner.config.n_envs, **task.env_kwargs)
        last = [run.learner.env_steps]

        def checkpoint(learner: Learner, metrics: dict[str, float]) -> bool | None:
            go_on = None if task.callback is None else task.callback(learner, metrics)
            if ckpt is not None and learner.env_steps - last[0] >= config.checkpoint_every:
                run.save(ckpt)
                last[0] = learner.env_steps
            return go_on

        start = time.perf_counter()
        try:
            span = run.learner.span
            if resuming and span is not None and run.learner.env_steps >= span[1]:
                policy = run.learner.policy  # the last checkpoint was the end of the run
            elif resuming and span is not None:
                policy = run.resume(
                    env, callback=checkpoint, log_dir=log_dir, progress=task.progress
                )
            else:
                policy = run.learn(
                    env,
                    task.steps or DEFAULT_STEPS,
                    callback=checkpoint,
                    log_dir=log_dir,
                    progress=task.progress,
                )
        finally:
            env.close()
        learner = run.learner
        return Trained(
            policy=policy,
            reward=run.learned_reward(),
            env_steps=learner.env_steps,
            figures={
                "learner": {"algo": learner.algo, **dataclasses.asdict(learner.config)},
                "train_s": time.perf_counter() - start,
            },
            headline=f"{learner.env_steps} env steps of {learner.algo.upper()}",
        )

    return train


def offpolicy_example(*settings: str) -> Example:
    """An off-policy imitation method's registered example, with ``settings`` added.

    DQN on CartPole-v1 for 768 env steps, a checkpoint every 256 (so that a stopped run has one
    to continue from).
    """
    learner = ("learning_starts=128", "train_freq=16", "gradient_steps=4", "batch_size=32")
    return Example(
        env="CartPole-v1",
        expert="scripted:cartpole",
        demos=2,
        steps=768,
        settings=(
            *(f"learner.{item}" for item in learner),
            "learner.buffer_size=1024",
            "learner.hidden_sizes=32",
            "checkpoint_every=256",
            *settings,
        ),
    )


def register_offpolicy(cls: type[OffPolicyImitation], summary: str, example: Example) -> None:
    """Register ``cls``: its learner is built by the run (``--set learner.FIELD=V``)."""
    register(
        cls.config_class,
        make=offpolicy_trainer(cls),
        summary=summary,
        learner=cls.build_learner,
        learner_steps=DEFAULT_STEPS,
        resumable=True,
        example=example,
    )


register_offpolicy(
    SQIL,
    "SQIL (Reddy et al. 2020): an off-policy learner (DQN for Discrete actions, SAC for Box) "
    "rewarded 1 on demonstrated transitions and 0 on its own.",
    offpolicy_example(),
)
register_offpolicy(
    IQLearn,
    "IQ-Learn (Garg et al. 2021): inverse soft-Q learning on DQN or SAC; no discriminator. "
    "The reward it implies lands in OUT/reward.",
    offpolicy_example("reward_steps=50"),
)
