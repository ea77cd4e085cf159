"""Imitation learners: behaviour cloning, DAgger and policy aggregation (SMILe)."""

from apprentice.il.bc import BC, BCConfig, BCReport, bc_loss
from apprentice.il.dagger import DAggerConfig, beta_at, dagger
from apprentice.il.interactive import InteractiveResult
from apprentice.il.smile import SMILeConfig, mixture_weights, smile

__all__ = [
    "BC",
    "BCConfig",
    "BCReport",
    "DAggerConfig",
    "InteractiveResult",
    "SMILeConfig",
    "bc_loss",
    "beta_at",
    "dagger",
    "mixture_weights",
    "smile",
]
