"""Aggregates of a suite's records with rliable: IQM, bootstrap intervals, profiles, P(X > Y).

rliable is Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice":
interquartile means with 95% stratified bootstrap intervals, performance profiles and
probabilities of improvement.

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

    rliable's ``aggregate_iqm`` (SciPy's 25% trimmed mean) in plain NumPy: the bootstrap calls
    it thousands of times, and SciPy's argument checks took most of a report's time.
    """
    flat = np.sort(np.asarray(scores, dtype=float).ravel())
    cut = int(0.25 * flat.size)
    return float(flat[cut : flat.size - cut].mean())


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) over runs x (runs x tasks) and y (runs' x tasks), ties half, averaged over tasks.

    rliable's ``probability_of_improvement`` (the Mann-Whitney U statistic over n m, per task)
    computed on every pair of runs at once, for the same reason as :func:`iqm`.
    """
    a, b = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    wins = (a[:, None, :] > b[None, :, :]).mean(axis=(0, 1))
    ties = (a[:, None, :] == b[None, :, :]).mean(axis=(0, 1))
    return float((wins + 0.5 * ties).mean())


def _bootstraps() -> tuple[type[Any], type[Any]]:
    """Rliable's two stratified bootstraps, drawing from the generator they are given.

    rliable 1.2 draws its resampled run indices from NumPy's global generator whatever
    ``random_state`` it is handed, so the same records gave different intervals; these draw
    from the bootstrap's own generator (arch's ``seed``), and are otherwise rliable's.
    """
    from rliable import library as rly

    class Stratified(rly.StratifiedBootstrap):  # type: ignore[misc]
        def update_indices(self) -> tuple[np.ndarray, ...]:
            runs = self.generator.choice(self._num_items, self._args_shape, replace=True)
            return (runs, *self._strata_indices)

    class Independent(rly.StratifiedIndependentBootstrap):  # type: ignore[misc]
        def _get_indices(
            self, num_runs: int, shape: tuple[int, ...], strata: list[np.ndarray]
        ) -> tuple[np.ndarray, ...]:
            return (self.generator.choice(num_runs, shape, replace=True), *strata)

    return Stratified, Independent


def interval(
    scores: np.ndarray | Sequence[np.ndarray],
    func: Any,
    *,
    reps: int = REPS,
    seed: int = SEED,
) -> tuple[np.ndarray, np.ndarray]:
    """``func``'s point estimate and 95% percentile interval by stratified bootstrap.

    ``scores`` is one runs x tasks matrix, or several (resampled independently, as for a
    probability of improvement); runs are resampled within each task.
    """
    import warnings

    stratified, independent = _bootstraps()
    generator = np.random.default_rng(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # arch's notes on its own API
        if isinstance(scores, np.ndarray):
            boot = stratified(scores, seed=generator)
            point = func(scores)
        else:
            boot = independent(*scores, seed=generator)
            point = func(*scores)
        bounds = boot.conf_int(func, reps=reps, size=0.95, method="percentile")
    return np.asarray(point, dtype=float), np.asarray(bounds, dtype=float)


def iqm_estimates(
    scores: Mapping[str, np.ndarray], *, reps: int = REPS, seed: int = SEED
) -> dict[str, Estimate]:
    """IQM of each method with its 95% stratified bootstrap interval (percentile method)."""
    out = {}
    for name, x in scores.items():
        if not x.size:
            continue
        point, bounds = interval(x, lambda a: np.array([iqm(a)]), reps=reps, seed=seed)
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
            [a, b],
            lambda s, t: np.array([probability_of_improvement(s, t)]),
            reps=reps,
            seed=seed,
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

    def profile(x: np.ndarray) -> np.ndarray:  # every tau at once: 2,000 resamples per method
        out: np.ndarray = (x.reshape(-1, 1) > taus).mean(axis=0)
        return out

    # rliable's create_performance_profile (its score-distribution profile), with the
    # bootstrap drawing from its own generator
    dist, cis = {}, {}
    for name, x in scores.items():
        if x.size:
            dist[name], cis[name] = interval(x, profile, reps=reps, seed=seed)
    return dist, cis
