"""The discriminator component: its rows, loss, step and checkpoint by hand, and the algorithms it is given to."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from apprentice.data import Dataset, collect
from apprentice.experts import scripted_expert
from apprentice.il import DAC, GAIL
from apprentice.il.gail import GAILDiscriminator
from apprentice.rewards.adversary import Adversary, Rows, demo_network
from apprentice.rewards.discriminator import discriminator_loss
from apprentice.rl import DQN, DQNConfig


def _demos() -> Dataset:
    env = gym.make_vec("CartPole-v1", num_envs=1)
    trajs = collect(scripted_expert("cartpole"), env, n_episodes=1, seed=0, deterministic=True)
    return Dataset.from_trajectories(trajs, env=env)


class Linear(Adversary):
    """``z = w . s``: a logit simple enough to check by hand."""

    def __init__(self, demos: Dataset, **settings: object) -> None:
        self.w = nn.Linear(4, 1, bias=False)
        with torch.no_grad():
            self.w.weight.copy_(torch.tensor([[1.0, -2.0, 0.5, 0.25]]))
        super().__init__(self.w, demos, **settings)  # type: ignore[arg-type]

    def raw_logits(self, rows: Rows) -> torch.Tensor:
        out: torch.Tensor = self.w(rows["obs"].float())[:, 0]
        return out


def test_rows_follow_each_end_with_a_weighted_absorbing_row() -> None:
    adv = Linear(_demos(), gamma=0.9)
    obs = np.ones((3, 4), np.float32)
    rows = adv.rows(obs, np.zeros(3, np.int64), obs, np.array([False, True, True]))
    assert rows["absorbing"].tolist() == [False, False, False, True, True]
    assert rows["weight"].tolist() == pytest.approx([1, 1, 1, 10, 10])  # 1 / (1 - gamma)
    with torch.no_grad():
        adv.z_abs.fill_(-1.0)
    z = adv.logits(rows)
    assert z.tolist() == pytest.approx([-0.25, -0.25, -0.25, -1.0, -1.0])  # w . 1, then z_abs


def test_loss_is_the_cross_entropy_of_its_logits_and_score_is_measured_from_z_abs() -> None:
    adv = Linear(_demos(), gamma=0.99, reward="logit")
    obs = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]], np.float32)
    learner = adv.rows(obs, np.zeros(2, np.int64), obs, np.zeros(2, bool))
    expert = {k: v[:2] for k, v in adv.expert.items()}
    loss, metrics = adv.loss(expert, learner)
    by_hand = discriminator_loss(adv.raw_logits(expert), torch.tensor([1.0, -2.0]))
    assert float(loss.detach()) == pytest.approx(float(by_hand.detach()), rel=1e-6)
    assert metrics["disc_learner_accuracy"] == 0.5  # z = 1 looks expert, z = -2 does not
    with torch.no_grad():
        adv.z_abs.fill_(0.5)
    score = adv.score(obs, np.zeros(2, np.int64), obs, np.zeros(2, bool))
    np.testing.assert_allclose(score, [1.0 - 0.5, -2.0 - 0.5], rtol=1e-6)


def test_a_step_lowers_the_loss_and_a_checkpoint_restores_it_exactly() -> None:
    demos = _demos()
    adv = Linear(demos, gamma=0.99, batch_size=32, seed=3)
    obs = np.random.default_rng(0).normal(size=(64, 4)).astype(np.float32)
    learner = adv.rows(obs, np.zeros(64, np.int64), obs, np.zeros(64, bool))
    before = float(adv.loss(adv.expert, learner)[0].detach())
    for _ in range(20):
        adv.step(learner)
    assert float(adv.loss(adv.expert, learner)[0].detach()) < before
    saved = adv.state_tensors()
    again = Linear(demos, gamma=0.99, batch_size=32, seed=99)
    again.load_state_tensors(saved)
    adv.step(learner)
    again.step(learner)  # same weights, optimizer moments and draws: the same step
    torch.testing.assert_close(adv.w.weight, again.w.weight)


def test_gail_and_dac_train_the_discriminator_they_are_given() -> None:
    demos = _demos()
    given = GAILDiscriminator(
        demo_network(
            demos, "state-action", hidden_sizes=(8,), activation="tanh", normalize_obs=True, seed=0
        ),
        demos,
        gamma=0.99,
        batch_size=16,
    )
    run = GAIL(demos, adversary=given)
    assert run.adversary is given
    before = {k: v.clone() for k, v in given.network.state_dict().items()}
    obs = demos.transitions().obs[:20]
    run.reward(obs, np.zeros(20, np.int64), obs, np.zeros(20, bool))
    assert any(not torch.equal(v, before[k]) for k, v in given.network.state_dict().items())

    dqn = DQN(DQNConfig(n_envs=1, hidden_sizes=(8,), buffer_size=64), seed=0)
    assert DAC(demos, learner=dqn, adversary=given).adversary is given
