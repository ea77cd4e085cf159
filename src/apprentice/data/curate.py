"""Curating demonstration datasets: import, keep the successful episodes, summarise.

What the ``apprentice demos`` verbs other than ``collect`` call. Nothing is overwritten without
``overwrite``, and a save that fails leaves what was there untouched (:func:`save_dataset`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from apprentice.data.dataset import Dataset, dataset_path, load_dataset, save_dataset
from apprentice.data.npz import import_npz
from apprentice.envs import make
from apprentice.errors import UserError


def import_file(
    file: str | os.PathLike[str],
    env: str,
    out: str | os.PathLike[str],
    *,
    expert: str | None = None,
    overwrite: bool = False,
) -> tuple[Dataset, Path]:
    """Import a stable-baselines ExpertDataset ``.npz`` with ``env``'s spaces and save it."""
    make(env).close()  # an unknown env id fails here, before the file is read
    dataset = import_npz(file, env=env, expert=expert)
    return dataset, save_dataset(dataset, out, overwrite=overwrite)


def keep_successful(
    source: str,
    out: str | os.PathLike[str],
    *,
    won: bool = False,
    min_return: float | None = None,
    overwrite: bool = False,
) -> tuple[Dataset, Dataset, Path]:
    """The episodes of ``source`` that were won and/or returned ``min_return``, saved at ``out``.

    Returns the source dataset, the kept one and its folder.
    """
    if not won and min_return is None:
        raise UserError("demos filter: say what to keep, --won and/or --min-return R")
    data = load_dataset(source)
    if won and any(t.infos is None or "won" not in (t.infos[-1] if t.infos else {}) for t in data):
        raise UserError(
            f"{source}: some episodes have no `won` in their last info (record games with "
            "`apprentice play` or `demos collect --infos`); use --min-return instead"
        )
    if min_return is not None and any(t.rewards is None for t in data):
        raise UserError(f"{source}: some episodes have no rewards; --min-return cannot judge them")

    def keep(t: Any) -> bool:
        if won and not t.infos[-1]["won"]:
            return False
        return min_return is None or float(t.rewards.sum()) >= min_return

    kept = data.filter(keep)
    if not len(kept):
        raise UserError(f"{source}: no episode of {len(data)} passes the filter; nothing written")
    return data, kept, save_dataset(kept, out, overwrite=overwrite)


def describe_dataset(source: str) -> dict[str, Any]:
    """What ``demos info`` shows of a dataset: where it is, its spaces, episodes and returns."""
    data = load_dataset(source)
    meta = data.metadata
    lengths = [len(t) for t in data] or [0]
    stats = data.return_stats() or {}
    rows: dict[str, Any] = {
        "path": str(dataset_path(source)),
        "dataset id": meta.dataset_id,
        "environment": meta.env_id,
        "expert": meta.expert,
        "algorithm": meta.algorithm,
        "description": meta.description,
        "author": meta.author,
        "observation space": str(meta.observation_space),
        "action space": str(meta.action_space),
        "episodes": len(data),
        "steps": data.n_steps,
        "episode length (min/mean/max)": (
            f"{min(lengths)} / {sum(lengths) / len(lengths):.1f} / {max(lengths)}"
        ),
        "terminated / truncated": (
            f"{sum(t.terminated for t in data)} / {sum(t.truncated for t in data)}"
        ),
    }
    if stats:
        rows["return (mean ± std)"] = f"{stats['mean']:.2f} ± {stats['std']:.2f}"
        rows["return (min/median/max)"] = (
            f"{stats['min']:.2f} / {stats['median']:.2f} / {stats['max']:.2f}"
        )
    return rows
