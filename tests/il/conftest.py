"""Shared experts for the imitation tests."""

from __future__ import annotations

import pytest

from apprentice.nn import Policy
from apprentice.rl import PPO


@pytest.fixture(scope="session")
def ppo_cartpole() -> Policy:
    """A PPO CartPole-v1 expert (100k steps, seed 0: the quickstart's), trained once per session.

    Unlike the scripted controller, one of its episodes is not enough for behaviour cloning.
    """
    return PPO(seed=0).learn("CartPole-v1", 100_000, progress=False)
