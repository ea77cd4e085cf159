"""Evaluation of policies: metrics, loops and reports."""

from collections.abc import Mapping

from apprentice.eval.evaluate import (
    EvalResult,
    References,
    evaluate,
    measure_references,
    normalized_score,
    summarize,
)

METRICS: Mapping[str, str] = {
    "returns": "returns, lengths, success rate, expert-normalized score",
    "driving": "Duckietown lane following's survival time, distance, lateral deviation and "
    "time off the road, medians over episodes; CarRacing",
    "highway": "collision rate, mean speed, merge success; highway-env",
}
"""The sets of metrics an evaluation reports (``apprentice eval --metrics``)."""

__all__ = [
    "METRICS",
    "EvalResult",
    "References",
    "evaluate",
    "measure_references",
    "normalized_score",
    "summarize",
]
