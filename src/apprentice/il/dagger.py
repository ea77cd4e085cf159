"""DAgger (Ross, Gordon & Bagnell 2011): data aggregation against compounding errors.

Behaviour cloning only sees the states the expert visits; once the learner drifts away from
them it has never been told what to do. DAgger lets the learner drive and asks the expert to
label the states it reaches:

1. round 0: ``pi_0`` = BC on the demonstrations ``D``;
2. round ``i = 1..N``: roll out the mixture that takes the expert's action with probability
   ``beta_i`` and ``pi_{i-1}``'s otherwise (per step), for ``steps_per_round`` env steps; the
   expert labels every visited state; ``D <- D + {(s, pi*(s))}``; ``pi_i`` = BC on all of ``D``.

``beta_i`` follows :func:`beta_at`. The expert is any :class:`~apprentice.nn.Policy`: an RL
policy, a scripted controller, or a person answering at the keyboard. The policy returned is the
last round's; each round's labeled data and policy can be saved (see
:mod:`apprentice.il.interactive`) so that an interrupted run continues where it stopped.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
from gymnasium.vector import VectorEnv

from apprentice.config import check_fields
from apprentice.data.dataset import Dataset, concatenate
from apprentice.errors import UserError
from apprentice.il.bc import BC, IMAGE_PRESET, BCConfig, BCReport
from apprentice.il.interactive import InteractiveResult, RoundCallback, register_rounds, run_rounds
from apprentice.nn.policy import Policy
from apprentice.nn.torch_policy import TorchPolicy
from apprentice.registry import Example, Kind
from apprentice.runlog import RunLog

BETA_SCHEDULES = ("constant", "linear", "exponential")


@dataclass(frozen=True, kw_only=True)
class DAggerConfig:
    """DAgger settings; ``bc`` is the behaviour cloning run in every round."""

    algo: ClassVar[str] = "dagger"
    kind: ClassVar[Kind] = "imitation"

    rounds: int = 4
    """Rounds of rollout, labeling and retraining after the initial BC."""

    steps_per_round: int = 2000
    """Env steps (over all copies) rolled out and labeled per round."""

    n_envs: int = 8
    """Environment copies stepped together (1 for a person labeling at the keyboard)."""

    beta_schedule: str = "constant"
    """How the expert's share of the executed actions changes per round: ``constant``
    (``beta_i = beta``), ``linear`` (``beta * (1 - i / rounds)``, reaching 0 in the last round)
    or ``exponential`` (``beta * beta_decay ** (i - 1)``, Ross et al.'s ``p^(i-1)``)."""

    beta: float = 0.0
    """The expert's share of the executed actions: every round's (``constant``), or the scale
    of the schedule (see ``beta_schedule``); 0, the default, lets the learner always drive."""

    beta_decay: float = 0.5
    """Per-round factor of the ``exponential`` schedule."""

    warm_start: bool = True
    """Each round continues training the previous round's policy (else it starts afresh)."""

    bc: BCConfig = field(default_factory=BCConfig)
    """Behaviour cloning settings of every round."""

    def __post_init__(self) -> None:
        check_fields(
            self, positive=("rounds", "steps_per_round", "n_envs"), unit=("beta", "beta_decay")
        )
        if self.beta_schedule not in BETA_SCHEDULES:
            raise UserError(
                f"DAggerConfig.beta_schedule: {self.beta_schedule!r} is not one of "
                f"{', '.join(BETA_SCHEDULES)}"
            )
        if not isinstance(self.bc, BCConfig):
            raise UserError(f"DAggerConfig.bc must be a BCConfig, got {type(self.bc).__name__}")


def beta_at(config: DAggerConfig, round_: int) -> float:
    """``beta_i`` of round ``round_`` (from 1), per ``config.beta_schedule``."""
    if config.beta_schedule == "constant":
        return config.beta
    if config.beta_schedule == "linear":
        return config.beta * max(0.0, 1.0 - round_ / config.rounds)
    return config.beta * config.beta_decay ** (round_ - 1)


def dagger(
    env: str | gym.Env[Any, Any] | VectorEnv,
    demos: Dataset,
    expert: Policy,
    config: DAggerConfig | None = None,
    *,
    seed: int = 0,
    folder: str | Path | None = None,
    callback: RoundCallback | None = None,
    log: RunLog | None = None,
    progress: bool = True,
) -> InteractiveResult:
    """Run DAgger from ``demos`` with ``expert`` labeling; see the module docstring.

    Args:
        env: an env id (``config.n_envs`` copies are made), an env or a vector env.
        demos: the initial demonstrations (round 0's BC data).
        expert: labels every visited state with its most likely action.
        config: settings; :class:`DAggerConfig` defaults when None.
        seed: seeds everything; round 0's BC is ``BC(..., seed=seed)``, round ``i`` draws from
            ``round_seed(seed, i)``.
        folder: save each round there; a folder holding an unfinished run of the same settings
            and demonstrations is continued after its last finished round.
        callback: called after each round with ``(round, policy, info)``.
        log: TensorBoard log for BC losses and per-round figures.
        progress: show a progress bar over rounds.
    """
    cfg = config or DAggerConfig()
    meta = demos.metadata

    def fit(
        index: int, data: Sequence[Dataset], trained: Sequence[TorchPolicy], rseed: int
    ) -> tuple[TorchPolicy, BCReport]:
        bc = BC(
            meta.observation_space,
            meta.action_space,
            cfg.bc,
            seed=seed if index == 0 else rseed,
            policy=trained[-1].copy() if trained and cfg.warm_start else None,
        )
        report = bc.fit(concatenate(data), log=log, log_step=index * cfg.bc.epochs, progress=False)
        return bc.policy, report

    return run_rounds(
        env,
        demos,
        expert,
        cfg,
        fit=fit,
        executed=lambda trained: trained[-1],
        beta=lambda index: beta_at(cfg, index),
        seed=seed,
        folder=folder,
        callback=callback,
        log=log,
        progress=progress,
    )


register_rounds(
    DAggerConfig,
    dagger,
    summary="DAgger (Ross et al. 2011): the learner drives, the expert labels the states it "
    "visits, all data is aggregated and the policy retrained each round.",
    presets={
        "lane-following": (
            "rounds=3",
            "steps_per_round=4000",
            "n_envs=4",
            *(f"bc.{item}" for item in IMAGE_PRESET),
        )
    },
    example=Example(
        env="CartPole-v1",
        expert="scripted:cartpole",
        demos=2,
        settings=("rounds=2", "steps_per_round=128", "n_envs=2", "bc.epochs=3"),
    ),
)
