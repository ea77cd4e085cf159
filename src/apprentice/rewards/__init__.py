"""Reward models: discriminators for adversarial imitation and the rewards read from them."""

from apprentice.rewards.discriminator import (
    INPUTS,
    REWARD_FORMS,
    Discriminator,
    discriminator_loss,
    gradient_penalty,
    reward_from_logits,
)
from apprentice.rewards.learned import LearnedReward, load_reward

__all__ = [
    "INPUTS",
    "REWARD_FORMS",
    "Discriminator",
    "LearnedReward",
    "discriminator_loss",
    "gradient_penalty",
    "load_reward",
    "reward_from_logits",
]
