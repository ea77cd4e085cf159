"""GAIL (Ho & Ermon 2016): a discriminator over ``(s, a)`` as the reward of any on-policy learner.

The loop (discriminator steps on each rollout, reward forms, entropy weight, replay, BC warm
start) is :mod:`apprentice.il.adversarial`'s. GAIL's discriminator is one network ``z(s, a)``
(``z(s, s')`` with ``state_only``, for demonstrations without actions), an MLP over vectors with
a CNN trunk for images, optionally regularised by the WGAN-GP gradient penalty. Its default
reward form, ``positive`` = ``-log(1 - D)``, is the one the GAIL paper writes as ``-log D``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from apprentice.config import check_fields
from apprentice.il.adversarial import (
    Adversarial,
    AdversarialConfig,
    Rows,
    register_adversarial,
)
from apprentice.il.bc import IMAGE_PRESET
from apprentice.rewards.discriminator import gradient_penalty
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


class GAIL(Adversarial):
    """Generative adversarial imitation of ``demos`` (see the module docs and :class:`Adversarial`)."""

    config_class = GAILConfig
    config: GAILConfig

    def _build(self) -> torch.nn.Module:
        reads = "transition" if self.config.state_only else "state-action"
        self.discriminator = self._network(reads, self.seed)
        return self.discriminator

    def _inputs(self, rows: Rows) -> torch.Tensor:
        return self.discriminator.inputs(rows["obs"], rows["actions"], rows["next_obs"])

    def _logits(self, rows: Rows) -> torch.Tensor:
        return self.discriminator.head_logits(self._inputs(rows))

    def _penalty(self, expert: Rows, learner: Rows) -> torch.Tensor | float:
        weight = self.config.gradient_penalty
        if not weight:
            return 0.0
        x_e, x_l = self._inputs(expert), self._inputs(learner)
        return weight * gradient_penalty(self.discriminator, x_e, x_l, self._generator)

    def learned_reward(self) -> LearnedReward:
        """The discriminator in the config's reward form, measured from the absorbing state's."""
        return LearnedReward(
            self.discriminator,
            form=self.config.reward,
            offset=self.reward_offset(),
            source=self.config.algo,
        )


gail = GAIL.train
"""Run GAIL for ``total_steps`` generator env steps (see :meth:`Adversarial.train`)."""


register_adversarial(
    GAIL,
    summary="GAIL (Ho & Ermon 2016): an RL learner (PPO by default) trained on a discriminator's "
    "judgement of its transitions against the demonstrations; the reward lands in OUT/reward.",
    presets={
        # warm-started by the lane-following BC, with a replay buffer and a gentle PPO
        # generator on 4 CarRacing copies (benchmarks/lane_following.py)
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
)
