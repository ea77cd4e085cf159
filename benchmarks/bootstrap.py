"""The interval estimates of `apprentice bench report`: rliable's bootstraps against apprentice's.

A micro-benchmark. For every folder of checked-in records (``benchmarks/records/``), the IQM
of each method and P(X > Y) of each pair the report shows, with their 95% stratified bootstrap
intervals (2,000 replications), computed twice in one run: by rliable 1.2's
``StratifiedBootstrap`` and ``StratifiedIndependentBootstrap`` on arch's percentile interval (one
Python call of the statistic per replication), and by ``apprentice.bench.aggregate`` (every
replication at once). It checks the two give the same figures, to the last digit, and prints
each folder's seconds and their ratio.

    pip install -e ".[bench]" && python benchmarks/bootstrap.py   # about a minute on 2 cores

:func:`rliable_interval` is also the reference ``tests/bench/test_aggregate.py`` holds
apprentice's intervals to.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

RECORDS = Path(__file__).parent / "records"


def rliable_interval(
    scores: Sequence[np.ndarray], func: Any, *, reps: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """``func(*scores)`` and its 95% percentile interval, by rliable's stratified bootstraps.

    rliable 1.2 draws its resampled runs from NumPy's global generator whatever random state it
    is handed; these subclasses draw from the bootstrap's own (arch's ``seed``), as
    apprentice's do, and are otherwise rliable's.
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

    generator = np.random.default_rng(seed)
    boot = (Stratified if len(scores) == 1 else Independent)(*scores, seed=generator)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # arch's notes on its own API
        bounds = boot.conf_int(func, reps=reps, size=0.95, method="percentile")
    return np.asarray(func(*scores), dtype=float), np.asarray(bounds, dtype=float)


def _figures(scores: dict[str, np.ndarray], interval: Any) -> list[float]:
    """Every IQM and P(X > Y) interval of a report's scores, by ``interval``."""
    from apprentice.bench import aggregate

    out: list[float] = []
    names = sorted(scores)
    for name in names:
        point, bounds = interval([scores[name]], lambda x: np.array([aggregate.iqm(x)]))
        out += [float(point[0]), *map(float, bounds[:, 0])]
    for i, x in enumerate(names):
        for y in names[i + 1 :]:
            if scores[x].shape[1] != scores[y].shape[1]:
                continue
            point, bounds = interval(
                [scores[x], scores[y]],
                lambda a, b: np.array([aggregate.probability_of_improvement(a, b)]),
            )
            out += [float(point[0]), *map(float, bounds[:, 0])]
    return out


def _ours(scores: dict[str, np.ndarray]) -> list[float]:
    """The same figures by apprentice's batched bootstrap."""
    from apprentice.bench import aggregate

    out: list[float] = []
    for est in aggregate.iqm_estimates(scores).values():
        out += [est.point, est.low, est.high]
    names = sorted(scores)
    pairs = [(x, y) for i, x in enumerate(names) for y in names[i + 1 :]]
    for est in aggregate.improvement(scores, pairs).values():
        out += [est.point, est.low, est.high]
    return out


def main() -> None:
    from rich.console import Console
    from rich.table import Table

    from apprentice.bench import aggregate, kinds
    from apprentice.bench.store import Store

    table = Table(title="95% stratified bootstrap intervals of a report (2,000 replications)")
    for column in ("records", "methods", "rliable s", "apprentice s", "ratio", "same"):
        table.add_column(column, justify="left" if column == "records" else "right")
    totals = [0.0, 0.0]
    for folder in sorted(p for p in RECORDS.iterdir() if p.is_dir()):
        store = Store(folder)
        suite = store.suite()
        if suite is None:
            continue
        metric = kinds.get(str(suite["kind"])).metric
        scores = aggregate.matrices(aggregate.ok(store.records()), metric)
        if not scores:
            continue
        start = time.perf_counter()
        theirs = _figures(
            scores,
            lambda s, f: rliable_interval(s, f, reps=aggregate.REPS, seed=aggregate.SEED),
        )
        middle = time.perf_counter()
        ours = _ours(scores)
        end = time.perf_counter()
        totals[0] += middle - start
        totals[1] += end - middle
        same = theirs == ours
        table.add_row(
            folder.name,
            str(len(scores)),
            f"{middle - start:.2f}",
            f"{end - middle:.3f}",
            f"{(middle - start) / max(end - middle, 1e-9):.0f}x",
            "yes" if same else "NO",
        )
    table.add_row(
        "all", "", f"{totals[0]:.1f}", f"{totals[1]:.2f}", f"{totals[0] / totals[1]:.0f}x", ""
    )
    Console().print(table)


if __name__ == "__main__":
    main()
