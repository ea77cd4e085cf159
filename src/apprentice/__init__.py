"""apprentice: learn policies, and the rewards behind them, from demonstrations.

The names most scripts need are here: :func:`collect`, :func:`evaluate`, :func:`load_policy`,
:func:`load_dataset` and :func:`save_dataset`, with the data types they use.
"""

import apprentice.envs  # noqa: F401  (registers apprentice/<Name>-v0)
from apprentice.data import (
    Dataset,
    Trajectory,
    Transitions,
    check_dataset,
    collect,
    load_dataset,
    save_dataset,
)
from apprentice.errors import DataError, UserError
from apprentice.eval import EvalResult, References, evaluate, normalized_score
from apprentice.nn import Policy, load_policy

__version__ = "0.1.0"

__all__ = [
    "DataError",
    "Dataset",
    "EvalResult",
    "Policy",
    "References",
    "Trajectory",
    "Transitions",
    "UserError",
    "__version__",
    "check_dataset",
    "collect",
    "evaluate",
    "load_dataset",
    "load_policy",
    "normalized_score",
    "save_dataset",
]
