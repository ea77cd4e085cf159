"""Which vector env steps a task's copies fastest: one process (sync) or one per copy (async).

Where the simulator is the bottleneck (MuJoCo, Box2D, highway-env) and the machine has more
than one core, stepping the copies in worker processes (:class:`gymnasium.vector.AsyncVectorEnv`)
uses every core; for a cheap env the pipes cost more than the steps. :func:`fastest_vectorization`
decides by measuring both on the task itself. :func:`raw_steps_per_second` gives the simulator's
own speed, one env on one core, from which a run's share of the machine's limit
(``cores x raw steps/s``) is computed.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from apprentice.errors import UserError

MODES = ("auto", "sync", "async")
"""Values of ``--vectorize``."""
CHEAP_STEP_S = 20e-6
"""An env stepping faster than this (50,000 steps/s) stays in one process without measuring."""


@dataclass(frozen=True)
class Choice:
    """The vectorization chosen and what it was chosen from."""

    mode: str
    """``sync``, ``async`` or ``native`` (the env's own vectorized implementation)."""
    raw_steps_per_second: float | None
    """One env's steps/s on one core (None when not measured)."""
    measured: dict[str, float]
    """Vector steps/s of each mode tried (empty when nothing was compared)."""


def cores() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def raw_steps_per_second(env_id: str, seconds: float = 0.3, **kwargs: Any) -> float:
    """Steps/s of one copy of ``env_id`` under uniformly random actions (resets included)."""
    from apprentice.envs import make

    env = make(env_id, **kwargs)
    try:
        env.reset(seed=0)
        env.action_space.seed(0)
        actions = [env.action_space.sample() for _ in range(64)]
        n, start = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - start) < seconds or n < 20:
            _, _, term, trunc, _ = env.step(actions[n % 64])
            n += 1
            if term or trunc:
                env.reset()
        return n / elapsed
    finally:
        env.close()


def _vector_rate(env_id: str, n_envs: int, mode: str, seconds: float) -> float:
    from apprentice.envs import make_vec

    vec = make_vec(env_id, n_envs, vectorization_mode=mode)
    try:
        vec.reset(seed=0)
        vec.action_space.seed(0)
        actions = [vec.action_space.sample() for _ in range(16)]
        for i in range(3):  # the workers' first steps include their start-up
            vec.step(actions[i])
        n, start = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - start) < seconds or n < 5:
            vec.step(actions[n % 16])
            n += 1
        return n * n_envs / elapsed
    finally:
        vec.close()


def fastest_vectorization(env_id: str, n_envs: int, mode: str = "auto") -> Choice:
    """The vectorization of ``n_envs`` copies of ``env_id``: ``mode``, or the faster when ``auto``.

    ``auto`` keeps an env's own vectorized implementation, and one process for a single copy,
    a single core or an env cheaper than :data:`CHEAP_STEP_S` a step; otherwise it times both
    (about a second) and takes the faster.
    """
    import gymnasium as gym

    if mode not in MODES:
        raise UserError(f"--vectorize {mode!r}: give one of {', '.join(MODES)}")
    if mode != "auto":
        return Choice(mode, None, {})
    spec = gym.spec(env_id) if env_id in gym.registry else None
    if spec is not None and spec.vector_entry_point is not None:
        return Choice("native", None, {})
    if n_envs < 2 or cores() < 2:
        return Choice("sync", None, {})
    raw = raw_steps_per_second(env_id, 0.2)
    if 1.0 / raw < CHEAP_STEP_S:
        return Choice("sync", raw, {})
    measured = {m: _vector_rate(env_id, n_envs, m, 0.4) for m in ("sync", "async")}
    best = max(measured, key=lambda m: measured[m])
    return Choice(best, raw, measured)


def limit_fraction(steps_per_second: float, raw: float, n_cores: int | None = None) -> float:
    """A run's env steps/s as a share of the machine's limit, ``cores x raw steps/s``."""
    return (
        float(steps_per_second / (max(1, n_cores or cores()) * raw)) if raw > 0 else float(np.nan)
    )
