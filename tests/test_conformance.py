"""Every registered algorithm, on its own registered example (a small task, a tiny budget):

- the same seed gives the same policy;
- a saved policy (and a learned reward) loads and acts (pays) the same;
- a learner's checkpoint continues exactly, and a resumable imitation run stopped halfway
  continues (not again from the start) to the end of its budget.

The list of algorithms is the registry's: an algorithm registered is an algorithm checked.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

import apprentice.runs  # noqa: F401  (registers every algorithm)
from apprentice import registry
from apprentice.config import build_config
from apprentice.data import Dataset, collect
from apprentice.envs import make_vec
from apprentice.experts import resolve_expert
from apprentice.nn.policy import load_policy
from apprentice.registry import Algorithm, Task
from apprentice.rewards.learned import load_reward
from apprentice.rl.learner import load_learner
from apprentice.runs.imitation import build_learner, fit, settings
from learner_checks import assert_same_actions, assert_same_state

LEARNERS = registry.algorithms("learner")
LEARNING_FROM_DEMOS = registry.algorithms("imitation", "reward")


class Stopped(Exception):
    """The end of a session, halfway through a run."""


# -- RL learners ------------------------------------------------------------------------------
def _learner(algorithm: Algorithm, seed: int) -> Any:
    cls = registry.learner(algorithm.name)
    return cls(build_config(cls.config_class, list(algorithm.example.settings)), seed=seed)


@pytest.mark.parametrize("algorithm", LEARNERS, ids=lambda a: a.name)
def test_a_learner_is_reproducible_saves_and_resumes(algorithm: Algorithm, tmp_path: Path) -> None:
    env, steps = algorithm.example.env, algorithm.example.steps
    assert steps is not None, f"{algorithm.name}'s example names no steps"
    half = steps // 2
    runs = [_learner(algorithm, seed=3) for _ in range(2)]
    for learner in runs:
        learner.learn(env, half, progress=False)
    assert_same_state(*runs)  # the same seed, the same learner

    path = runs[0].save(tmp_path / "checkpoint")
    runs[0].learn(env, steps - half, progress=False)
    loaded = load_learner(path)
    assert type(loaded) is type(runs[0]) and loaded.config == runs[0].config
    loaded.learn(env, steps - half, progress=False)
    assert_same_state(runs[0], loaded)  # continued from the checkpoint: the same state

    policy = runs[0].policy
    assert_same_actions(policy, load_policy(policy.save(tmp_path / "policy")))


# -- imitation and reward learners ------------------------------------------------------------
@functools.cache
def _demos(env_id: str, expert: str, episodes: int, features: str | None) -> Dataset:
    kwargs: dict[str, Any] = {}
    if features is not None:
        from apprentice.rewards.features import FeatureReward, env_features

        wrap = functools.partial(FeatureReward, features=env_features(features))
        kwargs = {"wrappers": [wrap], "vectorization_mode": "sync"}
    env = make_vec(env_id, 1, **kwargs)
    try:
        policy = resolve_expert(
            expert, env.single_observation_space, env.single_action_space, env=env
        )
        trajs = collect(
            policy,
            env,
            n_episodes=episodes,
            seed=0,
            deterministic=True,
            record_infos=features is not None,
        )
        return Dataset.from_trajectories(trajs, env=env, env_id=env_id, expert=expert)
    finally:
        env.close()


def _fit(
    algorithm: Algorithm, seed: int, folder: Path | None = None, stop_at: int | None = None
) -> tuple[Any, Dataset, int]:
    """The example's run, as ``apprentice train`` makes it, and the calls it made to its
    expert and to its learner's callback; stopped at call ``stop_at``, if given."""
    example = algorithm.example
    if algorithm.takes_demos:
        assert example.expert is not None, f"{algorithm.name}'s example names no expert"
    # an algorithm that takes no demonstrations is checked on transitions of a random policy
    demos = _demos(example.env, example.expert or "random", example.demos, example.features)
    meta = demos.metadata
    config = settings(algorithm, list(example.settings))
    learner = build_learner(
        algorithm,
        config,
        list(example.settings),
        seed=seed,
        observation_space=meta.observation_space,
        action_space=meta.action_space,
    )
    expert = resolve_expert(
        example.expert or "random", meta.observation_space, meta.action_space, seed=seed
    )
    calls = [0]

    def count() -> None:
        calls[0] += 1
        if calls[0] == stop_at:
            raise Stopped

    labels = expert.act

    def act(obs: np.ndarray, *args: Any, **kwargs: Any) -> np.ndarray:
        count()
        return labels(obs, *args, **kwargs)

    expert.act = act  # type: ignore[method-assign]
    trained, _ = fit(
        algorithm,
        config,
        Task(
            env_id=example.env,
            demos=demos if algorithm.takes_demos else None,
            seed=seed,
            expert=expert,
            learner=learner,
            steps=example.steps or algorithm.steps(example.env, learner),
            folder=folder,
            callback=lambda lrn, metrics: count(),
            progress=False,
        ),
    )
    return trained, demos, calls[0]


@pytest.mark.parametrize("algorithm", LEARNING_FROM_DEMOS, ids=lambda a: a.name)
def test_an_algorithm_is_reproducible_and_its_policy_and_reward_save(
    algorithm: Algorithm, tmp_path: Path
) -> None:
    first, demos, _ = _fit(algorithm, seed=3)
    again, _, _ = _fit(algorithm, seed=3)
    assert_same_actions(first.policy, again.policy)  # the same seed, the same policy

    assert_same_actions(first.policy, load_policy(first.policy.save(tmp_path / "policy")))
    if first.reward is not None:
        saved = load_reward(first.reward.save(tmp_path / "reward", overwrite=False))
        again_saved = saved.save(tmp_path / "reward-again", overwrite=False)
        configs = [(f / "config.json").read_text() for f in (tmp_path / "reward", again_saved)]
        assert json.loads(configs[0]) == json.loads(configs[1])
        if callable(first.reward):  # a reward of transitions (not one read from the simulator)
            t = demos.transitions()
            np.testing.assert_allclose(
                saved(t.obs, t.actions, t.next_obs, t.terminated),
                first.reward(t.obs, t.actions, t.next_obs, t.terminated),
                rtol=1e-5,
                atol=1e-6,
            )
        else:
            a, b = (load_file(f / "model.safetensors") for f in (tmp_path / "reward", again_saved))
            assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


RESUMABLE = [a for a in LEARNING_FROM_DEMOS if a.resumable]


@pytest.mark.parametrize("algorithm", RESUMABLE, ids=lambda a: a.name)
def test_a_resumable_run_stopped_halfway_ends_where_an_uninterrupted_one_does(
    algorithm: Algorithm, tmp_path: Path
) -> None:
    whole, _, calls = _fit(algorithm, seed=5, folder=tmp_path / "whole")
    assert calls >= 2, f"{algorithm.name}'s example is too short to stop halfway"
    stop = calls // 2 + 1
    with pytest.raises(Stopped):
        _fit(algorithm, seed=5, folder=tmp_path / "run", stop_at=stop)
    assert any((tmp_path / "run").iterdir()), f"{algorithm.name} saved nothing to continue from"
    continued, _, after = _fit(algorithm, seed=5, folder=tmp_path / "run")
    assert after <= calls - stop // 2, "the rerun did not continue: it did the work again"
    assert continued.env_steps == whole.env_steps
    if algorithm.learner is None:  # rounds continue exactly
        assert_same_actions(whole.policy, continued.policy)
    # an RL learner in the loop restarts its envs from a seeded reset when it continues, as
    # every learn() call does (environments are not saved), so its run is not bit for bit the
    # uninterrupted one; its learner's own state is (test_a_learner_is_reproducible_...)


def test_every_example_is_a_command_of_the_cli() -> None:
    for algorithm in registry.algorithms():
        command = algorithm.example.command(algorithm.name, algorithm.kind)
        assert command.startswith("apprentice ") and algorithm.name in command
