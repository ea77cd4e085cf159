"""Imitation learners: behaviour cloning, DAgger, policy aggregation (SMILe), GAIL and AIRL."""

from apprentice.il.adversarial import AdversarialResult
from apprentice.il.airl import AIRL, AIRLConfig, airl
from apprentice.il.bc import BC, BCConfig, BCReport, bc_loss
from apprentice.il.dagger import DAggerConfig, beta_at, dagger
from apprentice.il.gail import GAIL, GAILConfig, gail
from apprentice.il.interactive import InteractiveResult
from apprentice.il.smile import SMILeConfig, mixture_weights, smile

__all__ = [
    "AIRL",
    "BC",
    "GAIL",
    "AIRLConfig",
    "AdversarialResult",
    "BCConfig",
    "BCReport",
    "DAggerConfig",
    "GAILConfig",
    "InteractiveResult",
    "SMILeConfig",
    "airl",
    "bc_loss",
    "beta_at",
    "dagger",
    "gail",
    "mixture_weights",
    "smile",
]
