"""Which vector env steps a task's copies fastest: one process (sync), or worker processes (async).

Where the simulator is the bottleneck (MuJoCo, Box2D, highway-env) and the machine has more
than one core, stepping the copies in worker processes uses every core
(:func:`worker_vector_env`: one process per core, each stepping a share of the copies); for a
cheap env the pipes cost more than the steps. :func:`fastest_vectorization`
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


def workers_for(n_envs: int) -> int:
    """Worker processes for ``n_envs`` copies: the most that split them evenly, at most the cores."""
    return max(k for k in range(1, min(cores(), n_envs) + 1) if n_envs % k == 0)


def make_vector(env_id: str, n_envs: int, mode: str, **kwargs: Any) -> Any:
    """``n_envs`` copies of ``env_id``: ``native``/``sync`` in this process, ``async`` in workers.

    ``async`` is :func:`worker_vector_env` with :func:`workers_for` processes (one process
    stepping them all when that is 1).
    """
    from functools import partial

    from apprentice.envs import make, make_vec

    if mode == "async" and workers_for(n_envs) > 1:
        return worker_vector_env([partial(make, env_id, **kwargs)] * n_envs, workers_for(n_envs))
    if mode == "native":
        return make_vec(env_id, n_envs, **kwargs)
    return make_vec(env_id, n_envs, vectorization_mode="sync", **kwargs)


def _vector_rate(env_id: str, n_envs: int, mode: str, seconds: float) -> float:
    vec = make_vector(env_id, n_envs, mode)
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

    ``auto`` keeps an env's own vectorized implementation, and one process for copies that do
    not split over several cores or an env cheaper than :data:`CHEAP_STEP_S` a step; otherwise
    it times both (about a second) and takes the faster.
    """
    import gymnasium as gym

    if mode not in MODES:
        raise UserError(f"--vectorize {mode!r}: give one of {', '.join(MODES)}")
    if mode != "auto":
        return Choice(mode, None, {})
    spec = gym.spec(env_id) if env_id in gym.registry else None
    if spec is not None and spec.vector_entry_point is not None:
        return Choice("native", None, {})
    if workers_for(n_envs) < 2:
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


def _chunk_class() -> type[Any]:
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    class Chunk(gym.Env):
        """A share of a task's copies stepped together in one worker process (``SyncVectorEnv``).

        To :class:`gymnasium.vector.AsyncVectorEnv` it is one env whose observation is the
        share's batch; its copies reset themselves (``NEXT_STEP``), and their rewards and flags
        travel in the info, so the worker never sees an episode end.
        """

        def __init__(self, env_fns: list[Any]) -> None:
            self.vec = SyncVectorEnv(env_fns, autoreset_mode=AutoresetMode.NEXT_STEP)
            self.observation_space = self.vec.observation_space
            self.action_space = self.vec.action_space
            self.metadata = dict(self.vec.metadata)

        def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
            obs, _ = self.vec.reset(seed=seed, options=options)
            return obs, {}

        def step(self, action: Any) -> Any:
            obs, reward, terminated, truncated, _ = self.vec.step(action)
            return obs, 0.0, False, False, {"r": reward, "term": terminated, "trunc": truncated}

        def close(self) -> None:
            self.vec.close()

    return Chunk


def _make_chunk(env_fns: list[Any]) -> Any:
    return _chunk_class()(env_fns)


def worker_vector_env(env_fns: list[Any], workers: int) -> Any:
    """``n`` copies of a task stepped by ``workers`` processes, each a share of the copies in turn.

    Built on :class:`gymnasium.vector.AsyncVectorEnv` (its processes, pipes, shared memory and
    error handling): each of its envs is a share of the copies, so a step costs one message per
    worker rather than one per copy, which is what makes processes pay off for simulators of
    tens of microseconds a step. Reset with ``seed`` seeds copy ``i`` with ``seed + i``, as a
    ``SyncVectorEnv`` does, so with the same actions both give the same episodes. Autoreset is
    ``NEXT_STEP``; the copies' own infos are not passed on (each step's info is empty).
    """
    from functools import partial

    from gymnasium.vector import AsyncVectorEnv, AutoresetMode, VectorEnv
    from gymnasium.vector.utils import batch_space

    n = len(env_fns)
    if workers < 1 or n % workers:
        raise UserError(f"{n} env copies do not split into {workers} equal worker shares")
    share = n // workers

    class WorkerVectorEnv(VectorEnv):
        def __init__(self) -> None:
            self.num_envs = n
            self.pool = AsyncVectorEnv(
                [
                    partial(_make_chunk, env_fns[i * share : (i + 1) * share])
                    for i in range(workers)
                ],
                autoreset_mode=AutoresetMode.NEXT_STEP,
            )
            probe = env_fns[0]()
            self.single_observation_space = probe.observation_space
            self.single_action_space = probe.action_space
            self.spec = probe.spec
            probe.close()
            self.observation_space = batch_space(self.single_observation_space, n)
            self.action_space = batch_space(self.single_action_space, n)
            self.metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

        def reset(self, *, seed: Any = None, options: Any = None) -> Any:
            seeds: list[int | None] | None = (
                None if seed is None else [int(seed) + i * share for i in range(workers)]
            )
            obs, _ = self.pool.reset(seed=seeds, options=options)
            return obs.reshape(n, *obs.shape[2:]), {}

        def step(self, actions: Any) -> Any:
            acts = np.asarray(actions)
            obs, _, _, _, info = self.pool.step(acts.reshape(workers, share, *acts.shape[1:]))
            return (
                obs.reshape(n, *obs.shape[2:]),
                np.asarray(info["r"], dtype=np.float64).reshape(n),
                np.asarray(info["term"], dtype=bool).reshape(n),
                np.asarray(info["trunc"], dtype=bool).reshape(n),
                {},
            )

        def close_extras(self, **kwargs: Any) -> None:
            self.pool.close()

    return WorkerVectorEnv()
