"""Reward models: discriminators, the rewards read from them, and the state rewards IRL learns.

State rewards are a table over states or linear in features (:mod:`apprentice.rewards.state`);
:mod:`apprentice.rewards.features` pays rewards linear in features the simulator reports.
"""

from apprentice.rewards.discriminator import (
    INPUTS,
    REWARD_FORMS,
    Discriminator,
    discriminator_loss,
    gradient_penalty,
    reward_from_logits,
)
from apprentice.rewards.features import FEATURES_KEY, FeatureReward, feature_counts
from apprentice.rewards.learned import LearnedReward, load_reward
from apprentice.rewards.state import LinearReward, TableReward

__all__ = [
    "FEATURES_KEY",
    "INPUTS",
    "REWARD_FORMS",
    "Discriminator",
    "FeatureReward",
    "LearnedReward",
    "LinearReward",
    "TableReward",
    "discriminator_loss",
    "feature_counts",
    "gradient_penalty",
    "load_reward",
    "reward_from_logits",
]
