"""AIRL (Fu, Luo & Levine 2018): adversarial imitation whose discriminator holds a reward.

The discriminator is ``D = exp(f) / (exp(f) + pi(a|s))``, so its logit is ``z = f - log pi(a|s)``
with the generator's current policy ``pi`` and::

    f(s, a, s') = g(s[, a]) + gamma * (1 - terminated) * h(s') - h(s)

``g`` is the reward and ``h`` a shaping potential that absorbs what depends on the dynamics;
``state_only`` (the default) makes ``g`` a function of the state alone, the form Fu et al. show
to transfer. The generator's reward is the config's form of ``z`` (``logit``: ``f - log pi``,
the maximum-entropy RL reward of the paper).

**Episode ends.** ``h`` of a terminal state's successor is 0 (the episodic convention), which
leaves the level of ``g`` free: adding a constant to ``g`` and to ``h`` changes ``f`` only at the
last step, so a ``g`` learned without care may be negative everywhere and teach a fresh learner
to end episodes early (or positive, and never to end them). The absorbing state of
:mod:`apprentice.il.adversarial` (its logit ``z_abs`` is the absorbing state's ``g``, and ``log pi``
there is 0: it has one action) fixes that level, so the exported reward is ``g - z_abs``: exactly
right for an RL learner that values the end of an episode at 0.

For Box actions, ``log pi`` is read at the actions the env received (clipped to the space).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import nn

from apprentice.data.dataset import Dataset
from apprentice.il.adversarial import Adversarial, AdversarialConfig, register_adversarial
from apprentice.registry import Example
from apprentice.rewards.adversary import Adversary, Rows
from apprentice.rewards.discriminator import Discriminator
from apprentice.rewards.learned import LearnedReward


@dataclass(frozen=True, kw_only=True)
class AIRLConfig(AdversarialConfig):
    """AIRL settings (the shared ones are :class:`~apprentice.il.adversarial.AdversarialConfig`'s)."""

    algo: ClassVar[str] = "airl"

    reward: str = "positive"
    """Reward form of ``z = f - log pi``: positive (steadier in our CartPole runs), logit (the
    paper's ``f - log pi``) or negative; measured from the absorbing state's either way."""

    state_only: bool = True
    """The reward ``g`` reads the state alone (the form that transfers); False: ``g(s, a)``."""


class AIRLNets(nn.Module):
    """AIRL's reward ``g`` and shaping potential ``h``."""

    def __init__(self, g: Discriminator, h: Discriminator) -> None:
        super().__init__()
        self.g, self.h = g, h


class AIRLDiscriminator(Adversary):
    """AIRL's discriminator: ``f(s, a, s') - log pi(a|s)`` with ``f = g + gamma h(s') - h(s)``.

    Args:
        g: the reward network (``g(s)`` or ``g(s, a)``).
        h: the shaping potential ``h(s)``.
        demos: the demonstrations.
        log_prob: ``log pi(a|s)`` of a batch under the generator's current policy.
        **settings: the :class:`~apprentice.rewards.adversary.Adversary`'s.
    """

    def __init__(
        self,
        g: Discriminator,
        h: Discriminator,
        demos: Dataset,
        *,
        log_prob: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
        **settings: Any,
    ) -> None:
        self.nets = AIRLNets(g, h)
        self.log_prob = log_prob
        super().__init__(self.nets, demos, **settings)

    def f(self, rows: Rows) -> torch.Tensor:
        """``g(s[, a]) + gamma (1 - terminated) h(s') - h(s)`` of each row."""
        nets = self.nets
        g = nets.g(rows["obs"], rows["actions"], rows["next_obs"])
        h, h_next = nets.h(rows["obs"]), nets.h(rows["next_obs"])
        out: torch.Tensor = g + self.gamma * (1 - rows["terminated"]) * h_next - h
        return out

    def raw_logits(self, rows: Rows) -> torch.Tensor:
        """``f - log pi(a|s)`` of each row."""
        return self.f(rows) - self.log_prob(rows["obs"], rows["actions"])


class AIRL(Adversarial):
    """Adversarial inverse RL on ``demos`` (see the module docs and :class:`Adversarial`)."""

    config_class = AIRLConfig
    config: AIRLConfig
    adversary: AIRLDiscriminator

    def build_adversary(self) -> AIRLDiscriminator:
        """An :class:`AIRLDiscriminator` of the config's shape, reading the generator's policy."""
        reads = "state" if self.config.state_only else "state-action"
        return AIRLDiscriminator(
            self.network(reads, self.seed),
            self.network("state", self.seed + 1),
            self.demos,
            log_prob=self.policy_log_prob,
            **self.adversary_settings(),
        )

    def learned_reward(self) -> LearnedReward:
        """``g - z_abs``: the reward, measured from the absorbing state's."""
        adv = self.adversary
        return LearnedReward(
            adv.nets.g, form="logit", offset=float(adv.z_abs.detach()), source=self.config.algo
        )


airl = AIRL.train
"""Run AIRL for ``total_steps`` generator env steps (see :meth:`Adversarial.train`)."""


register_adversarial(
    AIRL,
    summary="AIRL (Fu et al. 2018): adversarial inverse RL; its reward g(s) lands in OUT/reward, "
    "ready for `apprentice expert train ENV --reward OUT/reward`.",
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
