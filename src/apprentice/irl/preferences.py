"""Preference comparisons (Christiano et al. 2017): a reward from answers about pairs of clips.

The reward is learned from answers to "which of these two clips is better?", and an RL learner
trains on it as it is learned.

The loop, over one training of any RL learner (PPO for discrete actions, SAC for bounded
continuous ones by default):

1. **Fragments.** The learner's current policy plays ``2 * fragment_length`` env steps per pair
   to ask about; fragments of ``fragment_length`` steps are cut from its episodes (see
   :mod:`apprentice.rewards.preference` for episodes that end inside one).
2. **Queries.** With an ensemble of rewards, ``oversample`` times as many candidate pairs as will
   be asked are drawn, and those on which the members' ``P(a > b)`` disagree most (variance) are
   asked; with one member, random pairs.
3. **Answers.** Synthetic preferences compare the fragments' returns under the task's own
   reward, each answer flipped with probability ``noise`` (equal returns: "equal").
4. **Reward.** Every member is fitted to all answers so far (the Bradley–Terry loss,
   :func:`~apprentice.rewards.preference.preference_loss`) and the learner's reward becomes
   their mean, scaled to about unit size.

``initial_fraction`` of the ``comparisons`` are asked about the untrained policy before the
learner starts; the rest in ``rounds - 1`` equal parts, evenly spaced over its training. After
every round the run saves a checkpoint, and ``--resume`` continues after the last one.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from apprentice.config import check_fields
from apprentice.data.rollout import collect
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.irl.on_reward import RewardFitConfig, build_learner, default_steps
from apprentice.nn.policy import Policy
from apprentice.registry import Example, Kind, Task, Trained, register
from apprentice.rewards.preference import (
    EnsembleReward,
    Fragments,
    RewardEnsemble,
    preference_loss,
    sample_fragments,
)
from apprentice.rl.learner import Callback, Learner, load_learner

CHECKPOINT = "checkpoint"
"""The folder, inside a run's rounds folder, of the last finished round."""


@dataclass(frozen=True, kw_only=True)
class PreferencesConfig(RewardFitConfig):
    """Preference comparisons settings.

    The reward's are :class:`~apprentice.irl.on_reward.RewardFitConfig`'s; the RL learner's own
    are its config (``learner.*``).
    """

    algo: ClassVar[str] = "preferences"
    kind: ClassVar[Kind] = "reward"

    comparisons: int = 500
    """Pairs of fragments asked about in all."""

    rounds: int = 10
    """Times the reward is refitted: once before the learner starts, then evenly over its
    training."""

    initial_fraction: float = 0.2
    """Share of the comparisons asked about the untrained policy, before the learner starts."""

    noise: float = 0.0
    """Probability that a synthetic answer prefers the fragment with the lower return."""

    oversample: int = 5
    """Candidate pairs drawn per pair asked, when the ensemble has more than one member; those
    its members disagree on most are asked (one member: random pairs)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        name = type(self).__name__
        check_fields(
            self, positive=("comparisons", "rounds", "oversample"), unit=("initial_fraction",)
        )
        if not 0 <= self.noise < 0.5:
            raise UserError(f"{name}.noise must be in [0, 0.5): the chance of a wrong answer")
        if self.comparisons < self.rounds:
            raise UserError(
                f"{name}: {self.comparisons} comparisons cannot be spread over {self.rounds} "
                "rounds; ask at least one per round"
            )

    def schedule(self) -> list[int]:
        """Comparisons asked in each round (the first before the learner starts)."""
        if self.rounds == 1:
            return [self.comparisons]
        first = max(1, round(self.initial_fraction * self.comparisons))
        first = min(first, self.comparisons - (self.rounds - 1))
        rest = self.comparisons - first
        per, extra = divmod(rest, self.rounds - 1)
        return [first, *(per + (i < extra) for i in range(self.rounds - 1))]


class SyntheticPreferences:
    """Answers from the task's own reward: the fragment with the higher return is preferred.

    Args:
        noise: probability of answering the other way (equal returns are answered "equal").
        seed: seeds the flips.
    """

    def __init__(self, noise: float = 0.0, *, seed: int = 0) -> None:
        self.noise = noise
        self.rng = np.random.default_rng(seed)

    def __call__(self, a: Fragments, b: Fragments) -> np.ndarray:
        """Labels of the pairs ``(a_i, b_i)``: 1 where ``a_i`` is preferred, 0 ``b_i``, 0.5 equal."""
        if np.isnan(a.returns).any() or np.isnan(b.returns).any():
            raise UserError("synthetic preferences need the env's rewards of every fragment")
        labels = np.where(a.returns > b.returns, 1.0, np.where(a.returns < b.returns, 0.0, 0.5))
        flip = (self.rng.random(len(labels)) < self.noise) & (labels != 0.5)
        return np.where(flip, 1.0 - labels, labels)


@dataclass(frozen=True)
class PreferencesResult:
    """What :func:`preferences` produces."""

    policy: Policy
    reward: EnsembleReward
    env_steps: int
    """The learner's env steps."""
    fragment_steps: int
    """Env steps played to cut fragments from (not the learner's)."""
    comparisons: int
    """Pairs asked about."""
    agreement: list[float | None]
    """After each round but the first: the share of its new pairs whose answer the reward
    (fitted before them) predicted, of those not answered "equal" (None: all were)."""
    train_s: float


class PreferenceComparisons:
    """A run of preference comparisons (see the module docs).

    Args:
        env_id: the task.
        config: settings (defaults when None).
        learner: the RL learner, not yet trained (built by :func:`build_learner` when None).
        answer: labels pairs of fragments (:class:`SyntheticPreferences` of the config's noise
            when None).
        env_kwargs: keyword arguments of the env.
        seed: seeds the reward, the fragments, the queries and a built learner.
    """

    def __init__(
        self,
        env_id: str,
        config: PreferencesConfig | None = None,
        *,
        learner: Learner | None = None,
        answer: Any = None,
        env_kwargs: Mapping[str, Any] | None = None,
        seed: int = 0,
    ) -> None:
        self.config = config if config is not None else PreferencesConfig()
        self.env_id, self.env_kwargs, self.seed = env_id, dict(env_kwargs or {}), seed
        probe = make_vec(env_id, 1, **self.env_kwargs)
        try:
            self.observation_space = probe.single_observation_space
            self.action_space = probe.single_action_space
        finally:
            probe.close()
        cfg = self.config
        self.learner = (
            learner
            if learner is not None
            else build_learner(cfg, seed, self.observation_space, self.action_space)
        )
        self.answer = answer if answer is not None else SyntheticPreferences(cfg.noise, seed=seed)
        self.ensemble = RewardEnsemble(
            self.observation_space,
            self.action_space,
            members=cfg.ensemble,
            reads=cfg.reads,
            hidden_sizes=cfg.hidden_sizes,
            activation=cfg.activation,
            seed=seed,
        )
        self.optimizer = torch.optim.Adam(self.ensemble.parameters(), lr=cfg.learning_rate)
        self.rng = np.random.default_rng(seed + 7)
        self.generator = torch.Generator().manual_seed(seed + 11)
        self.a: Fragments | None = None
        self.b: Fragments | None = None
        self.labels = np.zeros(0)
        self.round = 0
        """Rounds finished (answers asked and the reward refitted)."""
        self.fragment_steps = 0
        self.agreement: list[float | None] = []
        self.schedule = cfg.schedule()

    # -- one round ----------------------------------------------------------------------------
    def ask(self, progress: bool = False) -> None:
        """Play the current policy, ask the round's pairs, and refit the reward on every answer."""
        cfg, n = self.config, self.schedule[self.round]
        env = make_vec(self.env_id, 1, **self.env_kwargs)
        try:
            policy = copy.deepcopy(self.learner.policy)  # its sampling stream stays the learner's
            trajectories = collect(
                policy,
                env,
                n_steps=2 * cfg.fragment_length * n,
                seed=self.seed * 1009 + self.round,
            )
        finally:
            env.close()
        self.fragment_steps += sum(len(t.actions) for t in trajectories)
        pool = n * (cfg.oversample if cfg.ensemble > 1 else 1)
        cand_a = sample_fragments(trajectories, cfg.fragment_length, pool, self.rng)
        cand_b = sample_fragments(trajectories, cfg.fragment_length, pool, self.rng)
        if self.a is None:  # the first fragments set the reward's observation statistics
            obs = np.concatenate([cand_a.obs[cand_a.mask], cand_b.obs[cand_b.mask]])
            self.ensemble.set_normalization(obs)
        with torch.no_grad():
            p = self.ensemble.preference_probabilities(cand_a, cand_b)
        chosen = (
            np.argsort(-p.var(0).numpy(), kind="stable")[:n] if cfg.ensemble > 1 else np.arange(n)
        )
        a, b = cand_a.take(chosen), cand_b.take(chosen)
        labels = np.asarray(self.answer(a, b), dtype=np.float64)
        predicted = p.mean(0).numpy()[chosen]
        decided = labels != 0.5
        if self.a is not None:  # None: every answer was "equal"
            agree = (predicted[decided] > 0.5) == (labels[decided] > 0.5)
            self.agreement.append(float(agree.mean()) if decided.any() else None)
        self.a = a if self.a is None else Fragments.concat([self.a, a])
        self.b = b if self.b is None else Fragments.concat([self.b, b])
        self.labels = np.concatenate([self.labels, labels])
        self.fit()
        self.ensemble.rescale(Fragments.concat([self.a, self.b]))
        self.round += 1

    def fit(self) -> float:
        """Fit every member to every answer so far; return the last epoch's mean loss."""
        assert self.a is not None and self.b is not None
        cfg = self.config
        labels = torch.from_numpy(self.labels).float()
        n = len(labels)
        mean_loss = 0.0
        for _ in range(cfg.epochs):
            order = torch.randperm(n, generator=self.generator).numpy()
            total = 0.0
            for start in range(0, n, cfg.batch_size):
                idx = order[start : start + cfg.batch_size]
                ra = self.ensemble.fragment_returns(self.a.take(idx))
                rb = self.ensemble.fragment_returns(self.b.take(idx))
                y = labels[idx].expand_as(ra)
                loss = preference_loss(ra, rb, y) * len(self.ensemble.members)
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()  # type: ignore[no-untyped-call]
                self.optimizer.step()
                total += float(loss.detach()) * len(idx)
            mean_loss = total / n / len(self.ensemble.members)
        return mean_loss

    def reward(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, terminated: np.ndarray
    ) -> torch.Tensor:
        """The learner's reward: the members' mean, shifted and scaled (:meth:`RewardEnsemble.rescale`)."""
        with torch.no_grad():
            return self.ensemble.reward(obs, actions, next_obs)

    def learned_reward(self) -> EnsembleReward:
        """A snapshot of the reward learned so far."""
        return EnsembleReward(self.ensemble, source=self.config.algo)

    # -- the whole run ------------------------------------------------------------------------
    def learn(
        self,
        total_steps: int,
        *,
        callback: Callback | None = None,
        checkpoint: Path | None = None,
        log_dir: str | None = None,
        progress: bool = True,
    ) -> Policy:
        """Train for ``total_steps`` learner env steps, asking the rounds' pairs on the way.

        With ``checkpoint``, every finished round is saved there (see :meth:`save`).
        """
        cfg = self.config
        env = make_vec(self.env_id, self.learner.config.n_envs, **self.env_kwargs)
        try:
            resuming = self.learner.span is not None
            if not resuming:
                self.learner.setup(env)
                if self.round == 0:
                    self.ask(progress)
                    if checkpoint is not None:
                        self.save(checkpoint)
            start = self.learner.env_steps if not resuming else self.learner.span[0]  # type: ignore[index]
            end = start + total_steps if not resuming else self.learner.span[1]  # type: ignore[index]

            def between_rounds(learner: Learner, metrics: dict[str, float]) -> bool | None:
                due = start + (end - start) * self.round / cfg.rounds
                if self.round < cfg.rounds and learner.env_steps >= due:
                    self.ask()
                    metrics["preferences/comparisons"] = float(len(self.labels))
                    if checkpoint is not None:
                        self.save(checkpoint)
                return None if callback is None else callback(learner, metrics)

            if resuming:
                return self.learner.resume(
                    env,
                    reward_fn=self.reward,
                    callback=between_rounds,
                    log_dir=log_dir,
                    progress=progress,
                )
            return self.learner.learn(
                env,
                total_steps,
                reward_fn=self.reward,
                callback=between_rounds,
                log_dir=log_dir,
                progress=progress,
            )
        finally:
            env.close()

    # -- checkpoints --------------------------------------------------------------------------
    def save(self, path: Path) -> Path:
        """Write the run's state to ``path`` (the learner's checkpoint last: it marks it whole)."""
        from safetensors.torch import save_file

        assert self.a is not None and self.b is not None
        path.mkdir(parents=True, exist_ok=True)
        tensors = {
            **{f"reward.{k}": v.detach().clone() for k, v in self.ensemble.state_dict().items()},
            **{
                k: torch.from_numpy(np.ascontiguousarray(v))
                for k, v in {**self.a.arrays("a."), **self.b.arrays("b.")}.items()
            },
            "labels": torch.from_numpy(self.labels),
            **{
                f"adam.{i}.{name}": entry[name]
                for i, entry in self.optimizer.state_dict()["state"].items()
                for name in ("exp_avg", "exp_avg_sq")
            },
        }
        save_file(tensors, path / "preferences.safetensors")
        state = {
            "round": self.round,
            "fragment_steps": self.fragment_steps,
            "agreement": self.agreement,
            "rng": self.rng.bit_generator.state,
            "answer_rng": self.answer.rng.bit_generator.state
            if isinstance(self.answer, SyntheticPreferences)
            else None,
            "generator": self.generator.get_state().tolist(),
            "optimizer": _optimizer_json(self.optimizer),
        }
        (path / "preferences.json").write_text(json.dumps(state) + "\n")
        self.learner.save(path / "learner", overwrite=True)
        return path

    @classmethod
    def load(
        cls,
        path: Path,
        env_id: str,
        config: PreferencesConfig,
        *,
        env_kwargs: Mapping[str, Any] | None = None,
        seed: int = 0,
    ) -> PreferenceComparisons:
        """The run :meth:`save` wrote in ``path``, to continue."""
        from safetensors.torch import load_file

        run = cls(
            env_id, config, learner=load_learner(path / "learner"), env_kwargs=env_kwargs, seed=seed
        )
        tensors = load_file(path / "preferences.safetensors")
        state = json.loads((path / "preferences.json").read_text())
        run.ensemble.load_state_dict(
            {k[len("reward.") :]: v for k, v in tensors.items() if k.startswith("reward.")}
        )
        arrays = {k: v.numpy() for k, v in tensors.items() if k[:2] in ("a.", "b.")}
        run.a, run.b = Fragments.from_arrays(arrays, "a."), Fragments.from_arrays(arrays, "b.")
        run.labels = tensors["labels"].numpy()
        run.round, run.fragment_steps = int(state["round"]), int(state["fragment_steps"])
        run.agreement = list(state["agreement"])
        run.rng.bit_generator.state = state["rng"]
        if state["answer_rng"] is not None and isinstance(run.answer, SyntheticPreferences):
            run.answer.rng.bit_generator.state = state["answer_rng"]
        run.generator.set_state(torch.tensor(state["generator"], dtype=torch.uint8))
        _load_optimizer(run.optimizer, state["optimizer"], tensors)
        return run


def _optimizer_json(optimizer: torch.optim.Optimizer) -> dict[str, Any]:
    """Adam's step counts (:meth:`PreferenceComparisons.save` writes its moments as tensors)."""
    return {str(i): {"step": float(s["step"])} for i, s in optimizer.state_dict()["state"].items()}


def _load_optimizer(
    optimizer: torch.optim.Optimizer, saved: dict[str, Any], tensors: dict[str, torch.Tensor]
) -> None:
    """Adam's state as :meth:`PreferenceComparisons.save` wrote it."""
    state = optimizer.state_dict()
    for key, entry in saved.items():
        moments = {
            name: tensors[f"adam.{key}.{name}"]
            for name in ("exp_avg", "exp_avg_sq")
            if f"adam.{key}.{name}" in tensors
        }
        if len(moments) == 2:
            state["state"][int(key)] = {"step": torch.tensor(entry["step"]), **moments}
    optimizer.load_state_dict(state)


def preferences(
    env_id: str,
    total_steps: int,
    config: PreferencesConfig | None = None,
    *,
    learner: Learner | None = None,
    answer: Any = None,
    env_kwargs: Mapping[str, Any] | None = None,
    seed: int = 0,
    callback: Callback | None = None,
    progress: bool = True,
) -> PreferencesResult:
    """Preference comparisons on ``env_id`` for ``total_steps`` learner env steps."""
    start = time.perf_counter()
    run = PreferenceComparisons(
        env_id, config, learner=learner, answer=answer, env_kwargs=env_kwargs, seed=seed
    )
    policy = run.learn(total_steps, callback=callback, progress=progress)
    return PreferencesResult(
        policy=policy,
        reward=run.learned_reward(),
        env_steps=run.learner.env_steps,
        fragment_steps=run.fragment_steps,
        comparisons=len(run.labels),
        agreement=run.agreement,
        train_s=time.perf_counter() - start,
    )


def _train(config: PreferencesConfig, task: Task) -> Trained:
    """The run contract's ``make(config, task)``: resumable from ``task.folder``."""
    ckpt = None if task.folder is None else task.folder / CHECKPOINT
    if ckpt is not None and (ckpt / "learner").is_dir():
        run = PreferenceComparisons.load(
            ckpt, task.env_id, config, env_kwargs=task.env_kwargs, seed=task.seed
        )
    else:
        run = PreferenceComparisons(
            task.env_id, config, learner=task.learner, env_kwargs=task.env_kwargs, seed=task.seed
        )
    log_dir = None if task.log is None or task.log.log_dir is None else str(task.log.log_dir)
    finished = run.learner.span is None and run.round >= config.rounds
    if not finished:
        steps = task.steps or default_steps(task.env_id, run.learner)
        run.learn(
            steps, callback=task.callback, checkpoint=ckpt, log_dir=log_dir, progress=task.progress
        )
    learner = run.learner
    return Trained(
        policy=learner.policy,
        reward=run.learned_reward(),
        env_steps=learner.env_steps,
        figures={
            "learner": {"algo": learner.algo, **dataclasses.asdict(learner.config)},
            "comparisons": len(run.labels),
            "fragment_steps": run.fragment_steps,
            "agreement": run.agreement,
        },
        headline=f"{len(run.labels)} comparisons, {learner.env_steps} env steps of "
        f"{learner.algo.upper()}",
    )


def _check(
    config: PreferencesConfig, env_id: str, demos: Any, env_kwargs: Mapping[str, Any]
) -> None:
    """A fragment must fit in the task's episodes when they are cut by a time limit."""
    try:
        horizon = gym.spec(env_id).max_episode_steps
    except gym.error.Error:
        return
    if horizon is not None and config.fragment_length > horizon:
        raise UserError(
            f"fragment_length {config.fragment_length} is longer than {env_id}'s episodes "
            f"({horizon} steps); --set fragment_length={max(1, horizon // 4)} for example"
        )


register(
    PreferencesConfig,
    make=_train,
    summary="Preference comparisons (Christiano et al. 2017): a reward fitted to answers to "
    "'which of two clips is better?' (synthetic, from the task's reward) while an RL learner "
    "(PPO, or SAC for continuous actions) trains on it; the reward lands in OUT/reward.",
    check=_check,
    learner=build_learner,
    learner_steps=default_steps,
    resumable=True,
    takes_demos=False,
    example=Example(
        env="CartPole-v1",
        steps=1024,
        settings=(
            "comparisons=20",
            "rounds=4",
            "fragment_length=10",
            "learner.n_envs=4",
            "learner.n_steps=32",
            "learner.batch_size=64",
            "learner.n_epochs=2",
        ),
    ),
)
