"""Recording an expert's episodes as a dataset: what ``apprentice demos collect`` calls.

Nothing is overwritten without ``overwrite``, and a save that fails leaves what was there
untouched (:func:`~apprentice.data.save_dataset`).
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from apprentice.data import Dataset, collect, save_dataset
from apprentice.data.dataset import save_target
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.experts import resolve_expert
from apprentice.rewards.features import FeatureReward, env_features


@dataclass(frozen=True, kw_only=True)
class Recording:
    """What ``apprentice demos collect`` records."""

    env: str
    """Gymnasium environment id."""
    expert: str
    """A policy or run folder, ``random``, ``scripted:NAME``."""
    episodes: int = 10
    """Episodes to record."""
    n_envs: int = 8
    """Env copies stepped together."""
    seed: int = 0
    """Seed of the episodes and the expert's sampling."""
    deterministic: bool = False
    """The expert takes its most likely action."""
    infos: bool = False
    """Keep every step's info dict."""
    features: str | None = None
    """Record these features of each state reached in the infos (for feature MaxEnt IRL):
    ``driving`` (highway-env's) or ``package.module:function``; implies ``infos``."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the environment."""
    description: str | None = None
    """Free text stored in the metadata."""
    author: str | None = None
    """Who made the dataset."""


def record(
    recording: Recording,
    out: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    progress: bool = True,
) -> tuple[Dataset, Path]:
    """Record ``recording.expert``'s episodes and save them at ``out``; the dataset and its folder."""
    folder, _ = save_target(out)
    if folder.exists() and not overwrite:
        raise UserError(f"{folder}: already exists; choose another --out, or pass --overwrite")
    kwargs = dict(recording.env_kwargs)
    infos = recording.infos
    if recording.features is not None:
        phi = env_features(recording.features)
        kwargs["wrappers"] = [functools.partial(FeatureReward, features=phi)]
        kwargs.setdefault("vectorization_mode", "sync")
        infos = True
    venv = make_vec(recording.env, recording.n_envs, **kwargs)
    try:
        policy = resolve_expert(
            recording.expert,
            venv.single_observation_space,
            venv.single_action_space,
            seed=recording.seed,
            env=venv,
        )
        trajs = collect(
            policy,
            venv,
            n_episodes=recording.episodes,
            seed=recording.seed,
            deterministic=recording.deterministic,
            record_infos=infos,
            progress=progress,
        )
        dataset = Dataset.from_trajectories(
            trajs,
            env=venv,
            env_id=recording.env,
            expert=recording.expert,
            algorithm=f"apprentice demos collect ({recording.expert})",
            description=recording.description,
            author=recording.author,
        )
    finally:
        venv.close()
    return dataset, save_dataset(dataset, out, overwrite=overwrite)
