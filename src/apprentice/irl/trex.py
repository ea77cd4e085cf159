"""T-REX and D-REX: a reward from ranked demonstrations, able to explain better than the best.

**T-REX** (Brown et al. 2019) fits a reward to rankings of the demonstrated episodes: pairs of
fragments, one from each of two episodes of different rank, and the Bradley–Terry model of
:mod:`apprentice.rewards.preference` says the fragment of the better-ranked episode should have
the higher return. The rankings come from the episodes' recorded returns (``ranking =
"return"``), from their order in the dataset, worst first (``"order"``: an expert's checkpoints
as it trained), or by hand (``"given"``, one number per episode, higher is better). An RL
learner then trains on the learned reward; since the reward explains *why* some episodes are
better, the learner can do better than every demonstration.

**D-REX** (Brown et al. 2020) needs no ranking: behaviour cloning of the demonstrations, played
with more and more noise (a random action with probability epsilon, per step), gives episodes
that are worse the more noise they had, and the demonstrations rank above them all.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import torch

from apprentice.config import check_fields
from apprentice.data.dataset import Dataset
from apprentice.data.rollout import collect
from apprentice.data.types import Trajectory
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.il.bc import BC, BCConfig, check_bc
from apprentice.irl.on_reward import (
    RewardFitConfig,
    build_learner,
    default_steps,
    fit_on_task,
    train_on_reward,
)
from apprentice.nn.policy import NoisyPolicy, Policy
from apprentice.registry import Example, Kind, Task, Trained, register
from apprentice.rewards.preference import (
    EnsembleReward,
    Fragments,
    RewardEnsemble,
    fragment,
    network_returns,
    preference_loss,
    starts,
)
from apprentice.rl.learner import Callback, Learner

RANKINGS = ("return", "order", "given")


@dataclass(frozen=True, kw_only=True)
class TREXConfig(RewardFitConfig):
    """T-REX settings.

    The reward's are :class:`~apprentice.irl.on_reward.RewardFitConfig`'s; the RL learner's own
    are its config (``learner.*``).
    """

    algo: ClassVar[str] = "trex"
    kind: ClassVar[Kind] = "reward"

    ranking: str = "return"
    """How the episodes are ranked: return (their recorded returns), order (the dataset's,
    worst first) or given (``ranks``)."""

    ranks: tuple[float, ...] = ()
    """With ``ranking = given``: one number per episode, higher is better."""

    pairs: int = 2000
    """Pairs of fragments from episodes of different rank each reward network is fitted to
    (its own draw)."""

    reads: str = "state"
    """What the reward reads: state (T-REX's), state-action or transition."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, positive=("pairs",))
        self.check_ranking()

    def check_ranking(self) -> None:
        """The ranking and its ranks agree."""
        name = type(self).__name__
        if self.ranking not in RANKINGS:
            raise UserError(f"{name}.ranking: {self.ranking!r} is not one of {', '.join(RANKINGS)}")
        if (self.ranking == "given") != bool(self.ranks):
            raise UserError(f"{name}: ranks are the ranking = given one; give both or neither")


@dataclass(frozen=True, kw_only=True)
class DREXConfig(TREXConfig):
    """D-REX settings: T-REX's, with rankings made by noise injection."""

    algo: ClassVar[str] = "drex"

    ranking: str = "noise"
    """Always noise: the episodes of BC played with more noise rank lower."""

    noise: tuple[float, ...] = (1.0, 0.75, 0.5, 0.25, 0.02)
    """The epsilons BC is played with (a random action with this probability, per step)."""

    episodes_per_noise: int = 5
    """Episodes played at each epsilon."""

    bc: BCConfig = field(default_factory=BCConfig)
    """The behaviour cloning of the demonstrations that is played noisily."""

    def check_ranking(self) -> None:
        """Noise, and nothing else, ranks D-REX's episodes."""
        name = type(self).__name__
        if self.ranking != "noise" or self.ranks:
            raise UserError(f"{name}: D-REX ranks by noise; it takes no ranking or ranks")
        check_fields(self, positive=("episodes_per_noise",))
        if not self.noise or not all(0.0 <= e <= 1.0 for e in self.noise):
            raise UserError(f"{name}.noise: epsilons in [0, 1], at least one")


def episode_ranks(config: TREXConfig, demos: Dataset) -> np.ndarray:
    """One rank per demonstrated episode, higher is better (see :class:`TREXConfig`)."""
    trajs = demos.trajectories
    if config.ranking == "order":
        ranks = np.arange(len(trajs), dtype=np.float64)
    elif config.ranking == "given":
        if len(config.ranks) != len(trajs):
            raise UserError(
                f"ranks: {len(config.ranks)} numbers for {len(trajs)} demonstrated episodes; "
                "give one per episode"
            )
        ranks = np.asarray(config.ranks, dtype=np.float64)
    else:
        if any(t.rewards is None for t in trajs):
            raise UserError(
                "ranking = return: the demonstrations record no rewards; rank them with "
                "--set ranking=order (worst first) or ranking=given with ranks=..."
            )
        ranks = np.array([float(np.sum(np.asarray(t.rewards), dtype=np.float64)) for t in trajs])
    if len(np.unique(ranks)) < 2:
        raise UserError(
            f"T-REX needs episodes of at least two different ranks; the {len(trajs)} "
            f"demonstrated ones all rank {ranks[0] if len(ranks) else 'nothing'}"
        )
    return ranks


def ranked_pairs(
    trajectories: Sequence[Trajectory],
    ranks: np.ndarray,
    n: int,
    length: int,
    rng: np.random.Generator,
) -> tuple[Fragments, Fragments, np.ndarray]:
    """``n`` pairs of fragments from episodes of different rank, and which is better (1: a).

    Both fragments of a pair start at the same step of their episodes, padded past a terminal
    state with the absorbing state: each is the rest of its episode from that step (for
    ``length`` steps), so a better episode that lasts longer teaches that staying alive is
    worth more than its end, and one that ends sooner (a goal reached) the reverse. Fragments
    from different steps would let a better episode's end be compared with the middle of a
    worse one, and teach that an end is good where it is not. Which of the two is ``a`` is a
    coin's toss.
    """
    usable = [i for i, t in enumerate(trajectories) if starts(t, length) > 0]
    ranked = [(i, j) for i in usable for j in usable if ranks[i] < ranks[j]]
    if not ranked:
        raise UserError(
            f"no two episodes of different rank hold a fragment of {length} steps; make "
            "fragment_length smaller"
        )
    a: list[Fragments] = []
    b: list[Fragments] = []
    labels = np.zeros(n)
    for p, flip in zip(rng.integers(0, len(ranked), size=n), rng.random(n) < 0.5, strict=True):
        worse, better = (trajectories[k] for k in ranked[int(p)])
        step = int(rng.integers(0, min(starts(worse, length), starts(better, length))))
        frag_w, frag_b = fragment(worse, step, length), fragment(better, step, length)
        a.append(frag_b if flip else frag_w)
        b.append(frag_w if flip else frag_b)
        labels[len(a) - 1] = 1.0 if flip else 0.0
    return Fragments.concat(a), Fragments.concat(b), labels


def fit_ranking(
    trajectories: Sequence[Trajectory],
    ranks: np.ndarray,
    config: TREXConfig,
    observation_space: Any,
    action_space: Any,
    *,
    seed: int = 0,
) -> tuple[RewardEnsemble, float]:
    """The reward ensemble fitted to ``ranks``; and the share of held-out pairs it orders right.

    Each member is fitted to its own draw of ``pairs`` pairs; the accuracy is over a fresh draw
    of as many pairs, never trained on.
    """
    rng = np.random.default_rng(seed)
    generator = torch.Generator().manual_seed(seed)
    ensemble = RewardEnsemble(
        observation_space,
        action_space,
        members=config.ensemble,
        reads=config.reads,
        hidden_sizes=config.hidden_sizes,
        activation=config.activation,
        seed=seed,
    )
    ensemble.set_normalization(np.concatenate([t.obs for t in trajectories]))
    draws = [
        ranked_pairs(trajectories, ranks, config.pairs, config.fragment_length, rng)
        for _ in range(config.ensemble)
    ]
    for k, member in enumerate(ensemble.networks()):
        a, b, labels = draws[k]
        y = torch.from_numpy(labels).float()
        optimizer = torch.optim.Adam(member.parameters(), lr=config.learning_rate)
        for _ in range(config.epochs):
            order = torch.randperm(len(y), generator=generator).numpy()
            for start in range(0, len(y), config.batch_size):
                idx = order[start : start + config.batch_size]
                ra = network_returns(member, a.take(idx))
                rb = network_returns(member, b.take(idx))
                loss = preference_loss(ra, rb, y[idx])
                optimizer.zero_grad(set_to_none=True)
                loss.backward()  # type: ignore[no-untyped-call]
                optimizer.step()
    held_a, held_b, held = ranked_pairs(
        trajectories, ranks, config.pairs, config.fragment_length, rng
    )
    with torch.no_grad():
        p = ensemble.preference_probabilities(held_a, held_b).mean(0).numpy()
        ensemble.rescale(Fragments.concat([held_a, held_b]))
    return ensemble, float(((p > 0.5) == (held > 0.5)).mean())


def noise_rollouts(
    demos: Dataset,
    env_id: str,
    config: DREXConfig,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    seed: int = 0,
    progress: bool = False,
) -> tuple[list[Trajectory], np.ndarray, Policy]:
    """D-REX's ranked episodes: BC played at each noise level, then the demonstrations.

    Returns the episodes, their ranks (the demonstrations highest, then less noise above more)
    and the cloned policy.
    """
    meta = demos.metadata
    bc = BC(meta.observation_space, meta.action_space, config.bc, seed=seed)
    bc.fit(demos, progress=progress)
    trajectories: list[Trajectory] = []
    ranks: list[float] = []
    levels = sorted(set(config.noise), reverse=True)
    env = make_vec(env_id, 1, **dict(env_kwargs or {}))
    try:
        for rank, epsilon in enumerate(levels):
            played = collect(
                NoisyPolicy(bc.policy, epsilon, seed=seed + rank),
                env,
                n_episodes=config.episodes_per_noise,
                seed=seed * 1009 + rank,
            )
            trajectories += played
            ranks += [float(rank)] * len(played)
    finally:
        env.close()
    trajectories += list(demos.trajectories)
    ranks += [float(len(levels))] * len(demos.trajectories)
    return trajectories, np.asarray(ranks), bc.policy


@dataclass(frozen=True)
class TREXResult:
    """What :func:`trex` and :func:`drex` produce."""

    policy: Policy
    reward: EnsembleReward
    env_steps: int
    accuracy: float
    """Share of held-out pairs of ranked episodes the learned reward orders right."""
    train_s: float


def trex(
    env_id: str,
    demos: Dataset,
    total_steps: int,
    config: TREXConfig | None = None,
    *,
    learner: Learner | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    seed: int = 0,
    callback: Callback | None = None,
    log_dir: str | None = None,
    progress: bool = True,
) -> TREXResult:
    """T-REX (D-REX with a :class:`DREXConfig`) on ``demos``, its learner trained ``total_steps``."""
    start = time.perf_counter()
    config = config if config is not None else TREXConfig()
    meta = demos.metadata
    if isinstance(config, DREXConfig):
        trajectories, ranks, _ = noise_rollouts(
            demos, env_id, config, env_kwargs=env_kwargs, seed=seed, progress=progress
        )
    else:
        trajectories, ranks = list(demos.trajectories), episode_ranks(config, demos)
    ensemble, accuracy = fit_ranking(
        trajectories, ranks, config, meta.observation_space, meta.action_space, seed=seed
    )
    learner = learner or build_learner(config, seed, meta.observation_space, meta.action_space)
    policy = train_on_reward(
        EnsembleReward(ensemble, source=config.algo),
        env_id,
        learner,
        total_steps,
        env_kwargs=env_kwargs,
        callback=callback,
        log_dir=log_dir,
        progress=progress,
    )
    return TREXResult(
        policy=policy,
        reward=EnsembleReward(ensemble, source=config.algo),
        env_steps=learner.env_steps,
        accuracy=accuracy,
        train_s=time.perf_counter() - start,
    )


drex = trex
"""D-REX: :func:`trex` with a :class:`DREXConfig`."""


def _train(config: TREXConfig, task: Task) -> Trained:
    """The run contract's ``make(config, task)``."""
    result, learner = fit_on_task(trex, config, task)
    return Trained(
        policy=result.policy,
        reward=result.reward,
        env_steps=result.env_steps,
        figures={
            "learner": {"algo": learner.algo, **dataclasses.asdict(learner.config)},
            "ranking_accuracy": result.accuracy,
        },
        headline=f"ranking accuracy {result.accuracy:.2f}, {result.env_steps} env steps of "
        f"{learner.algo.upper()}",
    )


def _check(config: TREXConfig, env_id: str, demos: Any, env_kwargs: Mapping[str, Any]) -> None:
    """The ranking can be made from these demonstrations."""
    if isinstance(config, DREXConfig):
        check_bc(config.bc, demos.metadata)
    else:
        episode_ranks(config, demos)


_EXAMPLE_LEARNER = (
    "learner.n_envs=4",
    "learner.n_steps=32",
    "learner.batch_size=64",
    "learner.n_epochs=2",
)
register(
    TREXConfig,
    make=_train,
    summary="T-REX (Brown et al. 2019): a reward fitted to rankings of the demonstrated episodes "
    "(by return, by their order, or given), then an RL learner (PPO, or SAC for continuous "
    "actions) trained on it, which may beat the best demonstration; the reward lands in "
    "OUT/reward.",
    check=_check,
    learner=build_learner,
    learner_steps=default_steps,
    example=Example(
        env="CartPole-v1",
        expert="random",
        demos=4,
        steps=512,
        settings=("pairs=64", "fragment_length=5", *_EXAMPLE_LEARNER),
    ),
)
register(
    DREXConfig,
    make=_train,
    summary="D-REX (Brown et al. 2020): T-REX with rankings made by playing behaviour cloning "
    "of the demonstrations with more and more noise; no ranking needed.",
    check=_check,
    learner=build_learner,
    learner_steps=default_steps,
    example=Example(
        env="CartPole-v1",
        expert="scripted:cartpole",
        demos=1,
        steps=512,
        settings=(
            "pairs=64",
            "fragment_length=5",
            "episodes_per_noise=2",
            "noise=1.0,0.5",
            "bc.epochs=5",
            *_EXAMPLE_LEARNER,
        ),
    ),
)
