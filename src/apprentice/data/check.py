"""A validator for demonstration datasets on disk, for people: it reports every problem it finds.

It reads the HDF5 file directly rather than through :class:`~apprentice.data.Trajectory`, so a
broken dataset is described in full instead of stopping at the first error.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from apprentice.data.dataset import dataset_path, metadata_from_raw, read_metadata
from apprentice.data.values import nonfinite, outside, steps_text
from apprentice.errors import DataError

_FIELDS = ("observations", "actions", "rewards", "terminations", "truncations")


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a dataset."""

    where: str
    """``metadata``, ``file`` or ``episode N``."""

    field: str
    """The field at fault (``observations``, ``actions``, ``action_space``...)."""

    message: str
    """What is wrong, with the numbers."""

    def __str__(self) -> str:
        return f"{self.where}: {self.field}: {self.message}"


def _check_values(
    where: str, name: str, values: np.ndarray, space: spaces.Space[Any], problems: list[Problem]
) -> None:
    shape = tuple(space.shape or ())
    if values.shape[1:] != shape:
        problems.append(
            Problem(where, name, f"shape {values.shape}, expected (steps, *{shape}) from {space}")
        )
        return
    if space.dtype is not None and values.dtype != space.dtype:
        same_kind = np.issubdtype(values.dtype, np.integer) and np.issubdtype(
            space.dtype, np.integer
        )
        if not same_kind:
            problems.append(
                Problem(where, name, f"dtype {values.dtype}, the space says {space.dtype}")
            )
    bad = nonfinite(values)
    if bad is not None and bad.any():
        problems.append(Problem(where, name, f"NaN or inf in {steps_text(bad)}"))
        values = np.where(bad, 0, values)
    out = outside(space, values)
    if out is not None and out.any():
        problems.append(Problem(where, name, f"outside {space} in {steps_text(out)}"))


def check_dataset(id_or_path: str | os.PathLike[str]) -> list[Problem]:
    """Every problem found in a dataset; an empty list means it is sound.

    Checks: metadata and spaces readable; episode count; per episode, the five fields present and
    of matching lengths, not empty, the final observation present, shapes and dtypes matching the
    spaces, no NaN/inf, observations and actions inside their spaces, terminal flags only on the
    last step (both may be set there, as Gymnasium allows: a terminal state at the time limit).

    Raises:
        UserError: when ``id_or_path`` is not a dataset at all.
    """
    import h5py

    folder = dataset_path(id_or_path)
    problems: list[Problem] = []
    try:
        raw = read_metadata(folder)
        meta = metadata_from_raw(raw, folder / "data" / "metadata.json")
    except DataError as exc:
        return [Problem("metadata", "metadata.json", str(exc))]
    file = folder / "data" / "main_data.hdf5"
    try:
        h5 = h5py.File(file, "r")
    except OSError as exc:
        return [Problem("file", file.name, f"cannot open {file} ({exc})")]
    with h5:
        names = sorted((k for k in h5 if k.startswith("episode_")), key=lambda k: int(k[8:]))
        declared = raw.get("total_episodes")
        if declared is not None and declared != len(names):
            problems.append(
                Problem(
                    "metadata", "total_episodes", f"says {declared}, the file holds {len(names)}"
                )
            )
        if not names:
            problems.append(Problem("file", file.name, "holds no episodes"))
        for name in names:
            _check_episode(f"episode {name[8:]}", h5[name], meta, problems)
    return problems


def _check_episode(where: str, group: Any, meta: Any, problems: list[Problem]) -> None:
    import h5py

    data: dict[str, np.ndarray] = {}
    for name in _FIELDS:
        item = group.get(name)
        if not isinstance(item, h5py.Dataset):
            problems.append(Problem(where, name, "missing"))
            continue
        value = np.asarray(item[()])
        if value.ndim == 0:
            problems.append(Problem(where, name, "a single value, expected one row per step"))
            continue
        data[name] = value
    actions = data.get("actions")
    obs = data.get("observations")
    if actions is not None and len(actions) == 0:
        problems.append(Problem(where, "actions", "empty episode (no steps)"))
        return
    if actions is not None:
        _check_values(where, "actions", actions, meta.action_space, problems)
    if obs is not None:
        _check_values(where, "observations", obs, meta.observation_space, problems)
    if actions is None:
        return
    n = len(actions)
    if obs is not None:
        if len(obs) == n:
            problems.append(
                Problem(
                    where, "observations", f"{n} for {n} actions: the final observation is missing"
                )
            )
        elif len(obs) != n + 1:
            problems.append(
                Problem(where, "observations", f"{len(obs)} for {n} actions, expected {n + 1}")
            )
    rewards = data.get("rewards")
    if rewards is not None:
        if rewards.shape != (n,):
            problems.append(Problem(where, "rewards", f"shape {rewards.shape}, expected ({n},)"))
        elif (bad := nonfinite(rewards)) is not None and bad.any():
            problems.append(Problem(where, "rewards", f"NaN or inf in {steps_text(bad)}"))
    flags = {k: data[k] for k in ("terminations", "truncations") if k in data}
    for name, values in flags.items():
        if values.shape != (n,):
            problems.append(Problem(where, name, f"shape {values.shape}, expected ({n},)"))
        elif values[:-1].astype(bool).any():
            problems.append(
                Problem(
                    where,
                    name,
                    f"True before the last step, in {steps_text(values[:-1].astype(bool))}",
                )
            )
