"""DAC (Kostrikov et al. 2019, "Discriminator-Actor-Critic"): adversarial imitation, off-policy.

GAIL's discriminator (:class:`~apprentice.il.gail.GAILDiscriminator`: ``z(s, a)``, the absorbing
state after each episode's end, the gradient penalty) rewards an off-policy learner: SAC or TD3 for Box
actions, DQN for Discrete ones (``generator=auto`` takes SAC or DQN). What changes with the
learner:

- the discriminator trains on the learner's *replay buffer* against the demonstrations,
  ``disc_ratio`` Adam steps per env step, after each of the learner's updates;
- every minibatch the learner replays is rewarded by the *current* discriminator
  (:mod:`apprentice.rl.replay` relabels it), not by the one that saw it collected;
- the reward is GAIL's ``-log(1 - D)`` (``reward=positive``), measured from the absorbing state's:
  ``r = form(z) - form(z_abs)``. An episode's end is worth ``form(z_abs) / (1 - gamma)`` in
  DAC's formulation, whose learner bootstraps through absorbing transitions; subtracting it from
  every reward moves every value by the same constant, so a learner that values a terminal state
  at 0 (all of ours) learns the same policy without absorbing transitions in its replay. The DAC
  paper's ``log D - log(1 - D) = z`` (``reward=logit``) is unbounded below, and on a task whose
  expert never ends an episode (Hopper's never falls) nothing holds ``z_abs`` up: Adam drives it
  to about -18, where its step vanishes, and every step alive is then worth +18 whatever the
  policy does (on Hopper-v5 from 4 demonstrations, SAC learned to stand still: 0.31 normalized
  after 250k env steps). ``-log(1 - D)`` of so low a logit is 0, and staying alive is worth no
  more than the discriminator says the policy's own steps are;
- the gradient penalty (weight 10, the paper's) is on by default: with off-policy replay, a
  discriminator that separates perfectly gives rewards with no slope to follow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import torch

from apprentice.config import check_fields
from apprentice.data.dataset import Dataset
from apprentice.errors import UserError
from apprentice.il.gail import GAILDiscriminator
from apprentice.il.offpolicy import (
    OffPolicyImitation,
    OffPolicyImitationConfig,
    offpolicy_example,
    register_offpolicy,
)
from apprentice.nn.networks import check_network_fields
from apprentice.rewards.adversary import demo_network
from apprentice.rewards.discriminator import REWARD_FORMS
from apprentice.rewards.learned import LearnedReward
from apprentice.rl.common import RewardFn
from apprentice.rl.learner import (
    Learner,
)


@dataclass(frozen=True, kw_only=True)
class DACConfig(OffPolicyImitationConfig):
    """DAC settings; the discriminator's are GAIL's (:class:`~apprentice.il.gail.GAILConfig`)."""

    algo: ClassVar[str] = "dac"
    generators: ClassVar[tuple[str, ...]] = ("sac", "td3", "crossq", "dqn")
    learner_settings: ClassVar[dict[str, dict[str, Any]]] = {}
    """A built learner keeps its defaults (DQN's learned CartPole-v1 from one demonstration:
    1.00 normalized after 50k env steps)."""

    demo_fraction: float = 0.0
    """Unused by DAC: its learner replays its own transitions only."""
    reward: str = "positive"
    """Reward form of the discriminator's logit (GAIL's ``-log(1 - D)``; see the module docs)."""
    disc_ratio: float = 0.125
    """Discriminator Adam steps per env step."""
    disc_batch_size: int = 256
    """Expert and replayed transitions per discriminator step (each)."""
    disc_learning_rate: float = 1e-3
    """Discriminator Adam step size."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden widths of the discriminator's MLP."""
    activation: str = "tanh"
    """Its activation."""
    normalize_obs: bool = True
    """Standardise the discriminator's vector observations by the demonstrations' statistics."""
    absorbing: bool = True
    """Score the absorbing state after an episode's end and measure rewards from it."""
    absorbing_learning_rate: float = 0.1
    """Adam step size of the absorbing state's logit."""
    gradient_penalty: float = 10.0
    """Weight of the gradient penalty on the discriminator (the DAC paper's 10)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_network_fields(self)
        check_fields(
            self,
            positive=(
                "disc_ratio",
                "disc_batch_size",
                "disc_learning_rate",
                "absorbing_learning_rate",
            ),
            nonnegative=("gradient_penalty",),
        )
        if self.reward not in REWARD_FORMS:
            raise UserError(
                f"DACConfig.reward: {self.reward!r} is not one of {', '.join(REWARD_FORMS)}"
            )


class DAC(OffPolicyImitation):
    """Discriminator-actor-critic on ``demos`` (see the module docs)."""

    config_class = DACConfig
    config: DACConfig
    name = "dac"

    def __init__(
        self,
        demos: Dataset,
        config: OffPolicyImitationConfig | None = None,
        *,
        learner: Learner | None = None,
        adversary: GAILDiscriminator | None = None,
        seed: int = 0,
    ) -> None:
        super().__init__(demos, config, learner=learner, seed=seed)
        cfg = self.config
        self.adversary = adversary or GAILDiscriminator(
            demo_network(
                demos,
                "state-action",
                hidden_sizes=cfg.hidden_sizes,
                activation=cfg.activation,
                normalize_obs=cfg.normalize_obs,
                seed=seed,
            ),
            demos,
            gradient_penalty=cfg.gradient_penalty,
            gamma=float(self.learner.config.gamma),
            reward=cfg.reward,
            batch_size=cfg.disc_batch_size,
            learning_rate=cfg.disc_learning_rate,
            absorbing=cfg.absorbing,
            absorbing_learning_rate=cfg.absorbing_learning_rate,
            seed=seed,
        )
        """The discriminator, its absorbing state and its optimizer."""
        self.disc_steps = 0
        """Discriminator steps taken."""

    def install(self) -> None:
        """Nothing: the learner replays its own buffer, relabelled by :meth:`reward_fn`."""

    def reward_fn(self) -> RewardFn:
        """The current discriminator's rewards of a batch, ``form(z) - form(z_abs)``."""
        return self.adversary.score

    def after_update(self, learner: Learner, metrics: dict[str, float]) -> None:
        """The discriminator steps ``disc_ratio`` owes, on replayed against demonstrated rows."""
        adv, cfg = self.adversary, self.config
        due = math.floor(cfg.disc_ratio * learner.env_steps + 1e-9) - self.disc_steps
        buffer = self.learner.buffer
        if due <= 0 or buffer.size == 0:
            return
        adv.module.train()
        with torch.enable_grad():
            for _ in range(due):
                mb = buffer.sample(cfg.disc_batch_size, adv.generator)
                with torch.no_grad():
                    rows = adv.rows(mb["obs"], mb["actions"], mb["next_obs"], mb["terminated"])
                adv.step(rows)
        adv.module.eval()
        self.disc_steps += due
        metrics.update(adv.metrics)

    def learned_reward(self) -> LearnedReward:
        """The discriminator's reward, measured from the absorbing state's (as GAIL's)."""
        return self.adversary.learned_reward(self.name)

    def extra_state(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        """The discriminator, its absorbing logit, optimizer and generator; the step count."""
        return self.adversary.state_tensors(), {"disc_steps": self.disc_steps}

    def load_extra_state(self, tensors: dict[str, torch.Tensor], state: dict[str, Any]) -> None:
        """Restore :meth:`extra_state`."""
        self.adversary.load_state_tensors(tensors)
        self.disc_steps = int(state["disc_steps"])


register_offpolicy(
    DAC,
    "DAC (Kostrikov et al. 2019): GAIL's discriminator, with absorbing states and a gradient "
    "penalty, rewarding an off-policy learner (SAC for Box actions, DQN for Discrete) from its "
    "relabelled replay; the reward lands in OUT/reward.",
    offpolicy_example("disc_batch_size=32"),
)
