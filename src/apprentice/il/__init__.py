"""Imitation learners: BC, DAgger, SMILe, GAIL, AIRL; DAC, SQIL and IQ-Learn (off-policy)."""

from apprentice.il.adversarial import AdversarialResult
from apprentice.il.airl import AIRL, AIRLConfig, airl
from apprentice.il.bc import BC, BCConfig, BCReport, bc_loss
from apprentice.il.dac import DAC, DACConfig
from apprentice.il.dagger import DAggerConfig, beta_at, dagger
from apprentice.il.gail import GAIL, GAILConfig, gail
from apprentice.il.interactive import InteractiveResult
from apprentice.il.offpolicy import SQIL, IQLearn, IQLearnConfig, SQILConfig, iq_loss
from apprentice.il.smile import SMILeConfig, mixture_weights, smile

__all__ = [
    "AIRL",
    "BC",
    "DAC",
    "GAIL",
    "SQIL",
    "AIRLConfig",
    "AdversarialResult",
    "BCConfig",
    "BCReport",
    "DACConfig",
    "DAggerConfig",
    "GAILConfig",
    "IQLearn",
    "IQLearnConfig",
    "InteractiveResult",
    "SMILeConfig",
    "SQILConfig",
    "airl",
    "bc_loss",
    "beta_at",
    "dagger",
    "gail",
    "iq_loss",
    "mixture_weights",
    "smile",
]
