"""LearnedReward: rewards from a network in a form, save -> load gives the same rewards."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium import spaces

from apprentice.errors import DataError, UserError
from apprentice.nn import RandomPolicy
from apprentice.rewards import Discriminator, LearnedReward, load_reward

OBS = spaces.Box(-1, 1, (3,))


def _batch(n: int = 16) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    return rng.normal(size=(n, 3)).astype(np.float32), rng.integers(0, 2, n)


@pytest.mark.parametrize("form", ["positive", "logit", "negative"])
def test_reward_is_the_form_of_the_logits_minus_the_offset(form: str) -> None:
    net = Discriminator(OBS, spaces.Discrete(2), seed=0)
    obs, actions = _batch()
    reward = LearnedReward(net, form=form, offset=0.25)
    with torch.no_grad():
        z = net(obs, actions)
    expected = {
        "positive": torch.nn.functional.softplus(z),
        "logit": z,
        "negative": -torch.nn.functional.softplus(-z),
    }[form] - 0.25
    got = reward(obs, actions, obs, np.zeros(len(obs), bool))
    assert got.dtype == np.float32
    assert got.tolist() == pytest.approx(expected.tolist(), abs=1e-6)


def test_a_snapshot_does_not_follow_later_training() -> None:
    net = Discriminator(OBS, spaces.Discrete(2), seed=0)
    obs, actions = _batch()
    reward = LearnedReward(net)
    before = reward(obs, actions, obs, np.zeros(len(obs), bool))
    with torch.no_grad():
        for p in net.parameters():
            p.add_(1.0)
    assert reward(obs, actions, obs, np.zeros(len(obs), bool)).tolist() == before.tolist()


@pytest.mark.parametrize("reads", ["state-action", "transition", "state"])
def test_save_load_gives_identical_rewards(reads: str, tmp_path: Path) -> None:
    net = Discriminator(OBS, spaces.Discrete(2), reads=reads, hidden_sizes=(8,), seed=1)
    net.set_normalization(np.random.default_rng(1).normal(size=(50, 3)))
    reward = LearnedReward(net, form="positive", offset=-0.5, source="gail")
    reward.save(tmp_path / "reward")
    loaded = load_reward(tmp_path / "reward")
    assert (loaded.form, loaded.offset, loaded.source) == ("positive", -0.5, "gail")
    obs, actions = _batch()
    done = np.zeros(len(obs), bool)
    assert (
        loaded(obs, actions, obs[::-1].copy(), done).tolist()
        == reward(obs, actions, obs[::-1].copy(), done).tolist()
    )
    with pytest.raises(UserError, match="already exists"):
        reward.save(tmp_path / "reward")


def test_load_errors_name_the_folder(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="not a reward folder"):
        load_reward(tmp_path)
    RandomPolicy(OBS, spaces.Discrete(2)).save(tmp_path / "policy")
    with pytest.raises(UserError, match="not a learned reward"):
        load_reward(tmp_path / "policy")
    LearnedReward(Discriminator(OBS, spaces.Discrete(2), seed=0)).save(tmp_path / "r")
    config = (
        (tmp_path / "r" / "config.json")
        .read_text()
        .replace('"reads": "state-action"', '"reads": 3')
    )
    (tmp_path / "r" / "config.json").write_text(config)
    with pytest.raises(DataError, match="config.json"):
        load_reward(tmp_path / "r")
