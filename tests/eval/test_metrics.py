"""The metric registry: apprentice eval knows no metric by name, and normalizes by any headline."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.eval import Measured, metric, registered_metrics
from apprentice.eval import metrics as registry_module
from apprentice.eval.evaluate import evaluate
from apprentice.runs.evaluation import EvalArgs, evaluate_policy


def _episodes(policy: Any, env_id: str, episodes: int, **kwargs: Any) -> Measured:
    """A per-episode metric: each episode's length as its ``distance``."""
    env = make_vec(env_id, 1)
    result = evaluate(policy, env, episodes, seed=kwargs["seed"], deterministic=True)
    env.close()
    rows = [{"episode": i, "distance": float(n)} for i, n in enumerate(result.lengths)]
    median = float(sorted(result.lengths)[len(result.lengths) // 2])
    return Measured(
        figures={"distance": median},
        rows=[*rows, {"episode": "median", "distance": median}],
        data={"median": median},
    )


@pytest.fixture
def per_episode() -> Iterator[str]:
    registry_module.register_metric(
        "toy-episodes", summary="lengths", headline="distance", measure=_episodes, most_envs=1
    )
    yield "toy-episodes"
    registry_module._METRICS.pop("toy-episodes")


def test_the_shipped_metrics_are_registered_by_their_modules() -> None:
    assert set(registered_metrics()) == {"returns", "driving", "highway", "optimal-actions"}
    assert metric("driving").headline == "distance"
    with pytest.raises(UserError, match="--metrics: 'nope' is not one of returns"):
        metric("nope")


def test_a_per_episode_table_shows_the_score_under_its_headline(per_episode: str) -> None:
    args = EvalArgs(
        policy="scripted:cartpole",
        env="CartPole-v1",
        episodes=3,
        metrics=per_episode,
        expert="scripted:cartpole",
        deterministic=True,
    )
    report = evaluate_policy(args)
    assert report.title == "evaluation: toy-episodes"
    last = report.rows[-1]
    assert last["episode"] == "normalized" and last["distance"] == pytest.approx(1.0)
    assert report.data["normalized"] == pytest.approx(1.0)  # the expert is the policy
    assert report.data["references"]["expert"] == pytest.approx(500.0)


def test_optimal_actions_scores_the_share_of_states_whose_action_is_optimal() -> None:
    import numpy as np

    from apprentice.envs import make
    from apprentice.rl.planning import TabularPolicy, optimal_policy

    world = {"size": 3, "actions": 5, "goals": [[0, 2]], "features": "coords"}
    with make("apprentice/GridWorld-v0", **world) as env:
        mdp = env.unwrapped.mdp  # type: ignore[attr-defined]
    chosen = metric("optimal-actions")
    args = {"n_envs": 1, "seed": 0, "deterministic": True}
    best = chosen.measure(optimal_policy(mdp), "apprentice/GridWorld-v0", 1, **args, **world)
    assert best.figures == {"optimal_share": 1.0}
    stay = np.zeros((9, 5))
    stay[:, 4] = 1.0  # stay put: optimal on the goal (row 0, col 2) alone
    still = chosen.measure(TabularPolicy(stay), "apprentice/GridWorld-v0", 1, **args, **world)
    assert still.figures["optimal_share"] == pytest.approx(1 / 9)
    with pytest.raises(UserError, match="CartPole-v1 has no known dynamics"):
        chosen.measure(optimal_policy(mdp), "CartPole-v1", 1, **args)
