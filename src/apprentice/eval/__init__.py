"""Evaluation of policies: metrics, loops and reports.

Importing the package registers every metric (:mod:`apprentice.eval.metrics`).
"""

from apprentice.eval import driving, highway, tabular
from apprentice.eval.evaluate import (
    EvalResult,
    References,
    evaluate,
    measure_references,
    normalized_score,
    summarize,
)
from apprentice.eval.metrics import Measured, Metric, metric, registered_metrics

__all__ = [
    "EvalResult",
    "Measured",
    "Metric",
    "References",
    "driving",
    "evaluate",
    "highway",
    "measure_references",
    "metric",
    "normalized_score",
    "registered_metrics",
    "summarize",
    "tabular",
]
