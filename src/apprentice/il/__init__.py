"""Imitation learners: behaviour cloning, DAgger, policy aggregation (SMILe) and GAIL."""

from apprentice.il.bc import BC, BCConfig, BCReport, bc_loss
from apprentice.il.dagger import DAggerConfig, beta_at, dagger
from apprentice.il.gail import GAIL, GAILConfig, GAILResult, gail
from apprentice.il.interactive import InteractiveResult
from apprentice.il.smile import SMILeConfig, mixture_weights, smile

__all__ = [
    "BC",
    "GAIL",
    "BCConfig",
    "BCReport",
    "DAggerConfig",
    "GAILConfig",
    "GAILResult",
    "InteractiveResult",
    "SMILeConfig",
    "bc_loss",
    "beta_at",
    "dagger",
    "gail",
    "mixture_weights",
    "smile",
]
