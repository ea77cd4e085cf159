"""Cell kinds: what one cell of a suite runs, what it measures, what its suite may set.

A kind (:class:`~apprentice.bench.suite.CellKind`) says which grid axes its cells have
(``task``, ``learner``, ``demos``, ``seed``), which settings and references a suite may give it,
how to check a suite before anything runs, what the cells of one group share (``prepare``: a
task's expert, its demonstrations and its random and expert figures, computed once and handed
to every cell of the task), and how to run a cell. A cell returns a JSON-able dict holding at
least the kind's ``metric``. One module per kind, each registering itself:

- :mod:`~apprentice.bench.kinds.imitation`: an imitation or reward learner, as ``apprentice train``;
- :mod:`~apprentice.bench.kinds.expert`: an RL expert, as ``apprentice expert train``;
- :mod:`~apprentice.bench.kinds.evd`: maximum-entropy IRL on a tabular world (EVD);
- :mod:`~apprentice.bench.kinds.irl`: a reward learner on a named world, scored by a metric
  (the true return, the share of states with an optimal action), its own figures beside;
- :mod:`~apprentice.bench.kinds.teams`: a team of the pursuit game, as ``apprentice train teams``;
- :mod:`~apprentice.bench.kinds.noop`: the executor's own cost.

What they share (scoring by a metric of :mod:`apprentice.eval.metrics`, learning curves, peer
scripts) is :mod:`~apprentice.bench.kinds.common`.
"""

from apprentice.bench.kinds import evd, expert, imitation, irl, noop, teams
from apprentice.bench.kinds.common import (
    EVAL_SEED,
    PEER_PYTHON,
    THRESHOLD,
    mean_return,
    measure,
    played,
)
from apprentice.bench.suite import SAVED, CellKind, get, kinds, register_kind

__all__ = [
    "EVAL_SEED",
    "PEER_PYTHON",
    "SAVED",
    "THRESHOLD",
    "CellKind",
    "evd",
    "expert",
    "get",
    "imitation",
    "irl",
    "kinds",
    "mean_return",
    "measure",
    "noop",
    "played",
    "register_kind",
    "teams",
]
