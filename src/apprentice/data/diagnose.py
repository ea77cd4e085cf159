"""What a person should know about a dataset before training on it: ``demos check --report``.

:func:`diagnose` looks past validity (:mod:`apprentice.data.check`) at quality:

- **Outlier episodes**: an episode whose length, return or mean action lies more than
  :data:`OUTLIER_Z` robust standard deviations (1.4826 x the median absolute deviation, and at
  least 5% of the median) from the median of all.
- **Near-constant actions**: an episode whose most common discrete action fills at least
  :data:`CONSTANT_SHARE` of its steps, or whose continuous actions barely move (std below
  :data:`CONSTANT_STD` of the action range). A demonstrator that holds one key, or a controller
  stuck at its output, teaches nothing but that.
- **Saturated actions**: an episode whose continuous actions sit at a bound of the action space
  in at least :data:`SATURATED_SHARE` of its steps (a clipped controller).
- **Duplicates**: episodes identical step for step (a recording saved twice).
- **Coverage**: how much of the observation space the episodes visit against a random policy
  playing as many steps in the same task: the occupied cells of a :data:`GRID` x :data:`GRID`
  histogram over the first two principal components of everything both visited. Below 1, the
  demonstrations stay in a narrower region than random play; a learner that strays from it meets
  states nobody showed.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from apprentice.data.dataset import Dataset

OUTLIER_Z = 3.5
"""Robust z-score beyond which an episode's figure is an outlier (Iglewicz & Hoaglin's 3.5)."""
CONSTANT_SHARE = 0.95
"""Share of an episode's steps one discrete action may fill before it is near-constant."""
CONSTANT_STD = 1e-3
"""Continuous actions with a std below this share of the action range are near-constant."""
SATURATED_SHARE = 0.5
"""Share of steps at a bound of the action space beyond which an episode is saturated."""
GRID = 20
"""Cells per axis of the coverage histogram."""


@dataclass(frozen=True)
class Finding:
    """One thing a person should look at."""

    kind: str
    """outlier, constant, saturated, duplicate or coverage."""
    episodes: tuple[int, ...]
    """The episodes it is about (empty for the whole dataset)."""
    message: str

    def __str__(self) -> str:
        return self.message


@dataclass(frozen=True)
class Diagnosis:
    """What :func:`diagnose` found."""

    findings: list[Finding]
    lengths: np.ndarray
    returns: np.ndarray | None
    coverage: float | None
    """Occupied coverage cells of the demonstrations over a random policy's (None: not measured)."""
    coverage_note: str
    """How coverage was measured, or why it was not."""
    points: dict[str, np.ndarray] = field(default_factory=dict)
    """The 2-D projections drawn by :func:`plot` (``demos``, ``random``)."""

    @property
    def clean(self) -> bool:
        """Nothing to look at (coverage alone is a figure, not a finding unless it is low)."""
        return not self.findings

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable."""
        return {
            "findings": [
                {"kind": f.kind, "episodes": list(f.episodes), "message": f.message}
                for f in self.findings
            ],
            "lengths": self.lengths.tolist(),
            "returns": None if self.returns is None else self.returns.tolist(),
            "coverage": self.coverage,
            "coverage_note": self.coverage_note,
        }


def robust_z(values: np.ndarray) -> np.ndarray:
    """``|x - median| / scale``, the scale 1.4826 x the median absolute deviation.

    The scale is at least 5% of the median's size, so that figures that barely differ (500-step
    episodes but one of 499, mean actions 0.500 and 0.503) are not outliers of a spread of zero.
    """
    med = float(np.median(values))
    scale = max(1.4826 * float(np.median(np.abs(values - med))), 0.05 * abs(med), 1e-6)
    out: np.ndarray = np.abs(values - med) / scale
    return out


def _episodes_text(index: np.ndarray | list[int]) -> str:
    items = [int(i) for i in index]
    shown = ", ".join(str(i) for i in items[:8])
    return shown + (f" and {len(items) - 8} more" if len(items) > 8 else "")


def _outliers(name: str, values: np.ndarray, fmt: str) -> list[Finding]:
    if len(values) < 4:  # too few episodes to call one unusual
        return []
    z = robust_z(values)
    bad = np.flatnonzero(z > OUTLIER_Z)
    if not len(bad):
        return []
    med = float(np.median(values))
    shown = ", ".join(f"{int(i)} ({values[i]:{fmt}})" for i in bad[:8])
    return [
        Finding(
            "outlier",
            tuple(int(i) for i in bad),
            f"{name}: episode(s) {shown} far from the median {med:{fmt}}",
        )
    ]


def _action_findings(data: Dataset) -> list[Finding]:
    space = data.metadata.action_space
    found: list[Finding] = []
    if isinstance(space, spaces.Discrete):
        shares = np.array(
            [
                np.bincount(np.asarray(t.actions).astype(np.int64).ravel() - int(space.start)).max()
                / len(t.actions)
                for t in data
            ]
        )
        stuck = np.flatnonzero(shares >= CONSTANT_SHARE)
        if len(stuck):
            found.append(
                Finding(
                    "constant",
                    tuple(int(i) for i in stuck),
                    f"near-constant actions: one action fills at least {CONSTANT_SHARE:.0%} of "
                    f"episode(s) {_episodes_text(stuck)}",
                )
            )
        means = np.array([float(np.mean(t.actions)) for t in data])
        found += _outliers("mean action", means, ".2f")
    elif isinstance(space, spaces.Box):
        low = np.broadcast_to(space.low, space.shape).astype(np.float64)
        high = np.broadcast_to(space.high, space.shape).astype(np.float64)
        finite = np.isfinite(low) & np.isfinite(high)
        span = np.where(finite, high - low, 1.0)
        still: list[int] = []
        saturated: list[int] = []
        for i, t in enumerate(data):
            a = np.asarray(t.actions, dtype=np.float64).reshape(len(t.actions), -1)
            if len(a) > 1 and np.all(a.std(0) < CONSTANT_STD * span.ravel()):
                still.append(i)
            if finite.any():
                tol = 1e-6 * span.ravel()
                at_bound = (np.abs(a - low.ravel()) <= tol) | (np.abs(a - high.ravel()) <= tol)
                if np.mean(at_bound[:, finite.ravel()].any(1)) >= SATURATED_SHARE:
                    saturated.append(i)
        if still:
            found.append(
                Finding(
                    "constant",
                    tuple(still),
                    f"near-constant actions: episode(s) {_episodes_text(still)} barely move their "
                    "actions",
                )
            )
        if saturated:
            found.append(
                Finding(
                    "saturated",
                    tuple(saturated),
                    f"saturated actions: episode(s) {_episodes_text(saturated)} sit at a bound of "
                    f"the action space in at least {SATURATED_SHARE:.0%} of their steps",
                )
            )
        means = np.array([float(np.mean(t.actions)) for t in data])
        found += _outliers("mean action", means, ".3g")
    return found


def _duplicates(data: Dataset) -> list[Finding]:
    groups: dict[str, list[int]] = {}
    for i, t in enumerate(data):
        h = hashlib.sha256()
        for array in (t.obs, t.actions):
            h.update(np.ascontiguousarray(array).tobytes())
        groups.setdefault(h.hexdigest(), []).append(i)
    repeated = [g for g in groups.values() if len(g) > 1]
    if not repeated:
        return []
    text = "; ".join(" = ".join(str(i) for i in g) for g in repeated[:8])
    return [
        Finding(
            "duplicate",
            tuple(i for g in repeated for i in g[1:]),
            f"duplicate episodes (identical step for step): {text}",
        )
    ]


def _coverage(data: Dataset, seed: int) -> tuple[float | None, str, dict[str, np.ndarray]]:
    meta = data.metadata
    space = meta.observation_space
    if not isinstance(space, spaces.Box) or len(space.shape or ()) != 1:
        return None, "coverage: not measured (only vector observations are)", {}
    if meta.env_id is None:
        return None, "coverage: not measured (the dataset names no environment)", {}
    import gymnasium as gym

    from apprentice.data.rollout import collect
    from apprentice.envs import make_vec
    from apprentice.errors import UserError

    try:
        env = make_vec(meta.env_id, 1)
    except (UserError, gym.error.Error, ImportError) as exc:  # an env this machine cannot make
        return None, f"coverage: not measured ({meta.env_id} cannot be made here: {exc})", {}
    try:
        played = collect(
            _Uniform(env.single_action_space, seed), env, n_steps=data.n_steps, seed=seed
        )
    finally:
        env.close()
    demo_obs = np.concatenate([t.obs for t in data]).astype(np.float64)
    rand_obs = np.concatenate([t.obs for t in played]).astype(np.float64)[: len(demo_obs)]
    both = np.concatenate([demo_obs, rand_obs])
    mean, std = both.mean(0), both.std(0)
    std = np.where(std > 1e-12, std, 1.0)
    z = (both - mean) / std
    _, _, vt = np.linalg.svd(z - z.mean(0), full_matrices=False)
    axes = vt[: min(2, vt.shape[0])].T
    proj_d, proj_r = ((x - mean) / std @ axes for x in (demo_obs, rand_obs))
    if proj_d.shape[1] == 1:
        proj_d, proj_r = (np.hstack([p, np.zeros_like(p)]) for p in (proj_d, proj_r))
    lo, hi = np.minimum(proj_d.min(0), proj_r.min(0)), np.maximum(proj_d.max(0), proj_r.max(0))
    edges = [np.linspace(lo[k], hi[k] + 1e-9, GRID + 1) for k in range(2)]

    def cells(p: np.ndarray) -> int:
        counts, _, _ = np.histogram2d(p[:, 0], p[:, 1], bins=edges)
        return int((counts > 0).sum())

    mine, theirs = cells(proj_d), cells(proj_r)
    ratio = mine / max(theirs, 1)
    note = (
        f"coverage: the episodes visit {mine} of {GRID * GRID} cells of the observations' first "
        f"two principal components, a random policy playing as many steps {theirs} "
        f"({ratio:.2f}x)"
    )
    return ratio, note, {"demos": proj_d, "random": proj_r}


class _Uniform:
    """Uniformly random actions from the action space (the data layer knows no policies)."""

    def __init__(self, space: spaces.Space[Any], seed: int) -> None:
        self.space = space
        self.space.seed(seed)

    def act(self, obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        return np.stack([self.space.sample() for _ in range(len(obs))])


def diagnose(data: Dataset, *, coverage: bool = True, seed: int = 0) -> Diagnosis:
    """Every :class:`Finding` of ``data`` (see the module docs)."""
    lengths = np.array([len(t) for t in data], dtype=np.float64)
    has_rewards = all(t.rewards is not None for t in data)
    returns = (
        np.array([float(np.sum(np.asarray(t.rewards))) for t in data]) if has_rewards else None
    )
    findings = _outliers("length", lengths, ".0f")
    if returns is not None:
        findings += _outliers("return", returns, ".1f")
    findings += _action_findings(data)
    findings += _duplicates(data)
    ratio: float | None = None
    note = "coverage: not measured (--no-coverage)"
    points: dict[str, np.ndarray] = {}
    if coverage:
        ratio, note, points = _coverage(data, seed)
    return Diagnosis(findings, lengths, returns, ratio, note, points)


def plot(diagnosis: Diagnosis, path: Path, title: str) -> Path:
    """Per-episode lengths and returns (outliers marked) and the coverage scatter, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outliers = {i for f in diagnosis.findings if f.kind == "outlier" for i in f.episodes}
    panels = 3 if diagnosis.points else 2
    fig, axes = plt.subplots(1, panels, figsize=(4.5 * panels, 3.8), constrained_layout=True)
    series = [("length", diagnosis.lengths), ("return", diagnosis.returns)]
    for ax, (name, values) in zip(axes[:2], series, strict=True):
        if values is None:
            ax.text(0.5, 0.5, "no rewards recorded", ha="center", va="center")
            ax.set_axis_off()
            continue
        index = np.arange(len(values))
        marked = np.array([i in outliers for i in index], dtype=bool)
        ax.scatter(index[~marked], values[~marked], s=12, label="episode")
        if marked.any():
            ax.scatter(index[marked], values[marked], s=30, c="tab:red", label="outlier")
        ax.axhline(float(np.median(values)), color="grey", lw=1, ls="--", label="median")
        ax.set_xlabel("episode")
        ax.set_ylabel(name)
        ax.legend(fontsize=8)
    if diagnosis.points:
        ax = axes[2]
        r, d = diagnosis.points["random"], diagnosis.points["demos"]
        ax.scatter(r[:, 0], r[:, 1], s=3, alpha=0.4, c="tab:grey", label="random policy")
        ax.scatter(d[:, 0], d[:, 1], s=3, alpha=0.6, c="tab:blue", label="demonstrations")
        ax.set_xlabel("first principal component")
        ax.set_ylabel("second")
        ax.set_title(f"coverage {diagnosis.coverage:.2f}x a random policy's", fontsize=9)
        ax.legend(fontsize=8, markerscale=3)
    fig.suptitle(title, fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
