"""Evaluation of policies: metrics, loops and reports."""

from apprentice.eval.evaluate import (
    EvalResult,
    References,
    evaluate,
    measure_references,
    normalized_score,
    summarize,
)

__all__ = [
    "EvalResult",
    "References",
    "evaluate",
    "measure_references",
    "normalized_score",
    "summarize",
]
