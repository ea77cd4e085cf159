"""GAIL (Ho & Ermon 2016): a discriminator over ``(s, a)`` as the reward of any on-policy learner.

The loop (discriminator steps on each rollout, reward forms, entropy weight, replay, BC warm
start) is :mod:`apprentice.il.adversarial`'s. GAIL's discriminator is one network ``z(s, a)``
(``z(s, s')`` with ``state_only``, for demonstrations without actions), an MLP over vectors with
a CNN trunk for images, optionally regularised by the WGAN-GP gradient penalty. Its default
reward form, ``positive`` = ``-log(1 - D)``, is the one the GAIL paper writes as ``-log D``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import torch

from apprentice.config import check_fields
from apprentice.data.dataset import Dataset
from apprentice.il.adversarial import Adversarial, AdversarialConfig, register_adversarial
from apprentice.il.bc import IMAGE_PRESET
from apprentice.registry import Example
from apprentice.rewards.adversary import Adversary, Rows
from apprentice.rewards.discriminator import Discriminator, gradient_penalty
from apprentice.rewards.learned import LearnedReward


@dataclass(frozen=True, kw_only=True)
class GAILConfig(AdversarialConfig):
    """GAIL settings (the shared ones are :class:`~apprentice.il.adversarial.AdversarialConfig`'s)."""

    algo: ClassVar[str] = "gail"

    state_only: bool = False
    """Discriminate ``(s, s')`` instead of ``(s, a)``, for demonstrations without actions."""

    gradient_penalty: float = 0.0
    """Weight of the WGAN-GP gradient penalty on the discriminator (0: none)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, nonnegative=("gradient_penalty",))


class GAILDiscriminator(Adversary):
    """GAIL's (and DAC's) discriminator: ``z(s, a)``, or ``z(s, s')`` from states only.

    With ``gradient_penalty``, the WGAN-GP penalty is added to its loss.

    Args:
        network: the :class:`~apprentice.rewards.discriminator.Discriminator` network.
        demos: the demonstrations.
        gradient_penalty: weight of the WGAN-GP penalty on interpolated inputs (0: none).
        **settings: the :class:`~apprentice.rewards.adversary.Adversary`'s.
    """

    def __init__(
        self,
        network: Discriminator,
        demos: Dataset,
        *,
        gradient_penalty: float = 0.0,
        **settings: Any,
    ) -> None:
        self.network = network
        """The network (what :class:`~apprentice.rewards.learned.LearnedReward` saves)."""
        self.gradient_penalty = gradient_penalty
        super().__init__(network, demos, **settings)

    def inputs(self, rows: Rows) -> torch.Tensor:
        """The network's encoded inputs of ``rows``."""
        return self.network.inputs(rows["obs"], rows["actions"], rows["next_obs"])

    def raw_logits(self, rows: Rows) -> torch.Tensor:
        """``z`` of each row."""
        return self.network.head_logits(self.inputs(rows))

    def penalty(self, expert: Rows, learner: Rows) -> torch.Tensor | float:
        """The gradient penalty, times its weight."""
        if not self.gradient_penalty:
            return 0.0
        x_e, x_l = self.inputs(expert), self.inputs(learner)
        return self.gradient_penalty * gradient_penalty(self.network, x_e, x_l, self.generator)

    def learned_reward(self, source: str) -> LearnedReward:
        """The network in the reward form, measured from the absorbing state's."""
        return LearnedReward(
            self.network, form=self.reward_form, offset=self.reward_offset(), source=source
        )


class GAIL(Adversarial):
    """Generative adversarial imitation of ``demos`` (see the module docs and :class:`Adversarial`)."""

    config_class = GAILConfig
    config: GAILConfig
    adversary: GAILDiscriminator

    def build_adversary(self) -> GAILDiscriminator:
        """A :class:`GAILDiscriminator` of the config's shape."""
        reads = "transition" if self.config.state_only else "state-action"
        return GAILDiscriminator(
            self.network(reads, self.seed),
            self.demos,
            gradient_penalty=self.config.gradient_penalty,
            **self.adversary_settings(),
        )

    def learned_reward(self) -> LearnedReward:
        """The discriminator in the config's reward form, measured from the absorbing state's."""
        return self.adversary.learned_reward(self.config.algo)


gail = GAIL.train
"""Run GAIL for ``total_steps`` generator env steps (see :meth:`Adversarial.train`)."""


register_adversarial(
    GAIL,
    summary="GAIL (Ho & Ermon 2016): an RL learner (PPO by default) trained on a discriminator's "
    "judgement of its transitions against the demonstrations; the reward lands in OUT/reward.",
    presets={
        # warm-started by the lane-following BC, with a replay buffer and a gentle PPO
        # generator on 4 CarRacing copies (`apprentice bench run lane-following`: gail-bc)
        "lane-following": (
            *(f"bc.{item}" for item in IMAGE_PRESET),
            "replay_size=8192",
            "disc_batch_size=128",
            "normalize_obs=false",
            "learner.n_envs=4",
            "learner.n_steps=256",
            "learner.learning_rate=1e-4",
            "learner.ent_coef=0",
        )
    },
    example=Example(
        env="CartPole-v1",
        expert="scripted:cartpole",
        demos=2,
        steps=512,
        settings=(
            "learner.n_envs=4",
            "learner.n_steps=32",
            "learner.batch_size=64",
            "learner.n_epochs=2",
            "disc_batch_size=32",
        ),
    ),
)
