"""Guided cost learning (Finn, Levine & Abbeel 2016): sample-based maximum-entropy IRL.

MaxEnt IRL models demonstrations as ``p(tau) ∝ exp(R(tau))`` and fits the reward ``r_theta`` by
maximum likelihood; the partition function ``Z = ∫ exp(R)`` is estimated by importance sampling
from a policy that is itself trained on the current reward (the "guided" part), so that its
samples cover where ``exp(R)`` is large. Here the policy is any on-policy
:class:`~apprentice.rl.learner.Learner` (PPO by default) driven through its ``reward_fn``, and
the loop, replay, absorbing state and BC warm start are :mod:`apprentice.il.adversarial`'s: each
rollout first takes ``disc_updates`` Adam steps on the reward (the paper's inner IOC loop), then
is rewarded by it. Only the loss differs from GAIL's and AIRL's (:func:`gcl_loss`)::

    L(theta) = - 1/N sum_{x in D} r(x) + log 1/M sum_{x in B} exp(r(x)) / q(x)

``D`` is a minibatch of demonstration steps, ``B`` the background batch: ``D`` itself and as many
generator steps (from this rollout and the replay), as the paper appends the demonstrations to
the background samples so that ``Z`` is never estimated from samples that all miss the expert;
the log-sum-exp is computed stably (:func:`torch.logsumexp`).

**What differs from the paper, and why.**

* *Steps, not trajectories.* The paper weights whole trajectories, ``exp(R(tau)) / q(tau)`` with
  ``q(tau)`` the product of the sampler's action probabilities (the dynamics cancel). Over
  CartPole's episodes of up to 500 steps such weights are products of hundreds of ratios, so a
  few trajectories carry nearly all the weight, and on-policy rollouts hold fragments of episodes.
  We use per-step weights ``exp(r(s, a)) / pi(a|s)``, the per-step form of the same objective
  that AIRL (Fu et al. 2018) builds on, which takes the sampler's state distribution for the
  model's (the guided policy is trained to make it so).
* *Sampling densities.* A generator step's ``q`` is ``pi(a|s)`` of the policy that sampled it,
  recorded when its rollout is rewarded (so replayed steps keep their own sampler's, as the
  paper's samples do; the paper further fuses all past samplers' densities, which needs every
  past policy). Demonstrations have no sampler density and need a rough estimate of one; a
  demonstration step's ``q`` is the current policy's ``pi(a|s)``, the guided policy standing in
  for the current model. The absorbing state's ``q`` is 1 (it has one action).
* *Regularisers.* The paper's ``lcr`` (second differences of the cost along a trajectory) and
  ``mono`` terms need ordered triples of steps, which a ``reward_fn``'s flat batch of
  transitions does not give; they are not implemented (CartPole needs neither).
* *Episode ends* follow :mod:`apprentice.il.adversarial`: each terminated step is followed by the
  absorbing state, scored by one learned value ``z_abs`` and drawn ``1 / (1 - gamma)`` times as
  often, so the reward of ending is learned like any other; the exported reward is measured from
  it, ``r(s) - z_abs``, as an RL learner that values an episode's end at 0 needs.

The reward network is a :class:`~apprentice.rewards.discriminator.Discriminator` over ``s``
(``state_only``, the default: a reward of the state is what transfers to new dynamics) or
``(s, a)``, exported as a :class:`~apprentice.rewards.learned.LearnedReward` of form ``logit``
that saves and loads (:func:`~apprentice.rewards.learned.load_reward`) like GAIL's and AIRL's.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import torch

from apprentice.data.dataset import Dataset
from apprentice.il.adversarial import Adversarial, AdversarialConfig, register_adversarial
from apprentice.registry import Example, Kind
from apprentice.rewards.adversary import Adversary, Rows
from apprentice.rewards.discriminator import Discriminator
from apprentice.rewards.learned import LearnedReward


@dataclass(frozen=True, kw_only=True)
class GCLConfig(AdversarialConfig):
    """GCL settings (the shared ones are :class:`~apprentice.il.adversarial.AdversarialConfig`'s)."""

    algo: ClassVar[str] = "gcl"
    kind: ClassVar[Kind] = "reward"

    reward: str = "logit"
    """The generator's reward form of ``r``: logit (``r`` itself, the MaxEnt RL reward of the
    paper), positive or negative; measured from the absorbing state's. The exported reward is
    always ``r - z_abs``."""

    disc_updates: int = 2
    """Adam steps on the reward per generator rollout (the paper's inner IOC iterations)."""

    disc_batch_size: int = 256
    """Demonstration steps per reward step; the background batch holds these and as many
    generator steps."""

    disc_learning_rate: float = 1e-3
    """Adam step size of the reward network."""

    state_only: bool = True
    """The reward reads the state alone (the form that transfers); False: ``r(s, a)``."""


def gcl_loss(
    demo_rewards: torch.Tensor,
    background_rewards: torch.Tensor,
    background_log_q: torch.Tensor,
) -> torch.Tensor:
    """The importance-sampled MaxEnt IRL loss (the negative log-likelihood of the demos).

    ``L = -1/N sum_i r_i + log(1/M sum_j exp(r_j - log q_j))``, ``i`` over the ``N`` demonstration
    rows and ``j`` over the ``M`` background rows, ``q_j`` the density the background row was
    sampled from; the log of the sum is a log-sum-exp, stable for large rewards.

    Args:
        demo_rewards: ``r`` of the demonstration rows, shape ``(N,)``.
        background_rewards: ``r`` of the background rows (the demonstrations' among them),
            shape ``(M,)``.
        background_log_q: ``log q`` of the background rows, shape ``(M,)``.
    """
    log_z = torch.logsumexp(background_rewards - background_log_q, 0) - math.log(
        len(background_rewards)
    )
    return -demo_rewards.mean() + log_z


class GCLReward(Adversary):
    """GCL's reward network as a discriminator: its logit is the reward ``r``.

    Its loss is :func:`gcl_loss`, the generator's rows weighted by their sampler's densities.

    Args:
        network: the reward network.
        demos: the demonstrations.
        log_prob: ``log pi(a|s)`` of a batch under the generator's current policy.
        **settings: the :class:`~apprentice.rewards.adversary.Adversary`'s.
    """

    def __init__(
        self,
        network: Discriminator,
        demos: Dataset,
        *,
        log_prob: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
        **settings: Any,
    ) -> None:
        self.network = network
        self.log_prob = log_prob
        super().__init__(network, demos, **settings)

    def raw_logits(self, rows: Rows) -> torch.Tensor:
        """``r`` of each row."""
        out: torch.Tensor = self.network(rows["obs"], rows["actions"], rows["next_obs"])
        return out

    def log_q(self, rows: Rows) -> torch.Tensor:
        """``log pi(a|s)`` of each row under the generator's current policy (0 when absorbing)."""
        log_pi = self.log_prob(rows["obs"], rows["actions"])
        return torch.where(rows["absorbing"], torch.zeros_like(log_pi), log_pi)

    def annotate(self, rows: Rows) -> Rows:
        """A rollout's rows record ``log_q``, their sampler's, while that policy is the learner's.

        The demonstrations' rows get theirs at each step.
        """
        rows["log_q"] = self.log_q(rows)
        return rows

    def loss(self, expert: Rows, learner: Rows) -> tuple[torch.Tensor, dict[str, float]]:
        """:func:`gcl_loss` with the demonstrations in the background; its importance weights."""
        r_demo, r_gen = self.logits(expert), self.logits(learner)
        background = torch.cat([r_demo, r_gen])
        log_q = torch.cat([self.log_q(expert), learner["log_q"]])
        loss = gcl_loss(r_demo, background, log_q)
        with torch.no_grad():
            w = torch.softmax(background - log_q, 0)
        return loss, {
            "irl_loss": float(loss.detach()),
            "irl_demo_reward": float(r_demo.detach().mean()),
            "irl_generator_reward": float(r_gen.detach().mean()),
            "irl_demo_weight": float(w[: len(r_demo)].sum()),
            "irl_effective_samples": float(1.0 / w.pow(2).sum()),
        }


class GCL(Adversarial):
    """Guided cost learning on ``demos`` (see the module docs and :class:`Adversarial`)."""

    config_class = GCLConfig
    config: GCLConfig
    adversary: GCLReward

    def build_adversary(self) -> GCLReward:
        """A :class:`GCLReward` of the config's shape, reading the generator's policy."""
        reads = "state" if self.config.state_only else "state-action"
        return GCLReward(
            self.network(reads, self.seed),
            self.demos,
            log_prob=self.policy_log_prob,
            **self.adversary_settings(),
        )

    def learned_reward(self) -> LearnedReward:
        """``r - z_abs``: the reward, measured from the absorbing state's."""
        adv = self.adversary
        return LearnedReward(
            adv.network, form="logit", offset=float(adv.z_abs.detach()), source=self.config.algo
        )


gcl = GCL.train
"""Run GCL for ``total_steps`` generator env steps (see :meth:`Adversarial.train`)."""


register_adversarial(
    GCL,
    summary="Guided cost learning (Finn et al. 2016): sample-based MaxEnt IRL with an RL learner "
    "(PPO) in the loop, for tasks with unknown dynamics such as CartPole-v1.",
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
