"""Aggregates of a suite's records, rliable's: IQM, bootstrap intervals, profiles, P(X > Y).

rliable is Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice":
interquartile means with 95% stratified bootstrap intervals, performance profiles and
probabilities of improvement. Its bootstraps call the statistic once per replication from
Python, which took most of a report's time; :func:`interval` computes every replication at
once, from the same draws, and gives rliable's intervals to the last digit.

Scores are arranged as rliable expects, a runs x tasks matrix per method (a method is a
learner of a library). The runs of a task are its cells over seeds (and, for the aggregate
over every number of demonstrations, over those too); a method's matrix keeps as many runs per
task as its task with the fewest, and only the tasks it ran. The stratified bootstrap resamples
runs within each task, never across tasks.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

REPS = 2000
"""Bootstrap replications of every interval."""
SEED = 0
"""The bootstrap's random state: the same records give the same intervals."""


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its 95% interval, over ``runs`` runs on each of ``tasks`` tasks."""

    point: float
    low: float
    high: float
    runs: int
    tasks: int

    def text(self, digits: int = 2) -> str:
        """``0.93 [0.88, 0.97]``; a single run per task has no interval, and says so."""
        if self.runs < 2:
            return f"{self.point:.{digits}f} (1 run: no interval)"
        return f"{self.point:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def ok(records: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Each cell's latest record, if it finished (``status`` ok)."""
    latest: dict[str, Mapping[str, Any]] = {}
    for r in records:
        latest[str(r.get("key"))] = r
    return [dict(r) for r in latest.values() if r.get("status") == "ok"]


def method(record: Mapping[str, Any]) -> str:
    """``learner (lib)``: what the report calls a record's method."""
    cell = record["cell"]
    name = str(cell.get("learner", record.get("kind", "")))
    lib = str(cell.get("lib", "apprentice"))
    return name if lib == "apprentice" else f"{name} ({lib})"


def matrices(
    records: Sequence[Mapping[str, Any]],
    metric: str,
    *,
    where: Mapping[str, Any] | None = None,
) -> dict[str, np.ndarray]:
    """``method -> runs x tasks`` scores of ``metric`` over the records matching ``where``."""
    by: dict[str, dict[str, list[float]]] = {}
    for r in records:
        cell = r["cell"]
        if where and any(cell.get(k) != v for k, v in where.items()):
            continue
        value = r.get("result", {}).get(metric)
        if not isinstance(value, int | float):
            continue
        task = str(cell.get("task", ""))
        by.setdefault(method(r), {}).setdefault(task, []).append(float(value))
    out = {}
    for name, tasks in sorted(by.items()):
        n = min(len(v) for v in tasks.values())
        out[name] = np.array([tasks[t][:n] for t in sorted(tasks)], dtype=float).T
    return out


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% of all runs of all tasks.

    rliable's ``aggregate_iqm`` (SciPy's 25% trimmed mean) in plain NumPy.
    """
    return float(_iqms(np.asarray(scores, dtype=float)[None])[0])


def _iqms(batch: np.ndarray) -> np.ndarray:
    """:func:`iqm` of each ``batch[i]`` (runs x tasks), at once."""
    flat = np.sort(batch.reshape(batch.shape[0], -1), axis=1)
    cut = int(0.25 * flat.shape[1])
    out: np.ndarray = flat[:, cut : flat.shape[1] - cut].mean(axis=1)
    return out


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) over runs x (runs x tasks) and y (runs' x tasks), ties half, averaged over tasks.

    rliable's ``probability_of_improvement`` (the Mann-Whitney U statistic over n m, per task)
    computed on every pair of runs at once.
    """
    a, b = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return float(_improvements(a[None], b[None])[0])


def _improvements(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`probability_of_improvement` of each pair ``a[i]``, ``b[i]``, at once."""
    pairs_a, pairs_b = a[:, :, None, :], b[:, None, :, :]
    wins = (pairs_a > pairs_b).mean(axis=(1, 2)) + 0.5 * (pairs_a == pairs_b).mean(axis=(1, 2))
    out: np.ndarray = wins.mean(axis=1)
    return out


def interval(
    scores: Sequence[np.ndarray],
    func: Any,
    *,
    reps: int = REPS,
    seed: int = SEED,
) -> tuple[np.ndarray, np.ndarray]:
    """``func``'s point estimate and 95% percentile interval by stratified bootstrap.

    ``scores`` are runs x tasks matrices, each resampled independently; runs are resampled
    within each task. ``func(*batches)`` takes each matrix's resamples stacked on a leading
    axis and gives one row of estimates per resample.

    rliable's stratified bootstraps (``StratifiedBootstrap`` for one matrix,
    ``StratifiedIndependentBootstrap`` for several) on arch's percentile interval, computing
    every resample at once instead of one per Python call: the same draws from the same
    generator, so the same intervals (``tests/bench/test_aggregate.py`` checks them against
    rliable's). Over the checked-in records' reports, 46 times sooner (2.2 s against 102 s:
    ``python benchmarks/bootstrap.py``).
    """
    arrays = [np.asarray(x, dtype=float) for x in scores]
    draws = _draws(np.random.default_rng(seed), [x.shape for x in arrays], reps)
    batches = [x[d, np.arange(x.shape[1])] for x, d in zip(arrays, draws, strict=True)]
    point = np.asarray(func(*(x[None] for x in arrays)), dtype=float)[0]
    results = np.asarray(func(*batches), dtype=float)
    alpha = (1.0 - 0.95) / 2  # arch's percentiles, rounding included
    edges = [100 * alpha, 100 * (1.0 - alpha)]
    bounds = np.array([np.percentile(results[:, i], edges) for i in range(point.size)])
    return point, bounds.T


def _draws(
    generator: np.random.Generator, shapes: Sequence[tuple[int, ...]], reps: int
) -> list[np.ndarray]:
    """Each matrix's resampled run indices, ``reps`` x runs x tasks, in rliable's order.

    rliable draws ``choice(runs, shape)`` for each matrix in turn, replication by replication;
    ``choice`` with replacement is ``integers(0, runs, shape)``, and consecutive draws of one
    bound are one draw of their total size, so matrices with as many runs take one call.
    """
    sizes = [int(np.prod(shape)) for shape in shapes]
    runs = {shape[0] for shape in shapes}
    if len(runs) == 1:
        flat = generator.integers(0, runs.pop(), size=(reps, sum(sizes)))
        parts = np.split(flat, np.cumsum(sizes)[:-1], axis=1)
        return [p.reshape(reps, *shape) for p, shape in zip(parts, shapes, strict=True)]
    out = [np.empty((reps, *shape), dtype=np.int64) for shape in shapes]
    for r in range(reps):
        for drawn, shape in zip(out, shapes, strict=True):
            drawn[r] = generator.integers(0, shape[0], size=shape)
    return out


def iqm_estimates(
    scores: Mapping[str, np.ndarray], *, reps: int = REPS, seed: int = SEED
) -> dict[str, Estimate]:
    """IQM of each method with its 95% stratified bootstrap interval (percentile method)."""
    out = {}
    for name, x in scores.items():
        if not x.size:
            continue
        point, bounds = interval([x], lambda a: _iqms(a)[:, None], reps=reps, seed=seed)
        out[name] = Estimate(
            point=float(point[0]),
            low=float(bounds[0][0]),
            high=float(bounds[1][0]),
            runs=int(x.shape[0]),
            tasks=int(x.shape[1]),
        )
    return out


def improvement(
    scores: Mapping[str, np.ndarray],
    pairs: Sequence[tuple[str, str]],
    *,
    reps: int = REPS,
    seed: int = SEED,
) -> dict[tuple[str, str], Estimate]:
    """P(X > Y) of each pair ``(X, Y)``, with its 95% bootstrap interval.

    The chance that a run of X on a random task of both scores above a run of Y (ties count
    half).
    """
    out: dict[tuple[str, str], Estimate] = {}
    for x, y in pairs:
        a, b = scores.get(x), scores.get(y)
        if a is None or b is None or a.shape[1] != b.shape[1] or not a.size or not b.size:
            continue
        point, bounds = interval(
            [a, b], lambda s, t: _improvements(s, t)[:, None], reps=reps, seed=seed
        )
        out[(x, y)] = Estimate(
            point=float(point[0]),
            low=float(bounds[0][0]),
            high=float(bounds[1][0]),
            runs=int(min(a.shape[0], b.shape[0])),
            tasks=int(a.shape[1]),
        )
    return out


def profiles(
    scores: Mapping[str, np.ndarray], taus: np.ndarray, *, reps: int = 500, seed: int = SEED
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Performance profiles: the fraction of runs scoring above each tau, with 95% bands."""

    def profile(batch: np.ndarray) -> np.ndarray:  # every resample and every tau at once
        out: np.ndarray = (batch.reshape(batch.shape[0], -1, 1) > taus).mean(axis=1)
        return out

    # rliable's create_performance_profile (its score-distribution profile), with the
    # bootstrap drawing from its own generator
    dist, cis = {}, {}
    for name, x in scores.items():
        if x.size:
            dist[name], cis[name] = interval([x], profile, reps=reps, seed=seed)
    return dist, cis
