"""Figures, written as PNG: IRL grid maps and learning curves, driven paths over tracks.

Grid maps are the self-driving IRL survey's reward and value maps, with the policy as arrows; curves show the EVD,
the margin ``t^(i)`` or the fitness per iteration; driven paths are the Duckietown thesis's Figure 28.

Matplotlib runs on its file-only ``Agg`` backend here, so no display is needed.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from apprentice.errors import UserError
from apprentice.rl.planning import value_iteration

# Arrow directions (dx, dy in the image's data coordinates, rows down) of the grid worlds' actions: up, down, left,
# right; stay is drawn as a dot.
_ARROWS = ((0.0, -1.0), (0.0, 1.0), (-1.0, 0.0), (1.0, 0.0))


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def grid_maps(
    mdp: Any,
    reward: np.ndarray,
    path: str | os.PathLike[str],
    *,
    title: str = "",
) -> Path:
    """Reward map, value map with the greedy policy's arrows, and the true reward if known.

    ``reward`` is a learned state reward of a grid :class:`~apprentice.envs.tabular.TabularMDP`;
    the value map is the optimal value under it (the MDP's discount), the arrows the policy
    optimal under it.
    """
    if mdp.grid_shape is None:
        raise UserError("grid_maps: the MDP is not a grid (no grid_shape)")
    rows, cols = mdp.grid_shape
    reward = np.asarray(reward, dtype=np.float64)
    V, Q = value_iteration(mdp.transitions, reward, mdp.discount)
    panels: list[tuple[str, np.ndarray]] = []
    if mdp.reward is not None:
        panels.append(("true reward", mdp.reward))
    panels += [("learned reward", reward), ("value under the learned reward", V)]
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4.0), squeeze=False)
    for ax, (name, values) in zip(axes[0], panels, strict=True):
        image = ax.imshow(values.reshape(rows, cols), cmap="viridis")
        fig.colorbar(image, ax=ax, fraction=0.046, pad=0.04)
        ax.set_title(name)
        ax.set_xticks([])
        ax.set_yticks([])
    best = Q.argmax(axis=1)
    if rows * cols <= 32 * 32:
        ax = axes[0][-1]
        r, c = np.divmod(np.arange(rows * cols), cols)
        moving = best < len(_ARROWS)
        d = np.array(_ARROWS)[np.minimum(best, len(_ARROWS) - 1)]
        ax.quiver(
            c[moving],
            r[moving],
            d[moving, 0],
            d[moving, 1],
            color="white",
            angles="xy",
            scale_units="xy",
            scale=1.7,
            pivot="middle",
        )
        ax.scatter(c[~moving], r[~moving], color="white", s=6)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, plt, path)


def curve(
    values: Sequence[float],
    path: str | os.PathLike[str],
    *,
    ylabel: str,
    xlabel: str = "iteration",
    title: str = "",
    steps: Sequence[float] | None = None,
) -> Path:
    """A learning curve: ``values`` against their iteration (or ``steps``)."""
    if not len(values):
        raise UserError(f"curve: no values of {ylabel} to plot")
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.0, 3.4))
    x = np.arange(len(values)) if steps is None else np.asarray(steps)
    ax.plot(x, values, marker="o" if len(values) <= 30 else None)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return _save(fig, plt, path)


def win_matrix(
    won: np.ndarray,
    rows: Sequence[str],
    cols: Sequence[str],
    path: str | os.PathLike[str],
    *,
    title: str = "",
    row_label: str = "Team Human",
    col_label: str = "Team Computer",
) -> Path:
    """A heat map of ``won[i, j]``, the share of games row player ``i`` won against column ``j``."""
    won = np.asarray(won, dtype=np.float64)
    if won.shape != (len(rows), len(cols)) or not won.size:
        raise UserError(f"win_matrix: {won.shape} win rates for {len(rows)} x {len(cols)} players")
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(max(4.8, 2.2 + 0.9 * len(cols)), 1.6 + 0.55 * len(rows)))
    image = ax.imshow(won, cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    for i in range(len(rows)):
        for j in range(len(cols)):
            if np.isfinite(won[i, j]):
                ax.text(j, i, f"{100 * won[i, j]:.0f}%", ha="center", va="center", fontsize=9)
    ax.set_xticks(range(len(cols)), cols, rotation=30, ha="right")
    ax.set_yticks(range(len(rows)), rows)
    ax.set_xlabel(col_label)
    ax.set_ylabel(row_label)
    fig.colorbar(image, ax=ax, label=f"{row_label} win rate")
    if title:
        ax.set_title(title, fontsize=10, wrap=True)
    fig.tight_layout()
    return _save(fig, plt, path)


def driven_paths(episodes: Sequence[Any], path: str | os.PathLike[str], *, title: str = "") -> Path:
    """The Duckietown thesis's Figure 28: each episode's path drawn over its track, one panel per episode.

    ``episodes`` are :class:`~apprentice.eval.driving.DrivenEpisode` (``path``, ``track``,
    ``metrics``); the road is grey (its centre line dashed), the path blue from the green dot to the red cross.
    """
    if not episodes:
        raise UserError("driven_paths: no episodes to draw")
    plt = _pyplot()
    n = len(episodes)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.4), squeeze=False)
    for ax, ep in zip(axes[0], episodes, strict=True):
        line = np.vstack([ep.track, ep.track[:1]])
        ax.plot(line[:, 0], line[:, 1], color="0.75", linewidth=6, solid_capstyle="round")
        ax.plot(line[:, 0], line[:, 1], color="0.45", linewidth=0.6, linestyle="--")
        ax.plot(ep.path[:, 0], ep.path[:, 1], color="tab:blue", linewidth=1.0)
        ax.plot(*ep.path[0], marker="o", color="tab:green", markersize=4)
        ax.plot(*ep.path[-1], marker="x", color="tab:red", markersize=5)
        m = ep.metrics
        ax.set_title(f"{m.distance:.0f} travelled, {m.infractions:.1f} s off road", fontsize=8)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, plt, path)


def _save(fig: Any, plt: Any, path: str | os.PathLike[str]) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.partial.png")
    try:
        fig.savefig(tmp, dpi=110)
        tmp.replace(out)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return out
