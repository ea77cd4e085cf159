"""Discriminator: the loss and each reward form by hand, the penalty, inputs of every space, learning."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from apprentice.data import collect
from apprentice.errors import UserError
from apprentice.experts import scripted_expert
from apprentice.nn import RandomPolicy
from apprentice.rewards import (
    Discriminator,
    discriminator_loss,
    gradient_penalty,
    reward_from_logits,
)


def _sigmoid(z: float) -> float:
    return 1.0 / (1.0 + math.exp(-z))


def test_loss_equals_hand_computed_value() -> None:
    expert, learner = torch.tensor([2.0, -1.0]), torch.tensor([0.5, -3.0])
    want = (
        -(math.log(_sigmoid(2.0)) + math.log(_sigmoid(-1.0))) / 2
        - (math.log(1 - _sigmoid(0.5)) + math.log(1 - _sigmoid(-3.0))) / 2
    )
    assert discriminator_loss(expert, learner).item() == pytest.approx(want, rel=1e-6)


@pytest.mark.parametrize(
    ("form", "by_hand"),
    [
        ("positive", lambda d: -math.log(1 - d)),
        ("logit", lambda d: math.log(d) - math.log(1 - d)),
        ("negative", lambda d: math.log(d)),
    ],
)
def test_each_reward_form_equals_its_formula(form: str, by_hand) -> None:
    z = torch.tensor([-4.0, -0.5, 0.0, 1.5, 6.0])
    want = [by_hand(_sigmoid(float(v))) for v in z]
    assert reward_from_logits(z, form).tolist() == pytest.approx(want, rel=1e-5, abs=1e-6)


def test_reward_form_signs_and_unknown_form() -> None:
    z = torch.linspace(-5, 5, 11)
    assert (reward_from_logits(z, "positive") >= 0).all()
    assert (reward_from_logits(z, "negative") <= 0).all()
    with pytest.raises(UserError, match="not one of"):
        reward_from_logits(z, "wasserstein")


def test_gradient_penalty_of_a_linear_head_is_its_weight_norm_minus_one_squared() -> None:
    disc = Discriminator(spaces.Box(-1, 1, (3,)), spaces.Box(-1, 1, (1,)), hidden_sizes=())
    with torch.no_grad():
        disc.head[0].weight.copy_(torch.tensor([[0.0, 3.0, 0.0, 4.0]]))
    x = torch.randn(16, 4)
    gp = gradient_penalty(disc, x, torch.randn(16, 4), torch.Generator().manual_seed(0))
    assert gp.item() == pytest.approx((5.0 - 1.0) ** 2)


@pytest.mark.parametrize(
    ("action_space", "actions", "width"),
    [
        (spaces.Discrete(3, start=1), np.array([1, 3]), 4 + 3),
        (spaces.MultiDiscrete([3, 2], start=[-1, 0]), np.array([[-1, 1], [1, 0]]), 4 + 5),
        (spaces.Box(-1, 1, (2,)), np.zeros((2, 2), np.float32), 4 + 2),
    ],
)
def test_inputs_encode_each_action_space(action_space, actions, width) -> None:
    disc = Discriminator(spaces.Box(-1, 1, (4,)), action_space)
    x = disc.inputs(np.zeros((2, 4), np.float32), actions)
    assert x.shape == (2, width)
    assert disc(np.zeros((2, 4), np.float32), actions).shape == (2,)


def test_transition_state_and_image_discriminators() -> None:
    obs = spaces.Box(-1, 1, (4,))
    transition = Discriminator(obs, spaces.Discrete(2), reads="transition")
    assert transition.inputs(np.zeros((5, 4)), next_obs=np.ones((5, 4))).shape == (5, 8)
    with pytest.raises(UserError, match="next_obs"):
        transition(np.zeros((5, 4)))
    state = Discriminator(obs, spaces.Discrete(2), reads="state")
    assert state.inputs(np.zeros((5, 4))).shape == (5, 4) and state(np.zeros((5, 4))).shape == (5,)
    with pytest.raises(UserError, match="reads 'action'"):
        Discriminator(obs, spaces.Discrete(2), reads="action")
    image = Discriminator(spaces.Box(0, 255, (40, 80, 3), np.uint8), spaces.Discrete(2), seed=0)
    frames = np.random.default_rng(0).integers(0, 255, (3, 40, 80, 3), dtype=np.uint8)
    assert image(frames, np.array([0, 1, 1])).shape == (3,)


def test_normalization_standardises_by_the_given_statistics() -> None:
    disc = Discriminator(spaces.Box(-10, 10, (2,)), spaces.Discrete(2), hidden_sizes=())
    obs = np.array([[1.0, 10.0], [3.0, 30.0]], np.float32)
    disc.set_normalization(obs)
    x = disc.inputs(obs, np.array([0, 1]))
    assert x[:, :2].flatten().tolist() == pytest.approx([-1.0, -1.0, 1.0, 1.0], abs=1e-4)
    assert "obs_mean" in disc.state_dict()


def test_same_seed_same_weights() -> None:
    a = Discriminator(spaces.Box(-1, 1, (4,)), spaces.Discrete(2), seed=3)
    b = Discriminator(spaces.Box(-1, 1, (4,)), spaces.Discrete(2), seed=3)
    for (name, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        assert torch.equal(x, y), name


def test_learns_to_tell_the_expert_from_a_random_policy() -> None:
    env = gym.make_vec("CartPole-v1", num_envs=4)
    space = env.single_observation_space, env.single_action_space
    expert = collect(scripted_expert("cartpole"), env, n_episodes=4, seed=0)
    rand = collect(RandomPolicy(*space, seed=0), env, n_episodes=40, seed=1)
    eo = np.concatenate([t.obs[:-1] for t in expert])
    ea = np.concatenate([t.actions for t in expert])
    ro = np.concatenate([t.obs[:-1] for t in rand])
    ra = np.concatenate([t.actions for t in rand])
    disc = Discriminator(*space, seed=0)
    disc.set_normalization(eo)
    opt = torch.optim.Adam(disc.parameters(), 1e-3)
    g = torch.Generator().manual_seed(0)
    for _ in range(300):
        i = torch.randint(len(eo), (128,), generator=g).numpy()
        j = torch.randint(len(ro), (128,), generator=g).numpy()
        loss = discriminator_loss(disc(eo[i], ea[i]), disc(ro[j], ra[j]))
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        right = torch.cat([disc(eo, ea) > 0, disc(ro, ra) < 0]).float().mean()
    assert right > 0.85
