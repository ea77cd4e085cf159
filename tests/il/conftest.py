"""Shared experts for the imitation tests."""

from __future__ import annotations

import pytest
from filelock import FileLock

from apprentice.nn import Policy, load_policy
from apprentice.rl import PPO


@pytest.fixture(scope="session")
def ppo_cartpole(tmp_path_factory: pytest.TempPathFactory) -> Policy:
    """A PPO CartPole-v1 expert (100k steps, seed 0: the quickstart's), trained once per session.

    Unlike the scripted controller, one of its episodes is not enough for behaviour cloning.
    The pytest-xdist workers share it: the first trains and saves it, the others load it.
    """
    shared = tmp_path_factory.getbasetemp().parent / "ppo-cartpole"
    with FileLock(f"{shared}.lock"):
        if not (shared / "config.json").is_file():
            PPO(seed=0).learn("CartPole-v1", 100_000, progress=False).save(shared)
    return load_policy(shared)
