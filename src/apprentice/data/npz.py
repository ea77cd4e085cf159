"""Import and export of the ``.npz`` layout of stable-baselines' ``ExpertDataset``.

That layout holds flat arrays ``obs``, ``actions``, ``rewards``, ``episode_starts`` (True at the
first step of each episode) and ``episode_returns`` (one per episode). It has no final
observations and does not tell termination from truncation. apprentice writes three more keys,
``final_obs``, ``terminated`` and ``truncated`` (one row per episode), which stable-baselines
ignores and which make an apprentice export round-trip exactly.

A file without those keys (e.g. recorded by stable-baselines' ``generate_expert_traj``) is imported
by turning the last recorded observation of each episode into its final observation: that step's
action and reward are dropped, and the import says how many steps that cost.
"""

from __future__ import annotations

import os
import warnings
import zipfile
import zlib
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from apprentice.data.dataset import Dataset, dtype_matches
from apprentice.data.types import Trajectory
from apprentice.envs import make
from apprentice.errors import DataError, Note, UserError

REQUIRED_KEYS = ("obs", "actions", "rewards", "episode_returns", "episode_starts")
EXTRA_KEYS = ("final_obs", "terminated", "truncated")


def export_npz(dataset: Dataset, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Write ``dataset`` in the ExpertDataset layout (plus apprentice's exact-round-trip keys)."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_suffix(path.suffix + ".npz")
    if path.exists() and not overwrite:
        raise UserError(
            f"{path}: already exists; choose another --out, or pass overwrite=True (--overwrite)"
        )
    if not dataset.trajectories:
        raise UserError("export_npz: the dataset has no trajectories")
    if any(t.rewards is None for t in dataset):
        raise UserError(
            "export_npz: the ExpertDataset layout needs rewards; some trajectories have none"
        )
    actions = np.concatenate([t.actions for t in dataset])
    if isinstance(dataset.metadata.action_space, spaces.Discrete):
        actions = actions.reshape(-1, 1)
    starts = np.concatenate([np.arange(len(t)) == 0 for t in dataset])
    arrays: dict[str, np.ndarray] = {
        "obs": np.concatenate([t.obs[:-1] for t in dataset]),
        "actions": actions,
        "rewards": np.concatenate([np.asarray(t.rewards) for t in dataset]),
        "episode_returns": dataset.returns(),
        "episode_starts": starts,
        "final_obs": np.stack([t.obs[-1] for t in dataset]),
        "terminated": np.array([t.terminated for t in dataset]),
        "truncated": np.array([t.truncated for t in dataset]),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial.npz")
    np.savez(tmp, **arrays)  # type: ignore[arg-type]
    tmp.replace(path)
    return path


def _as_space_dtype(values: np.ndarray, space: gym.Space[Any], path: Path, key: str) -> np.ndarray:
    """``values`` in the space's dtype (old files often hold float64); warns when that rounds."""
    if dtype_matches(values.dtype, space) or space.dtype is None:
        return values
    cast = values.astype(space.dtype)
    with np.errstate(invalid="ignore"):
        rounded = not np.array_equal(cast.astype(values.dtype), values, equal_nan=True)
    if rounded:
        warnings.warn(
            f"{path}: key {key!r} cast from {values.dtype} to the space's {space.dtype}, "
            "which rounds some values",
            Note,
            stacklevel=3,
        )
    return cast


def import_npz(
    path: str | os.PathLike[str],
    *,
    env: str | gym.Env[Any, Any] | None = None,
    observation_space: gym.Space[Any] | None = None,
    action_space: gym.Space[Any] | None = None,
    max_episode_steps: int | None = None,
    expert: str | None = None,
) -> Dataset:
    """Read an ExpertDataset ``.npz`` into a :class:`Dataset`.

    Args:
        path: the ``.npz`` file.
        env: env id or env giving the spaces (and ``max_episode_steps``); or give the spaces.
        observation_space: observation space, when no env is given.
        action_space: action space, when no env is given.
        max_episode_steps: for files without ``terminated``/``truncated``: an episode of exactly
            this many steps counts as truncated, any other as terminated. Defaults to the env's
            time limit; without one, every episode counts as terminated.
        expert: description of the demonstrator, stored in the metadata.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except FileNotFoundError as exc:
        raise UserError(f"{path}: no such file") from exc
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise DataError(
            f"{path}: not a readable .npz file ({exc}); give a file numpy.savez wrote, such as "
            "stable-baselines' ExpertDataset"
        ) from exc
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise DataError(
            f"{path}: missing key(s) {', '.join(missing)}; an ExpertDataset file holds "
            f"{', '.join(REQUIRED_KEYS)}"
        )
    env_id = None
    if env is not None:
        made = make(env) if isinstance(env, str) else env
        observation_space = observation_space or made.observation_space
        action_space = action_space or made.action_space
        spec = made.spec
        env_id = spec.id if spec is not None else None
        if max_episode_steps is None and spec is not None:
            max_episode_steps = spec.max_episode_steps
        if isinstance(env, str):
            made.close()
    if observation_space is None or action_space is None:
        raise UserError(f"{path}: give env (e.g. --env CartPole-v1), or both spaces, to import it")

    n = len(data["obs"])
    for key in ("actions", "rewards", "episode_starts"):
        if len(data[key]) != n:
            raise DataError(f"{path}: key {key!r} has {len(data[key])} rows, 'obs' has {n}")
    starts = np.asarray(data["episode_starts"]).astype(np.bool_).reshape(-1)
    if n == 0 or not starts[0]:
        raise DataError(f"{path}: key 'episode_starts' must be True at row 0 (first step)")
    actions = np.asarray(data["actions"])
    if isinstance(action_space, spaces.Discrete) and actions.ndim == 2 and actions.shape[1] == 1:
        actions = actions[:, 0]
    obs = np.asarray(data["obs"])
    if isinstance(observation_space, spaces.Discrete) and obs.ndim == 2 and obs.shape[1] == 1:
        obs = obs[:, 0]
    obs = _as_space_dtype(obs, observation_space, path, "obs")
    actions = _as_space_dtype(actions, action_space, path, "actions")
    final_obs = None
    if "final_obs" in data:
        final_obs = _as_space_dtype(
            np.asarray(data["final_obs"]), observation_space, path, "final_obs"
        )
    rewards = np.asarray(data["rewards"]).reshape(-1)
    bounds = [*np.flatnonzero(starts).tolist(), n]
    n_ep = len(bounds) - 1
    exact = final_obs is not None and all(k in data for k in EXTRA_KEYS)
    if exact:
        for key in EXTRA_KEYS:
            if len(data[key]) != n_ep:
                raise DataError(
                    f"{path}: key {key!r} has {len(data[key])} rows for {n_ep} episodes"
                )
    trajectories = []
    dropped_steps = 0
    dropped_episodes = 0
    for e in range(n_ep):
        lo, hi = bounds[e], bounds[e + 1]
        if exact:
            assert final_obs is not None
            trajectories.append(
                Trajectory(
                    obs=np.concatenate([obs[lo:hi], final_obs[e : e + 1]]),
                    actions=actions[lo:hi],
                    rewards=rewards[lo:hi],
                    terminated=bool(data["terminated"][e]),
                    truncated=bool(data["truncated"][e]),
                )
            )
            continue
        dropped_steps += 1
        if hi - lo < 2:
            dropped_episodes += 1
            continue
        truncated = max_episode_steps is not None and hi - lo == max_episode_steps
        trajectories.append(
            Trajectory(
                obs=obs[lo:hi],
                actions=actions[lo : hi - 1],
                rewards=rewards[lo : hi - 1],
                terminated=not truncated,
                truncated=truncated,
            )
        )
    if dropped_steps:
        warnings.warn(
            f"{path}: no final observations stored, so the last step of each episode became its "
            f"final observation ({dropped_steps} of {n} steps dropped"
            + (f", {dropped_episodes} one-step episodes dropped" if dropped_episodes else "")
            + ")",
            Note,
            stacklevel=2,
        )
    if not trajectories:
        raise DataError(f"{path}: no episode of two or more steps to import")
    return Dataset.from_trajectories(
        trajectories,
        observation_space=observation_space,
        action_space=action_space,
        env_id=env_id,
        expert=expert,
        algorithm="imported from ExpertDataset npz",
        extra={"imported_from": path.name, "exact": exact},
    )
