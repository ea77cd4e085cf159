"""Tuned settings per task and learner, shipped as data: ``apprentice/rl/hyperparams/<algo>.toml``.

Each file holds one table per env id (and a ``default`` table for tasks it has none for)::

    ["LunarLander-v3"]
    steps = 1_000_000                  # the run's budget
    best = true                        # the learner `apprentice expert train ENV` picks
    source = "rl-zoo hyperparams/ppo.yml, LunarLander-v3"
    reference = 242.1                  # the published score the source reached, when there is one
    ["LunarLander-v3".config]          # fields of the learner's config (see `expert config ALGO`)
    gamma = 0.999
    ["LunarLander-v3".measured]        # what this preset scored here, and the command
    score = 251.0
    seeds = 3
    command = "apprentice bench run experts --only task=LunarLander-v3 --out DIR"
    setting = "LunarLander-v3's defaults"  # what the score is of (default: the env's defaults)

The measured score is of the env's own settings: a run that changes them (``--env-set``,
:attr:`Preset.env_changes`) is told that no score was measured for its setting instead.

A ``default`` table has ``steps_per_step_limit``, ``min_steps`` and ``max_steps`` instead of
``steps``: the budget follows the task's horizon (its ``max_episode_steps``).
:func:`resolve` chooses what a run uses: the env's preset (the ``best`` learner's, unless one is
named), else the safe default for its action space (SAC for bounded ``Box`` actions, PPO for
anything else) with the learner's ``default`` table.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from typing import Any

from apprentice.errors import DataError, UserError

ALGOS = ("ppo", "a2c", "trpo", "acktr", "dqn", "sac", "td3", "crossq")
"""Learners that may have a hyperparameter file (one missing is a learner with no presets)."""
DEFAULT_HORIZON = 1000
"""Steps per episode assumed for a task that registers no time limit."""


@dataclass(frozen=True, kw_only=True)
class Preset:
    """The settings a run uses, and where they come from."""

    name: str
    """``ENV/ALGO`` for a task's preset, ``default/ALGO`` for a safe default."""
    algo: str
    """The learner."""
    steps: int
    """Env steps of the run."""
    settings: dict[str, Any] = field(default_factory=dict)
    """Config fields (``--set`` items follow and win)."""
    source: str = ""
    """Where the settings come from (rl-zoo's file, a paper, a tuning run)."""
    reference: float | None = None
    """The published score of the source, when there is one."""
    measured: dict[str, Any] = field(default_factory=dict)
    """What it scored here: ``score``, ``seeds``, ``command``, and ``setting``: what the score
    is of, in words (the env's own settings; ``the env's defaults`` when not given)."""
    env_changes: tuple[str, ...] = ()
    """The env settings of the run that differ from the env's own, ``KEY=VALUE``
    (``--env-set``): the measured score is not of this setting, and is not quoted."""

    def overrides(self) -> tuple[str, ...]:
        """The settings as ``FIELD=VALUE`` items (what ``--set`` takes)."""
        return tuple(f"{k}={_text(v)}" for k, v in self.settings.items())

    def line(self) -> str:
        """One line for the terminal: which settings, from where, and what they scored here."""
        out = f"preset: {self.name} ({self.steps:,} steps) from {self.source}"
        score = self.measured.get("score")
        if score is not None and self.env_changes:
            setting = self.measured.get("setting", "the env's defaults")
            out += (
                f"; tuned on {setting}, with no score measured for this setting "
                f"({', '.join(self.env_changes)})"
            )
        elif score is not None:
            out += f"; scored {score:g} here"
            if self.measured.get("seeds"):
                out += f" (mean of {self.measured['seeds']} seeds)"
        return out


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return ",".join(str(v) for v in value)
    return str(value)


@cache
def table(algo: str) -> dict[str, Any]:
    """The hyperparameter file of ``algo`` as a dict (empty when it has none)."""
    name = f"{algo}.toml"
    file = resources.files("apprentice.rl").joinpath("hyperparams", name)
    if not file.is_file():
        return {}
    try:
        return tomllib.loads(file.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise DataError(f"apprentice/rl/hyperparams/{name}: {exc}") from exc


VARIANTS = ("apprentice/FixedHorizon", "apprentice/Continuing")
"""Prefixes of a task's fixed-horizon variants (:mod:`apprentice.envs`), which share its presets."""


def presets_for(env_id: str) -> dict[str, Preset]:
    """Every learner's preset for ``env_id`` (algo -> preset), the best one first.

    A fixed-horizon variant without presets of its own (``apprentice/ContinuingHopper-v5``)
    takes its task's settings and budget; the task's published and measured scores, which are
    of another reward and horizon, are left out.
    """
    found: list[tuple[bool, Preset]] = []
    for algo in ALGOS:
        entry = table(algo).get(env_id)
        if entry is not None:
            found.append((bool(entry.get("best", False)), _preset(env_id, algo, entry)))
    base = next((env_id[len(p) :] for p in VARIANTS if env_id.startswith(p)), None)
    if not found and base:
        return {
            algo: dataclasses.replace(
                p,
                name=f"{env_id}/{algo}",
                source=f"{base}'s preset ({p.source})",
                reference=None,
                measured={},
            )
            for algo, p in presets_for(base).items()
        }
    found.sort(key=lambda item: not item[0])
    return {p.algo: p for _, p in found}


def _preset(env_id: str, algo: str, entry: dict[str, Any]) -> Preset:
    try:
        return Preset(
            name=f"{env_id}/{algo}",
            algo=algo,
            steps=int(entry["steps"]),
            settings=dict(entry.get("config", {})),
            source=str(entry["source"]),
            reference=None if entry.get("reference") is None else float(entry["reference"]),
            measured=dict(entry.get("measured", {})),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise DataError(f"apprentice/rl/hyperparams/{algo}.toml [{env_id}]: {exc!r}") from exc


def default_budget(algo: str, horizon: int | None) -> int:
    """Env steps of a safe-default run: a multiple of the task's horizon, within bounds."""
    entry = table(algo).get("default", {})
    per = int(entry.get("steps_per_step_limit", 1000))
    low, high = int(entry.get("min_steps", 100_000)), int(entry.get("max_steps", 1_000_000))
    return max(low, min(high, per * (horizon or DEFAULT_HORIZON)))


def safe_algo(action_space: Any) -> str:
    """SAC for a bounded ``Box`` action space, PPO for every other."""
    import numpy as np
    from gymnasium import spaces

    box = isinstance(action_space, spaces.Box)
    if box and np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high)):
        return "sac"
    return "ppo"


PRESET_CHOICES = ("auto", "none")
"""What ``--preset`` takes: the task's tuned settings (or the safe default), or the safe default."""


def resolve(
    env_id: str,
    algo: str | None,
    preset: str,
    *,
    action_space: Any,
    horizon: int | None,
) -> Preset:
    """The settings of a run of ``algo`` (None: the best known) on ``env_id``.

    Args:
        env_id: the task.
        algo: the learner asked for, or None.
        preset: ``auto`` (the task's preset, else the safe default) or ``none`` (the safe
            default, as for a task with no preset).
        action_space: the task's single action space (for the safe default's learner).
        horizon: the task's ``max_episode_steps`` (None when it has none).
    """
    if preset not in PRESET_CHOICES:
        raise UserError(f"--preset {preset!r}: give auto (the task's tuned settings) or none")
    known = {} if preset == "none" else presets_for(env_id)
    if algo is None and known:
        return next(iter(known.values()))
    if algo is not None and algo in known:
        return known[algo]
    chosen = algo or safe_algo(action_space)
    entry = table(chosen).get("default", {})
    return Preset(
        name=f"default/{chosen}",
        algo=chosen,
        steps=default_budget(chosen, horizon),
        settings=dict(entry.get("config", {})),
        source=str(entry.get("source", f"{chosen}'s safe defaults for a task with no preset")),
    )


def tasks() -> dict[str, list[str]]:
    """Env ids with presets -> their learners, the best first (for help texts and the README)."""
    out: dict[str, list[str]] = {}
    for algo in ALGOS:
        for env_id in table(algo):
            if env_id != "default":
                out.setdefault(env_id, [])
    for env_id in out:
        out[env_id] = list(presets_for(env_id))
    return out
