"""Benchmark suites on Ray: suites as data, a results store, rliable aggregates, reports, tuning.

- :mod:`~apprentice.bench.suite`: a suite file (TOML), checked, expanded into cells;
- :mod:`~apprentice.bench.kinds`: what one cell runs (imitation, expert training, ...);
- :mod:`~apprentice.bench.store`: one JSON line per finished cell, resumable;
- :mod:`~apprentice.bench.executor`: the cells as Ray tasks, locally or on a cluster;
- :mod:`~apprentice.bench.aggregate`: IQM, bootstrap intervals, profiles, P(X > Y);
- :mod:`~apprentice.bench.report`: ``report.md`` and ``report.html``;
- :mod:`~apprentice.bench.tune`: ``apprentice tune`` on Ray Tune.

Ray is the ``ray`` extra: ``pip install 'apprentice[ray]'``.
"""

from apprentice.bench.executor import Outcome, run_suite
from apprentice.bench.store import Store
from apprentice.bench.suite import Cell, Peer, Suite, load_suite, shipped, suite_from_dict

__all__ = [
    "Cell",
    "Outcome",
    "Peer",
    "Store",
    "Suite",
    "load_suite",
    "run_suite",
    "shipped",
    "suite_from_dict",
]
