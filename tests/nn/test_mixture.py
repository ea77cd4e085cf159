"""MixturePolicy: probabilities, sampling frequencies, deterministic actions, save and load."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces

from apprentice.errors import UserError
from apprentice.nn import load_policy
from apprentice.nn.mixture import MixturePolicy
from apprentice.nn.torch_policy import TorchPolicy

OBS = spaces.Box(-1, 1, (2,), np.float32)
LINEAR = {"network": "mlp", "hidden_sizes": [], "activation": "tanh"}


def _linear(act_space: spaces.Space, w: list, b: list) -> TorchPolicy:
    policy = TorchPolicy(OBS, act_space, architecture=LINEAR)
    with torch.no_grad():
        policy.module.net[0].weight.copy_(torch.tensor(w))
        policy.module.net[0].bias.copy_(torch.tensor(b))
    return policy


def _softmax(z: np.ndarray) -> np.ndarray:
    e = np.exp(z - z.max(-1, keepdims=True))
    return e / e.sum(-1, keepdims=True)


def test_discrete_probabilities_are_the_weighted_average_and_sum_to_one() -> None:
    a = _linear(spaces.Discrete(3), [[1, 0], [0, 1], [1, 1]], [0.0, 0.5, -1.0])
    b = _linear(spaces.Discrete(3), [[-1, 2], [0, 0], [0.5, 0]], [1.0, 0.0, 0.0])
    mix = MixturePolicy([a, b], [1.0, 3.0])  # normalised to 0.25, 0.75
    obs = np.random.default_rng(0).uniform(-1, 1, (50, 2)).astype(np.float32)
    wa, wb = np.array([[1, 0], [0, 1], [1, 1]]), np.array([[-1, 2], [0, 0], [0.5, 0]])
    want = 0.25 * _softmax(obs @ wa.T + [0.0, 0.5, -1.0]) + 0.75 * _softmax(
        obs @ wb.T + [1.0, 0, 0]
    )
    probs = mix.action_probs(obs)
    assert probs == pytest.approx(want, abs=1e-6)
    assert probs.sum(-1) == pytest.approx(np.ones(50), abs=1e-12)
    assert np.array_equal(mix.act(obs, deterministic=True), want.argmax(-1))


def test_multidiscrete_marginals_sum_to_one_per_dimension() -> None:
    space = spaces.MultiDiscrete([3, 2], start=[-1, 0])
    a = _linear(space, np.eye(5, 2).tolist(), [0.0] * 5)
    b = _linear(space, np.ones((5, 2)).tolist(), [0.1 * i for i in range(5)])
    mix = MixturePolicy([a, b], [0.5, 0.5], seed=0)
    obs = np.random.default_rng(1).uniform(-1, 1, (20, 2)).astype(np.float32)
    probs = mix.action_probs(obs)
    assert probs[:, :3].sum(-1) == pytest.approx(np.ones(20))
    assert probs[:, 3:].sum(-1) == pytest.approx(np.ones(20))
    acts = mix.act(obs)
    assert acts.shape == (20, 2) and all(space.contains(x) for x in acts)


def test_sampling_draws_each_component_by_its_weight() -> None:
    # two components that are (almost) certain of different actions
    a = _linear(spaces.Discrete(2), [[0, 0], [0, 0]], [20.0, -20.0])
    b = _linear(spaces.Discrete(2), [[0, 0], [0, 0]], [-20.0, 20.0])
    mix = MixturePolicy([a, b], [0.3, 0.7], seed=0)
    acts = mix.act(np.zeros((20000, 2), np.float32))
    assert acts.mean() == pytest.approx(0.7, abs=0.01)


def test_box_mixture_acts_with_the_weighted_mean_when_deterministic() -> None:
    box = spaces.Box(-5, 5, (1,), np.float32)
    a = _linear(box, [[1.0, 0.0]], [0.0])
    b = _linear(box, [[0.0, 1.0]], [1.0])
    mix = MixturePolicy([a, b], [0.2, 0.8])
    obs = np.array([[1.0, 2.0], [0.5, -0.5]], np.float32)
    assert mix.act(obs, deterministic=True)[:, 0] == pytest.approx(
        0.2 * obs[:, 0] + 0.8 * (obs[:, 1] + 1)
    )
    with pytest.raises(UserError, match="Discrete"):
        mix.action_probs(obs)


def test_save_and_load_give_identical_actions(tmp_path) -> None:
    rng = np.random.default_rng(0)
    parts = [TorchPolicy(OBS, spaces.Discrete(3), seed=s) for s in range(3)]
    mix = MixturePolicy(parts, [0.5, 0.25, 0.25], seed=7)
    mix.save(tmp_path / "mix")
    loaded = load_policy(tmp_path / "mix")
    assert isinstance(loaded, MixturePolicy)
    assert loaded.weights.tolist() == [0.5, 0.25, 0.25]
    obs = rng.uniform(-1, 1, (300, 2)).astype(np.float32)
    assert np.array_equal(loaded.action_probs(obs), mix.action_probs(obs))
    assert np.array_equal(loaded.act(obs, deterministic=True), mix.act(obs, deterministic=True))
    loaded.seed(3)
    mix.seed(3)
    assert np.array_equal(loaded.act(obs), mix.act(obs))


@pytest.mark.parametrize(
    ("weights", "words"),
    [([1.0], "2 components"), ([-1.0, 2.0], "non-negative"), ([0.0, 0.0], "positive sum")],
)
def test_bad_weights_are_user_errors(weights: list, words: str) -> None:
    parts = [TorchPolicy(OBS, spaces.Discrete(2), seed=s) for s in range(2)]
    with pytest.raises(UserError, match=words):
        MixturePolicy(parts, weights)


def test_components_must_share_spaces() -> None:
    with pytest.raises(UserError, match="same spaces"):
        MixturePolicy(
            [TorchPolicy(OBS, spaces.Discrete(2)), TorchPolicy(OBS, spaces.Discrete(3))], [0.5, 0.5]
        )
