"""Policy aggregation, SMILe-style (Ross & Bagnell 2010; SEARN, Daume et al. 2009).

Where DAgger aggregates data, policy aggregation aggregates policies (the Duckietown thesis, section 2.2):

1. round 0: ``pi_0`` = BC on the demonstrations;
2. round ``m = 1..N``: roll out ``pi_{m-1}`` for ``steps_per_round`` env steps; the expert labels
   every visited state; ``pi'_m`` = BC on *this round's* labeled states only; the executed policy
   becomes the mixture ``pi_m = beta * pi'_m + (1 - beta) * pi_{m-1}``.

After ``N`` rounds ``pi_N`` weighs ``pi_0`` by ``(1 - beta)^N`` and ``pi'_m`` by
``beta (1 - beta)^(N - m)``; it is a :class:`~apprentice.nn.mixture.MixturePolicy` that saves
and loads like any policy. One departure from SMILe: there ``pi_0`` is the expert itself, whose
share is removed (and the rest renormalised) at the end; here ``pi_0`` is BC on the
demonstrations, so the executed policy never needs the expert and nothing has to be removed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
from gymnasium.vector import VectorEnv

from apprentice.config import check_fields
from apprentice.data.dataset import Dataset
from apprentice.errors import UserError
from apprentice.il.bc import BC, BCConfig, BCReport
from apprentice.il.interactive import InteractiveResult, RoundCallback, register_rounds, run_rounds
from apprentice.nn.mixture import MixturePolicy
from apprentice.nn.policy import Policy
from apprentice.nn.torch_policy import TorchPolicy
from apprentice.registry import Example, Kind
from apprentice.runlog import RunLog


@dataclass(frozen=True, kw_only=True)
class SMILeConfig:
    """Policy aggregation settings; ``bc`` trains each round's policy."""

    algo: ClassVar[str] = "smile"
    kind: ClassVar[Kind] = "imitation"

    rounds: int = 4
    """Rounds of rollout, labeling, training and blending after the initial BC."""

    steps_per_round: int = 2000
    """Env steps (over all copies) rolled out and labeled per round."""

    n_envs: int = 8
    """Environment copies stepped together."""

    beta: float = 0.5
    """Weight of each round's new policy in the blend ``beta pi'_m + (1 - beta) pi_{m-1}``."""

    bc: BCConfig = field(default_factory=BCConfig)
    """Behaviour cloning settings of every round."""

    def __post_init__(self) -> None:
        check_fields(self, positive=("rounds", "steps_per_round", "n_envs"), unit=("beta",))
        if not 0.0 < self.beta <= 1.0:
            raise UserError(f"SMILeConfig.beta must be in (0, 1], got {self.beta}")
        if not isinstance(self.bc, BCConfig):
            raise UserError(f"SMILeConfig.bc must be a BCConfig, got {type(self.bc).__name__}")


def mixture_weights(beta: float, rounds: int) -> list[float]:
    """Weights of ``pi_0, pi'_1, ..., pi'_rounds`` in ``pi_rounds``; they sum to one."""
    return [(1 - beta) ** rounds] + [
        beta * (1 - beta) ** (rounds - m) for m in range(1, rounds + 1)
    ]


def smile(
    env: str | gym.Env[Any, Any] | VectorEnv,
    demos: Dataset,
    expert: Policy,
    config: SMILeConfig | None = None,
    *,
    seed: int = 0,
    folder: str | Path | None = None,
    callback: RoundCallback | None = None,
    log: RunLog | None = None,
    progress: bool = True,
) -> InteractiveResult:
    """Run policy aggregation from ``demos`` with ``expert`` labeling; see the module docstring.

    The arguments are :func:`~apprentice.il.dagger.dagger`'s. The result's ``policy`` is the
    mixture; ``trained`` holds its components.
    """
    cfg = config or SMILeConfig()
    meta = demos.metadata

    def fit(
        index: int, data: Sequence[Dataset], trained: Sequence[TorchPolicy], rseed: int
    ) -> tuple[TorchPolicy, BCReport]:
        bc = BC(
            meta.observation_space, meta.action_space, cfg.bc, seed=seed if index == 0 else rseed
        )
        report = bc.fit(data[index], log=log, log_step=index * cfg.bc.epochs, progress=False)
        return bc.policy, report

    def executed(trained: Sequence[TorchPolicy]) -> Policy:
        return MixturePolicy(trained, mixture_weights(cfg.beta, len(trained) - 1), seed=seed)

    return run_rounds(
        env,
        demos,
        expert,
        cfg,
        fit=fit,
        executed=executed,
        beta=lambda index: 0.0,
        seed=seed,
        folder=folder,
        callback=callback,
        log=log,
        progress=progress,
    )


register_rounds(
    SMILeConfig,
    smile,
    summary="Policy aggregation (SMILe, Ross & Bagnell 2010): each round's policy is trained on "
    "that round's labels and blended into a mixture with the previous ones.",
    example=Example(
        env="CartPole-v1",
        expert="scripted:cartpole",
        demos=2,
        settings=("rounds=2", "steps_per_round=128", "n_envs=2", "bc.epochs=3"),
    ),
)
