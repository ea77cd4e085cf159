"""Budgets a person can plan with: stop on the wall clock, stop at a score, say how long it takes.

A :class:`Budget` is given to a run that has an RL learner in the loop (``apprentice expert
train``, and ``apprentice train`` of GAIL, AIRL, DAC, SQIL or IQ-Learn); its :class:`Watch` is
the learner's callback:

- ``time_s`` (``--time 30m``) ends training at the first update past that wall time;
- ``target`` (``--target R``) evaluates the policy (most likely actions, ``eval_episodes``
  episodes on the env's own reward) every ``eval_every`` env steps and ends training once the
  mean return reaches ``R`` (with ``stop_at_target`` False, a benchmark's, it trains on and the
  evaluations say when ``R`` was first reached);
- after the first ``ESTIMATE_AFTER_S`` seconds it prints a note with the run's expected wall
  time, from the env steps/s of the seconds since ``ESTIMATE_FROM_S`` (past the start-up, and
  past the random steps of an off-policy learner, when they are that short).

Either way the run ends as a finished one does (policy, checkpoint, final evaluation), and
``train.json`` says why it stopped and when.
"""

from __future__ import annotations

import math
import re
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from gymnasium.vector import VectorEnv

from apprentice.errors import Note, UserError
from apprentice.eval import evaluate
from apprentice.rl.learner import Learner

ESTIMATE_FROM_S = 10.0
"""Seconds into training where the speed behind the expected wall time is first read."""
ESTIMATE_AFTER_S = 30.0
"""Seconds into training where the expected wall time is printed (runs at least twice as long)."""
_UNITS = {"s": 1.0, "m": 60.0, "h": 3600.0}
_DURATION = re.compile(
    r"^(?:(?P<h>\d+(?:\.\d+)?)h)?(?:(?P<m>\d+(?:\.\d+)?)m)?(?:(?P<s>\d+(?:\.\d+)?)s)?$"
)


def parse_duration(text: str, name: str = "--time") -> float:
    """Seconds of ``90``, ``90s``, ``30m``, ``1.5h`` or ``1h30m``; a :class:`UserError` otherwise."""
    value = text.strip().lower()
    try:
        seconds = float(value)
    except ValueError:
        match = _DURATION.match(value)
        if not value or match is None:
            raise UserError(
                f"{name} {text!r}: give a wall time such as 90s, 30m, 1.5h or 1h30m"
            ) from None
        seconds = sum(float(v) * _UNITS[k] for k, v in match.groupdict().items() if v)
    if not math.isfinite(seconds) or seconds <= 0:
        raise UserError(f"{name} {text!r}: give a positive wall time, such as 30m")
    return seconds


def format_duration(seconds: float) -> str:
    """``45 s``, ``12.5 min`` or ``3.2 h``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


@dataclass(frozen=True, kw_only=True)
class Budget:
    """When a run stops besides its env-step budget."""

    time_s: float | None = None
    """Wall-clock seconds of training (None: no limit)."""
    target: float | None = None
    """Mean return that ends training when a periodic evaluation reaches it (None: none)."""
    eval_every: int = 10_000
    """Env steps between the evaluations of ``target``."""
    eval_episodes: int = 10
    """Episodes of each of those evaluations."""
    stop_at_target: bool = True
    """Whether reaching ``target`` ends training (False: the evaluations go on to the end of the
    budget, recording when the target was first reached)."""
    estimate: bool = True
    """Print the expected wall time after the first seconds."""

    def __post_init__(self) -> None:
        if self.time_s is not None and not self.time_s > 0:
            raise UserError(f"--time: give a positive wall time, got {self.time_s} s")
        if self.target is not None and not math.isfinite(self.target):
            raise UserError(f"--target: give a finite return, got {self.target}")
        if self.eval_every < 1 or self.eval_episodes < 1:
            raise UserError("--eval-every and the target's episodes must be at least 1")

    @property
    def active(self) -> bool:
        """Whether it stops anything besides the step budget."""
        return self.time_s is not None or self.target is not None


@dataclass
class Watch:
    """The learner callback of a :class:`Budget`; ``figures()`` says what happened.

    Args:
        budget: the limits.
        total_steps: the learner's env steps when the run's budget is spent.
        eval_env: where the target's evaluations run (made on first use when a factory).
        seed: seeds those evaluations.
        then: a further callback (checkpoints); its False also stops training.
    """

    budget: Budget
    total_steps: int
    eval_env: VectorEnv | Callable[[], VectorEnv] | None = None
    seed: int = 0
    then: Callable[[Learner, dict[str, float]], bool | None] | None = None
    stopped: str = "budget"
    """``budget``, ``time`` or ``target``."""
    evaluations: list[dict[str, float]] = field(default_factory=list)
    """``{"env_steps", "train_s", "eval_s", "mean_return"}`` of every target evaluation:
    ``train_s`` is the clock when it began, ``eval_s`` the seconds of the evaluations before it."""
    eval_s: float = 0.0
    """Seconds of the target's evaluations so far (part of the clock)."""
    expected_s: float | None = None
    """The expected wall time printed (None until then)."""
    _t0: float | None = field(default=None, init=False, repr=False)
    _first: tuple[float, int] | None = field(default=None, init=False, repr=False)
    _next_eval: int | None = field(default=None, init=False, repr=False)

    def start(self, env_steps: int) -> None:
        """Start the clock (else the first update starts it) at the learner's ``env_steps``."""
        self._t0 = time.perf_counter()
        self._next_eval = env_steps + self.budget.eval_every

    def __call__(self, learner: Learner, metrics: Mapping[str, float]) -> bool | None:
        """Check the clock and the target after an update; False stops ``learn``."""
        if self._t0 is None:
            self.start(learner.env_steps)
        assert self._t0 is not None
        elapsed = time.perf_counter() - self._t0
        if self.then is not None and self.then(learner, dict(metrics)) is False:
            return False
        self._estimate(learner, elapsed)
        b = self.budget
        if b.time_s is not None and elapsed >= b.time_s:
            self.stopped = "time"
            return False
        assert self._next_eval is not None
        if b.target is not None and learner.env_steps >= self._next_eval:
            self._next_eval = learner.env_steps + b.eval_every
            began = time.perf_counter()
            result = evaluate(
                learner.policy,
                self._env(),
                b.eval_episodes,
                seed=self.seed,
                deterministic=True,
            )
            self.evaluations.append(
                {
                    "env_steps": float(learner.env_steps),
                    "train_s": elapsed,
                    "eval_s": self.eval_s,
                    "mean_return": result.mean_return,
                }
            )
            self.eval_s += time.perf_counter() - began
            if result.mean_return >= b.target and b.stop_at_target:
                self.stopped = "target"
                return False
        return None

    def _env(self) -> VectorEnv:
        if self.eval_env is None:
            raise UserError("--target needs an environment to evaluate the policy in")
        if not isinstance(self.eval_env, VectorEnv):
            self.eval_env = self.eval_env()
        return self.eval_env

    def _estimate(self, learner: Learner, elapsed: float) -> None:
        if not self.budget.estimate or self.expected_s is not None:
            return
        if self._first is None:
            if elapsed >= ESTIMATE_FROM_S:
                self._first = (elapsed, learner.env_steps)
            return
        t1, s1 = self._first
        if elapsed < ESTIMATE_AFTER_S or learner.env_steps <= s1:
            return
        speed = (learner.env_steps - s1) / (elapsed - t1)
        left = max(0, self.total_steps - learner.env_steps)
        self.expected_s = elapsed + left / speed
        line = (
            f"expected wall time {format_duration(self.expected_s)} for "
            f"{self.total_steps - self._start_steps(learner):,} env steps ({speed:,.0f} steps/s "
            f"over the last {elapsed - t1:.0f} s)"
        )
        if self.budget.time_s is not None and self.expected_s > self.budget.time_s:
            line += f"; --time stops it at {format_duration(self.budget.time_s)}"
        warnings.warn(Note(line), stacklevel=2)

    def _start_steps(self, learner: Learner) -> int:
        span = learner.span
        return span[0] if span is not None else 0

    def figures(self) -> dict[str, Any]:
        """What ``train.json`` records: why training stopped, the limits and the evaluations."""
        out: dict[str, Any] = {"stopped": self.stopped}
        if self.budget.time_s is not None:
            out["time_limit_s"] = self.budget.time_s
        if self.budget.target is not None:
            out["target"] = self.budget.target
            out["target_evaluations"] = self.evaluations
            out["eval_s"] = self.eval_s
        if self.expected_s is not None:
            out["expected_train_s"] = self.expected_s
        return out

    def close(self) -> None:
        """Close an evaluation env this watch made."""
        if isinstance(self.eval_env, VectorEnv):
            self.eval_env.close()


def stop_text(watch: Watch) -> str:
    """What the run's headline adds when the budget stopped training early (else nothing)."""
    b = watch.budget
    if watch.stopped == "time" and b.time_s is not None:
        return f", stopped by --time {format_duration(b.time_s)}"
    if watch.stopped == "target" and watch.evaluations:
        last = watch.evaluations[-1]
        return (
            f", stopped at --target {b.target:g} (mean return {last['mean_return']:.4g} at "
            f"{int(last['env_steps']):,} steps, {format_duration(last['train_s'])})"
        )
    return ""
