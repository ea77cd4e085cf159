"""One result shape for every run: what ``train.json`` holds and what the CLI prints."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from gymnasium.vector import VectorEnv

from apprentice.eval import References, evaluate, measure_references, normalized_score
from apprentice.nn.policy import Policy


@dataclass(frozen=True, kw_only=True)
class Evaluation:
    """The final evaluation of a run's policy (most likely actions)."""

    episodes: int
    mean_return: float
    std_return: float
    normalized: float | None = None
    """Expert-normalized score ``(R - R_random) / (R_expert - R_random)``, when an expert was
    there to measure against."""
    references: dict[str, float] | None = None
    """The random policy's and the expert's mean returns the score is measured from."""
    deterministic: bool = True


@dataclass(frozen=True, kw_only=True)
class RunResult:
    """What a run did, with the same names whatever the algorithm (``train.json``)."""

    algo: str
    kind: str
    """learner (expert training), imitation or reward (see :mod:`apprentice.registry`)."""
    env_id: str
    seed: int
    config: dict[str, Any]
    """The algorithm's settings."""
    env_steps: int
    """Env steps the training took (0 for offline algorithms such as BC)."""
    train_s: float
    """Wall time of the training (evaluation not included)."""
    eval: Evaluation
    headline: str
    """What the training did, in one phrase ("12 epochs", "3 rounds, 6000 env steps", ...)."""
    policy: str
    """The policy folder."""
    reward: str | None = None
    """The learned reward folder (or, for an expert trained on one, that reward)."""
    figures: Mapping[str, Any] = field(default_factory=dict)
    """The algorithm's own figures (per round, per iteration, its learner's settings, ...)."""
    demos: dict[str, Any] | None = None
    """The demonstrations: path, episodes, steps and a fingerprint."""
    expert: str | None = None
    """The expert that labeled states or set the normalized score."""
    log_dir: str | None = None
    """The TensorBoard folder of the run."""
    start_eval: Evaluation | None = None
    """The policy the training started from (a BC warm start), evaluated as the final one."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict."""
        return dataclasses.asdict(self)

    def summary(self) -> str:
        """The line the CLI prints when the run ends."""
        ev = self.eval
        norm = "" if ev.normalized is None else f", normalized {ev.normalized:.3f}"
        reward = "" if self.reward is None else f"; reward in {self.reward}"
        start = self.start_eval
        if start is not None:
            was = "" if start.normalized is None else f", normalized {start.normalized:.3f}"
            reward += f"; its BC start scored {start.mean_return:.2f}{was}"
        return (
            f"{self.algo} on {self.env_id}: {self.headline} in {self.train_s:.1f} s; mean "
            f"return {ev.mean_return:.2f} ± {ev.std_return:.2f} over {ev.episodes} episodes"
            f"{norm}; policy in {self.policy}{reward}"
        )


def final_evaluation(
    policy: Policy,
    env: VectorEnv,
    episodes: int,
    *,
    seed: int,
    expert: Policy | None = None,
    progress: bool = False,
) -> Evaluation:
    """Evaluate ``policy`` (most likely actions) over ``episodes`` episodes seeded ``seed``.

    With an ``expert``, the random policy's and the expert's mean returns over the same
    episodes are measured too and the score normalized by them (unless they are equal).
    """
    learned = evaluate(policy, env, episodes, seed=seed, deterministic=True, progress=progress)
    refs: References | None = None
    if expert is not None:
        refs = measure_references(env, expert, episodes, seed=seed, deterministic=True)
        if refs.expert == refs.random:
            refs = None
    return Evaluation(
        episodes=learned.n_episodes,
        mean_return=learned.mean_return,
        std_return=learned.std_return,
        normalized=None if refs is None else normalized_score(learned.mean_return, refs),
        references=None if refs is None else dataclasses.asdict(refs),
    )
