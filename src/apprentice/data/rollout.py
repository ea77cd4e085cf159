"""Collecting trajectories from a policy acting in a Gymnasium environment.

:func:`collect` steps a :class:`gymnasium.vector.VectorEnv` (a single :class:`gymnasium.Env` is
wrapped in a one-copy vector env) in batches: one policy call and one ``step`` per time step for all
copies. It supports all three of Gymnasium's autoreset modes (``NEXT_STEP``, ``SAME_STEP``,
``DISABLED``), reading the mode from ``env.metadata["autoreset_mode"]``, and always returns whole
episodes with their final observation and with ``terminated`` kept apart from ``truncated``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv

from apprentice.data.types import Trajectory
from apprentice.errors import UserError
from apprentice.progress import Progress


class SupportsAct(Protocol):
    """Anything that maps a batch of observations to a batch of actions."""

    def act(self, obs: Any, *, deterministic: bool = False) -> np.ndarray:
        """Actions for a batch of observations."""
        ...


def bind_to(policy: Any, env: VectorEnv | gym.Env[Any, Any]) -> None:
    """Give a policy that reads the simulator (``bind(env)``, e.g. pure pursuit) the env it drives."""
    bind = getattr(policy, "bind", None)
    if callable(bind):
        bind(env)


def _autoreset_mode(env: VectorEnv) -> AutoresetMode:
    mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
    if isinstance(mode, str):
        mode = AutoresetMode(mode)
    if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED):
        raise UserError(f"collect: unsupported autoreset mode {mode!r} of {env}")
    return AutoresetMode(mode)


def _split_info(info: Mapping[str, Any], i: int) -> dict[str, Any]:
    """The ``info`` dict of copy ``i`` from a vector env's batched info."""
    out: dict[str, Any] = {}
    if not info:
        return out
    for key, value in info.items():
        if key.startswith("_"):
            continue
        mask = info.get("_" + key)
        if mask is not None and not mask[i]:
            continue
        out[key] = _split_info(value, i) if isinstance(value, Mapping) else value[i]
    return out


def _frozen(array: np.ndarray) -> np.ndarray:
    """Mark a fresh array read-only, so ``Trajectory`` takes it without copying it again."""
    array.flags.writeable = False
    return array


class _History:
    """Per-step batches in growable arrays, kept until every copy's episode has moved past them.

    Row ``r`` holds absolute step ``offset + r`` for all copies, so an episode is one slice.
    """

    def __init__(self) -> None:
        self.offset = 0
        self.size = 0
        self.keep_from = 0
        self.buffers: list[np.ndarray] = []  # obs, actions, rewards
        self.infos: list[Mapping[str, Any] | None] = []

    def append(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        info: Mapping[str, Any] | None,
    ) -> None:
        batches = (np.asarray(obs), np.asarray(actions), np.asarray(rewards))
        if not self.buffers:
            self.buffers = [np.empty((64, *b.shape), dtype=b.dtype) for b in batches]
        elif self.size == len(self.buffers[0]):
            self._make_room()
        for buffer, batch in zip(self.buffers, batches, strict=True):
            buffer[self.size] = batch
        self.infos.append(info)
        self.size += 1

    def _make_room(self) -> None:
        drop = self.keep_from - self.offset
        live = self.size - drop
        capacity = len(self.buffers[0])
        if live <= capacity // 2:  # slide the live rows down
            for buffer in self.buffers:
                buffer[:live] = buffer[drop : self.size]
            del self.infos[:drop]
            self.offset += drop
            self.size = live
        else:  # grow
            grown = []
            for buffer in self.buffers:
                bigger = np.empty((2 * capacity, *buffer.shape[1:]), dtype=buffer.dtype)
                bigger[: self.size] = buffer[: self.size]
                grown.append(bigger)
            self.buffers = grown

    def episode(
        self,
        i: int,
        start: int,
        final_obs: np.ndarray,
        final_info: dict[str, Any] | None,
        terminated: bool,
        truncated: bool,
        record_infos: bool,
    ) -> Trajectory:
        lo = start - self.offset
        obs, actions, rewards = (b[lo : self.size, i] for b in self.buffers)
        infos = None
        if record_infos:
            infos = [_split_info(self.infos[s] or {}, i) for s in range(lo, self.size)]
            if final_info is not None:
                infos[-1] = final_info
        final = np.asarray(final_obs, dtype=obs.dtype)[None]
        return Trajectory(
            obs=_frozen(np.concatenate([obs, final])),
            actions=_frozen(actions.copy()),
            rewards=_frozen(rewards.copy()),
            terminated=terminated,
            truncated=truncated,
            infos=None if infos is None else tuple(infos),
        )


def collect(
    policy: SupportsAct,
    env: gym.Env[Any, Any] | VectorEnv,
    *,
    n_episodes: int | None = None,
    n_steps: int | None = None,
    seed: int | None = None,
    deterministic: bool = False,
    record_infos: bool = False,
    progress: bool = False,
) -> list[Trajectory]:
    """Roll out ``policy`` in ``env`` and return whole episodes.

    Args:
        policy: maps a batch of observations to a batch of actions (``act(obs, deterministic=)``).
            If it has a ``seed`` method it is called with ``seed`` (when sampling); if it has a
            ``bind`` method (it reads the simulator), it is called with the vector env.
        env: a vector env, or a single env (wrapped in a one-copy :class:`SyncVectorEnv`).
            The env is reset here and not closed.
        n_episodes: collect exactly this many episodes. Copy ``i`` of an ``N``-copy vector env
            contributes its first ``n_episodes // N`` (+1 for ``i < n_episodes % N``) episodes, so
            short episodes are not over-represented as they would be by taking the first to finish.
        n_steps: collect episodes until they hold at least this many steps in all; an episode
            still running then is dropped. Give exactly one of ``n_episodes`` and ``n_steps``.
        seed: seeds ``env.reset`` (copy ``i`` gets ``seed + i``) and, unless ``deterministic``,
            the policy's sampling.
        deterministic: passed to ``policy.act``.
        record_infos: keep each step's ``info`` dict in ``Trajectory.infos``.
        progress: show a progress bar.

    Returns:
        Trajectories in the order their episodes ended.
    """
    if (n_episodes is None) == (n_steps is None):
        raise UserError("collect: give exactly one of n_episodes and n_steps")
    target = n_episodes if n_episodes is not None else n_steps
    assert target is not None
    if target <= 0:
        name = "n_episodes" if n_episodes is not None else "n_steps"
        raise UserError(f"collect: {name} must be positive, got {target}")
    venv: VectorEnv
    if isinstance(env, VectorEnv):
        venv = env
    elif isinstance(env, gym.Env):
        single = env
        venv = SyncVectorEnv([lambda: single], autoreset_mode=AutoresetMode.NEXT_STEP)
    else:
        raise UserError(
            f"collect: env must be a gymnasium Env or VectorEnv, got {type(env).__name__}"
        )
    mode = _autoreset_mode(venv)
    num = venv.num_envs
    bind_to(policy, venv)
    for what, space in (
        ("observation", venv.single_observation_space),
        ("action", venv.single_action_space),
    ):
        if space.shape is None:
            raise UserError(
                f"collect: {type(space).__name__} {what} spaces are not supported; flatten them "
                "(gymnasium.wrappers.FlattenObservation / the vector version)"
            )

    if seed is not None and not deterministic and hasattr(policy, "seed"):
        policy.seed(
            seed
        )  # not when acting deterministically: a learner evaluated mid-run keeps its stream
    obs, _ = venv.reset(seed=seed)

    if n_episodes is not None:
        quota = np.full(num, n_episodes // num) + (np.arange(num) < n_episodes % num)
    else:
        quota = np.full(num, np.iinfo(np.int64).max)
    done_count = np.zeros(num, dtype=np.int64)
    start = np.zeros(num, dtype=np.int64)
    resetting = np.zeros(num, dtype=np.bool_)  # NEXT_STEP: this copy's next step is a reset
    history = _History()
    out: list[Trajectory] = []
    steps_done = 0
    t = 0
    with Progress(
        total=target,
        description="collecting",
        unit="episodes" if n_episodes else "steps",
        disable=not progress,
    ) as bar:
        while True:
            actions = np.asarray(policy.act(obs, deterministic=deterministic))
            next_obs, rewards, terminated, truncated, info = venv.step(actions)
            history.append(obs, actions, np.asarray(rewards), info if record_infos else None)
            ended = (np.asarray(terminated) | np.asarray(truncated)) & ~resetting
            for i in map(int, np.flatnonzero(ended)) if ended.any() else ():
                final_info = None
                final_obs = next_obs[i]
                if mode is AutoresetMode.SAME_STEP:
                    final_obs = info["final_obs"][i]
                    if record_infos:
                        final_info = _split_info(info.get("final_info", {}), i)
                if done_count[i] < quota[i]:
                    traj = history.episode(
                        i,
                        int(start[i]),
                        final_obs,
                        final_info,
                        bool(terminated[i]),
                        bool(truncated[i]),
                        record_infos,
                    )
                    out.append(traj)
                    steps_done += len(traj)
                    bar.advance(1 if n_episodes else len(traj))
                done_count[i] += 1
            if n_episodes is not None and np.all(done_count >= quota):
                break
            if n_steps is not None and steps_done >= n_steps:
                break
            t += 1
            if mode is AutoresetMode.NEXT_STEP:
                start[ended] = t + 1  # step t is the copy's reset: it records nothing
                resetting = ended
            else:
                start[ended] = t
                if mode is AutoresetMode.DISABLED and ended.any():
                    reset_obs, _ = venv.reset(options={"reset_mask": ended})
                    next_obs = np.where(
                        ended.reshape(-1, *([1] * (np.ndim(next_obs) - 1))), reset_obs, next_obs
                    )
            obs = next_obs
            history.keep_from = min(int(start.min()), t)
    return out
