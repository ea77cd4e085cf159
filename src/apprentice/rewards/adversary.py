"""The discriminator of adversarial imitation as one component, which GAIL, AIRL, DAC and GCL are given.

An :class:`Adversary` holds the discriminator's networks, the absorbing state's logit, the
demonstrated rows, a reservoir of the learner's rows, an Adam optimizer and the generator of its
minibatches, and offers one public step (:meth:`Adversary.step`) and the rewards it gives
(:meth:`Adversary.rewards`, :meth:`Adversary.score`). What tells the algorithms apart is what a
subclass says: the logit of a row (:meth:`Adversary.raw_logits`: GAIL's ``z(s, a)``, AIRL's
``f - log pi``, GCL's ``r``), a regulariser (:meth:`Adversary.penalty`: GAIL's gradient
penalty) or a whole loss (:meth:`Adversary.loss`: GCL's importance-sampled likelihood), and
what a rollout's rows record (:meth:`Adversary.annotate`: GCL's sampler densities). The loop that
drives a learner with it is the algorithm's (:mod:`apprentice.il.adversarial` for on-policy
learners, :mod:`apprentice.il.dac` for off-policy ones).

**Episode ends** (``absorbing``). Each terminated transition is followed by the absorbing state
after the end, scored by one learned logit ``z_abs`` and weighted ``1 / (1 - gamma)`` (the
discounted time spent there; Kostrikov et al. 2019, DAC); every reward is measured from the
absorbing state's, ``r = form(z) - form(z_abs)`` (see :mod:`apprentice.rewards.discriminator`
for the forms and the sign convention).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from apprentice.data.dataset import Dataset
from apprentice.errors import UserError
from apprentice.nn.state import generator_tensor, load_optimizer_tensors, optimizer_tensors
from apprentice.rewards.discriminator import Discriminator, discriminator_loss, reward_from_logits

REPLAY_BYTES = 1 << 30
"""At most this many bytes of learner rows in the discriminator's replay (images)."""

Rows = dict[str, torch.Tensor]
"""A batch of transitions as the discriminator reads them: tensors with one row per transition
with ``absorbing`` flags and ``weight``, in proportion to which the discriminator draws rows."""


def take_rows(rows: Rows, index: torch.Tensor | slice) -> Rows:
    """The rows ``index`` selects."""
    return {k: v[index] for k, v in rows.items()}


def cat_rows(a: Rows, b: Rows | None = None) -> Rows:
    """``a`` then ``b``."""
    return a if b is None else {k: torch.cat([v, b[k]]) for k, v in a.items()}


def sample_rows(rows: Rows, n: int, generator: torch.Generator) -> torch.Tensor:
    """``n`` row indices drawn with replacement, in proportion to ``rows["weight"]``."""
    return torch.multinomial(rows["weight"], n, replacement=True, generator=generator)


def distinct_observations(demos: Dataset) -> np.ndarray:
    """The demonstrations' observations, each distinct one once: what they are standardised by.

    An episode that sits in an absorbing state until its time limit (a fixed-horizon task's,
    :mod:`apprentice.envs.fixed_horizon`) repeats one observation hundreds of times; counted
    every time, it would shrink the statistics to that state and push every other state
    against the clip. Observations that never repeat (most tasks') are all kept, in order.
    """
    obs = demos.transitions().obs
    flat = obs.reshape(len(obs), -1)
    _, first = np.unique(flat, axis=0, return_index=True)
    return obs[np.sort(first)]


def demo_network(
    demos: Dataset,
    reads: str,
    *,
    hidden_sizes: Sequence[int],
    activation: str,
    normalize_obs: bool,
    seed: int,
) -> Discriminator:
    """A :class:`Discriminator` over the demonstrations' spaces, standardised by them."""
    meta = demos.metadata
    net = Discriminator(
        meta.observation_space,
        meta.action_space,
        reads=reads,
        hidden_sizes=hidden_sizes,
        activation=activation,
        seed=seed,
    )
    if normalize_obs:
        net.set_normalization(distinct_observations(demos))
    return net


class Adversary(ABC):
    """A discriminator against ``demos``, trained by :meth:`step` (see the module docstring).

    Args:
        networks: the discriminator's networks (every parameter is trained).
        demos: the demonstrations, the rows labelled expert.
        gamma: the learner's discount (the absorbing state's weight, AIRL's shaping).
        reward: the reward form of :mod:`apprentice.rewards.discriminator`.
        batch_size: expert rows and learner rows per step (each).
        learning_rate: Adam step size of the networks.
        absorbing: score the absorbing state after each episode's end.
        absorbing_learning_rate: Adam step size of its logit.
        replay_size: learner rows :meth:`remember` keeps (0: none).
        replay_fraction: share of a step's learner rows drawn from them.
        seed: seeds the minibatches (and the reservoir's draws).
    """

    def __init__(
        self,
        networks: nn.Module,
        demos: Dataset,
        *,
        gamma: float,
        reward: str = "positive",
        batch_size: int = 256,
        learning_rate: float = 1e-3,
        absorbing: bool = True,
        absorbing_learning_rate: float = 0.1,
        replay_size: int = 0,
        replay_fraction: float = 0.5,
        seed: int = 0,
    ) -> None:
        self.module = networks
        """The discriminator's networks."""
        self.gamma, self.reward_form, self.batch_size = float(gamma), reward, batch_size
        self.absorbing, self.replay_size, self.replay_fraction = (
            absorbing,
            replay_size,
            replay_fraction,
        )
        self.z_abs = nn.Parameter(torch.zeros(()))
        """The absorbing state's logit."""
        flat = demos.transitions()
        with torch.no_grad():
            self.expert = self.rows(
                flat.obs, flat.actions, flat.next_obs, flat.terminated, rollout=False
            )
            """The demonstrated rows."""
        groups: list[dict[str, Any]] = [
            {"params": list(networks.parameters())},
            {"params": [self.z_abs], "lr": absorbing_learning_rate},
        ]
        self.optimizer = torch.optim.Adam(groups, learning_rate)
        self.generator = torch.Generator().manual_seed(seed)
        """Draws minibatches, the reservoir's replacements and any regulariser's noise."""
        self.replay: Rows | None = None
        """A uniform sample of every learner row :meth:`remember` was given."""
        self._capacity = self._seen = 0
        self.metrics: dict[str, float] = {}
        """The last step's loss and accuracies."""

    # -- what an algorithm says ---------------------------------------------------------------
    @abstractmethod
    def raw_logits(self, rows: Rows) -> torch.Tensor:
        """The logit of each row (absorbing rows are replaced by ``z_abs`` afterwards)."""

    def penalty(self, expert: Rows, learner: Rows) -> torch.Tensor | float:
        """A regulariser added to :meth:`loss` (none by default)."""
        return 0.0

    def annotate(self, rows: Rows) -> Rows:
        """What a learner's rows record besides the transitions (nothing by default)."""
        return rows

    def loss(self, expert: Rows, learner: Rows) -> tuple[torch.Tensor, dict[str, float]]:
        """Binary cross-entropy on a minibatch of each (see :mod:`~apprentice.rewards.discriminator`)."""
        expert_z, learner_z = self.logits(expert), self.logits(learner)
        loss = discriminator_loss(expert_z, learner_z) + self.penalty(expert, learner)
        return loss, {
            "disc_loss": float(loss.detach()),
            "disc_expert_accuracy": float((expert_z > 0).float().mean()),
            "disc_learner_accuracy": float((learner_z < 0).float().mean()),
        }

    # -- rows, logits, rewards ----------------------------------------------------------------
    def rows(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        *,
        rollout: bool = True,
    ) -> Rows:
        """Transitions as rows, then one absorbing-state row per terminated transition.

        Raw tensors, so that an image network's CNN learns through them; a ``rollout``'s rows
        (the learner's, not the demonstrations') pass through :meth:`annotate`.
        """
        term = np.asarray(terminated, dtype=bool)
        rows: Rows = {
            "obs": torch.from_numpy(np.array(obs)),
            "actions": torch.from_numpy(np.array(actions)),
            "next_obs": torch.from_numpy(np.array(next_obs)),
            "terminated": torch.from_numpy(term.astype(np.float32)),
            "absorbing": torch.zeros(len(term), dtype=torch.bool),
            "weight": torch.ones(len(term)),
        }
        if self.absorbing and term.any():
            ends = torch.from_numpy(np.flatnonzero(term))
            after = {k: v[ends] for k, v in rows.items()}  # placeholders: only the flag is read
            after["absorbing"] = torch.ones(len(ends), dtype=torch.bool)
            after["weight"] = torch.full((len(ends),), 1 / (1 - self.gamma))
            rows = {k: torch.cat([v, after[k]]) for k, v in rows.items()}
        return self.annotate(rows) if rollout else rows

    def logits(self, rows: Rows) -> torch.Tensor:
        """Logits ``z`` of ``rows`` (``D = sigmoid(z)``: the row is the expert's)."""
        z = self.raw_logits(rows)
        return torch.where(rows["absorbing"], self.z_abs.expand_as(z), z)

    def reward_offset(self) -> float:
        """``form(z_abs)``: the absorbing state's reward, which every reward is measured from."""
        return float(reward_from_logits(self.z_abs.detach(), self.reward_form))

    def rewards(self, rows: Rows) -> torch.Tensor:
        """The learner's rewards of ``rows``, ``form(z) - form(z_abs)``."""
        return reward_from_logits(self.logits(rows), self.reward_form) - self.reward_offset()

    def score(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, terminated: np.ndarray
    ) -> np.ndarray:
        """The current rewards of a batch of transitions (no training; absorbing rows aside)."""
        with torch.no_grad():
            rows = self.rows(obs, actions, next_obs, np.zeros(len(obs), bool))
            out: np.ndarray = self.rewards(take_rows(rows, slice(0, len(obs)))).numpy()
        return out

    # -- training -----------------------------------------------------------------------------
    def step(self, current: Rows, replay: Rows | None = None) -> dict[str, float]:
        """One Adam step: demonstrated rows against ``current`` and ``replay`` rows; its metrics.

        ``replay_fraction`` of the learner's rows come from ``replay`` (when it holds any).
        """
        n, g = self.batch_size, self.generator
        expert = take_rows(self.expert, sample_rows(self.expert, n, g))
        n_old = 0 if replay is None else round(self.replay_fraction * n)
        parts = [(current, n - n_old), (replay, n_old)]
        learner = cat_rows(
            *[take_rows(r, sample_rows(r, k, g)) for r, k in parts if r is not None and k]
        )
        loss, self.metrics = self.loss(expert, learner)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        self.optimizer.step()
        return self.metrics

    def train_on(self, rows: Rows, updates: int) -> None:
        """``updates`` steps on a rollout's ``rows`` and the replay, then :meth:`remember` them."""
        self.module.train()
        with torch.enable_grad():
            for _ in range(updates):
                self.step(rows, self.replay)
        self.module.eval()
        if self.replay_size:
            self.remember(rows)

    def remember(self, rows: Rows) -> None:
        """Keep ``rows`` in the replay, a uniform sample of every learner row seen so far.

        Reservoir sampling (Vitter's algorithm R): once the replay is full, the ``i``-th row
        seen replaces a random one with probability ``capacity / i``. A replay of the latest
        rows only forgets the states the learner stopped visiting (a fixed-horizon CartPole
        learner that keeps the pole up for 65k steps leaves no fallen pole in it), and the
        discriminator then rewards them again.
        """
        n = len(rows["weight"])
        if self.replay is None:
            row_bytes = sum(v[:1].numel() * v.element_size() for v in rows.values())
            self._capacity = max(1, min(self.replay_size, REPLAY_BYTES // max(1, row_bytes)))
            self.replay = {k: v[:0].clone() for k, v in rows.items()}
            self._seen = 0
        held = len(self.replay["weight"])
        fill = min(n, self._capacity - held)
        if fill:
            self.replay = cat_rows(self.replay, take_rows(rows, slice(0, fill)))
        if fill < n:
            seen = self._seen + fill + torch.arange(1, n - fill + 1, dtype=torch.float64)
            draw = (
                torch.rand(n - fill, generator=self.generator, dtype=torch.float64) * seen
            ).long()
            keep = draw < self._capacity
            slots, new = draw[keep], torch.arange(fill, n)[keep]
            for k, v in self.replay.items():
                v[slots] = rows[k][new]
        self._seen += n

    # -- checkpoints --------------------------------------------------------------------------
    def state_tensors(self) -> dict[str, torch.Tensor]:
        """The networks (``disc.*``), ``z_abs``, the optimizer and the generator, to save."""
        tensors = {f"disc.{k}": v for k, v in self.module.state_dict().items()}
        tensors["z_abs"] = self.z_abs.detach().clone()
        tensors.update(optimizer_tensors(self.optimizer, "disc_optimizer"))
        tensors["generator.disc"] = generator_tensor(self.generator)
        return tensors

    def load_state_tensors(self, tensors: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`state_tensors`."""
        try:
            self.module.load_state_dict(
                {k[len("disc.") :]: v for k, v in tensors.items() if k.startswith("disc.")}
            )
            with torch.no_grad():
                self.z_abs.copy_(tensors["z_abs"])
            load_optimizer_tensors(self.optimizer, tensors, "disc_optimizer")
            self.generator.set_state(tensors["generator.disc"])
        except (KeyError, RuntimeError) as exc:
            raise UserError(f"a discriminator checkpoint that does not fit: {exc}") from exc
