"""Checks of recorded values against their space: NaN or inf, values outside the space.

Shared by the dataset checker (:mod:`apprentice.data.check`, every problem of a file on disk) and
:func:`~apprentice.data.dataset.load_dataset` (which refuses what no learner can train on).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces


def steps_text(mask: np.ndarray) -> str:
    """``N step(s) (at i, j, ...)`` for the rows of ``mask`` (one row per step) that are set."""
    rows = np.flatnonzero(mask.reshape(len(mask), -1).any(axis=1)) if mask.ndim else np.array([])
    shown = ", ".join(str(r) for r in rows[:5]) + (", ..." if len(rows) > 5 else "")
    return f"{len(rows)} step(s) (at {shown})"


def nonfinite(values: np.ndarray) -> np.ndarray | None:
    """Boolean mask of NaN or inf entries of a float array; None for other dtypes."""
    if values.dtype.kind not in "fc":
        return None
    return np.asarray(~np.isfinite(values))


def outside(space: spaces.Space[Any], values: np.ndarray) -> np.ndarray | None:
    """Boolean mask of values outside ``space``, or None when the space has no simple bounds."""
    if values.dtype.kind not in "biuf":
        return None
    if isinstance(space, spaces.Box):
        with np.errstate(invalid="ignore"):
            return np.asarray((values < space.low) | (values > space.high))
    if isinstance(space, spaces.Discrete):
        return np.asarray((values < space.start) | (values >= space.start + space.n))
    if isinstance(space, spaces.MultiDiscrete):
        return np.asarray((values < space.start) | (values >= space.start + space.nvec))
    if isinstance(space, spaces.MultiBinary):
        return np.asarray((values != 0) & (values != 1))
    return None


def unusable(values: np.ndarray, space: spaces.Space[Any] | None) -> str | None:
    """Why a learner cannot train on ``values`` (one row per step), or None.

    NaN or inf anywhere, or (with ``space``, a discrete one) values outside it: an index that
    no action of the space has. Box values outside their bounds are usable, so not reported.
    """
    bad = nonfinite(values)
    if bad is not None and bad.any():
        return f"NaN or inf in {steps_text(bad)}"
    if space is not None and not isinstance(space, spaces.Box):
        out = outside(space, values)
        if out is not None and out.any():
            return f"outside {space} in {steps_text(out)}"
    return None
