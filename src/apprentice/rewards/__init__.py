"""Reward models: discriminators for adversarial imitation and the rewards read from them."""

from apprentice.rewards.discriminator import (
    REWARD_FORMS,
    Discriminator,
    discriminator_loss,
    gradient_penalty,
    reward_from_logits,
)

__all__ = [
    "REWARD_FORMS",
    "Discriminator",
    "discriminator_loss",
    "gradient_penalty",
    "reward_from_logits",
]
