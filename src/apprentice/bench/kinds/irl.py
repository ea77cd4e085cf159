"""The ``irl`` kind: a reward learner on a world the suite names, as ``apprentice train`` runs it.

A cell's task is a world: an env id, or a name of ``[references.worlds]``, which gives the env
id and its keyword arguments (a grid's goals, features and horizon). For each seed the world's
expert (``[references] expert``: ``optimal``, the optimal policy of the true reward of a world
with known dynamics, or ``scripted:NAME``) records demonstrations, its first reset seeded with
the cell's seed, most likely actions; a cell takes the first ``demos`` of them, trains the
registered algorithm through :func:`apprentice.runs.imitation.fit` (what ``apprentice train
ALGO`` calls, after the algorithm's own ``check``) with the same seed, and measures the policy
it hands back by a metric of :mod:`apprentice.eval.metrics` (``[references] metrics``:
``returns`` for the true return, ``optimal-actions`` for the share of states whose action is
optimal). The score is the metric's headline figure, or with ``[references] normalize = true``
that figure normalized between a uniformly random policy (0) and the expert (1).

The result holds the metric's figures, the same figures under each of ``[references.conditions]``
(named ``CONDITION_FIGURE``: the sensor car from jittered starts), the algorithm's own figures
as ``train.json`` holds them (apprenticeship learning's margins per iteration and
``||mu_E - mu_mix||``, NEAT-IRL's generations and agreement with the demonstrations), its
training time and, on a tabular world, ``goals_demonstrated``: how many of the world's
best-rewarded states the expert heads to from the demonstrations' starts (from demonstrations
that all head to one goal, no learner can tell where another is).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from apprentice.bench.kinds.common import (
    MEASURING,
    cell_learner,
    check_measuring,
    check_tasks,
    measure,
)
from apprentice.bench.suite import CellKind, register_kind
from apprentice.errors import UserError

if TYPE_CHECKING:
    from apprentice.bench.suite import Cell, Suite

OPTIMAL = "optimal"
"""``[references] expert``: the optimal policy of a world with known dynamics."""


def world(suite: Suite, task: str) -> tuple[str, dict[str, Any]]:
    """The env id and keyword arguments of the task ``task`` (a world's name, or an env id)."""
    worlds = suite.references.get("worlds", {})
    if task not in worlds:
        return task, {}
    kwargs = dict(worlds[task])
    return str(kwargs.pop("env")), kwargs


def _check_irl(suite: Suite, where: str) -> None:
    from apprentice import registry
    from apprentice.envs import make
    from apprentice.envs.tabular import tabular_mdp
    from apprentice.runs import imitation

    refs = suite.references
    for name in ("worlds", "conditions"):
        table = refs.get(name, {})
        if not isinstance(table, Mapping) or not all(
            isinstance(v, Mapping) for v in table.values()
        ):
            raise UserError(
                f"{where}: [references] {name} is a table of tables, e.g. "
                f"[references.{name}.NAME] ..."
            )
    for name, kwargs in refs.get("worlds", {}).items():
        if not isinstance(kwargs.get("env"), str):
            raise UserError(f"{where}: [references.worlds.{name}] needs env = 'ENV-ID'")
    expert = str(refs.get("expert", OPTIMAL))
    if expert != OPTIMAL and not expert.startswith("scripted:"):
        raise UserError(f"{where}: [references] expert is {OPTIMAL!r} or 'scripted:NAME'")
    if not isinstance(refs.get("normalize", False), bool):
        raise UserError(f"{where}: [references] normalize is true or false")
    check_measuring(suite, where)
    spaces: tuple[Any, Any] | None = None  # the first world's, for the RL learners' checks
    for task in dict.fromkeys(suite.grid["task"] + suite.quick.get("task", ())):
        env_id, kwargs = world(suite, str(task))
        check_tasks((env_id,), where)
        conditions: list[Mapping[str, Any]] = [{}, *refs.get("conditions", {}).values()]
        for extra in conditions:
            try:
                with make(env_id, **kwargs, **extra) as env:
                    if expert == OPTIMAL:
                        tabular_mdp(env)
                    spaces = spaces or (env.observation_space, env.action_space)
            except UserError as exc:
                raise UserError(f"{where}: task {task!r}: {exc}") from exc
            except TypeError as exc:  # an env's own keyword arguments
                raise UserError(f"{where}: task {task!r}: {env_id} refuses {exc}") from exc
    for name in suite.grid["learner"] + suite.quick.get("learner", ()):
        given = suite.settings_for(name)
        items = given.get("set", [])
        if not isinstance(items, list) or not all(isinstance(i, str) for i in items):
            raise UserError(f"{where}: [settings.{name}] set is a list of 'FIELD=VALUE'")
        try:
            algorithm = registry.get(str(given.get("algo", name)), "reward")
            config = imitation.settings(algorithm, items)
            if spaces is not None:  # learner.* items name the RL learner's fields
                cell_learner(algorithm, config, items, spaces, 0)
        except UserError as exc:
            raise UserError(f"{where}: learner {name!r}: {exc}") from exc
    if any(k < 1 for k in suite.grid["demos"] + suite.quick.get("demos", ())):
        raise UserError(f"{where}: [grid] demos are numbers of episodes, at least 1")
    if suite.peers:
        raise UserError(f"{where}: [[peers]] irl cells run apprentice's algorithms only")


def _expert(spec: str, env: Any, seed: int) -> Any:
    from apprentice.envs.tabular import tabular_mdp
    from apprentice.experts import resolve_expert
    from apprentice.rl.planning import optimal_policy

    if spec == OPTIMAL:
        return optimal_policy(tabular_mdp(env))
    return resolve_expert(spec, env.observation_space, env.action_space, seed=seed)


def _prepare_irl(suite: Suite, cell: Cell, cached: Mapping[str, Any] | None) -> dict[str, Any]:
    """The world's demonstrations for the cell's seed (and, to normalize, the two references)."""
    from apprentice.data import Dataset, collect
    from apprentice.envs import make
    from apprentice.nn import RandomPolicy

    refs = suite.references
    env_id, kwargs = world(suite, str(cell.params["task"]))
    seed, spec = int(cell.params["seed"]), str(refs.get("expert", OPTIMAL))
    most = max(suite.grid["demos"] + suite.quick.get("demos", ()))
    shared: dict[str, Any] = dict(cached or {})
    with make(env_id, **kwargs) as env:
        expert = _expert(spec, env, seed)
        trajs = collect(expert, env, n_episodes=most, seed=seed, deterministic=True)
        shared["demos"] = Dataset.from_trajectories(trajs, env=env, env_id=env_id, expert=spec)
        mdp = getattr(env.unwrapped, "mdp", None)
        uniform = RandomPolicy(env.observation_space, env.action_space, seed=0)
    if mdp is not None and mdp.reward is not None:
        shared["goals"] = _goals_headed_to(mdp, expert, [int(t.obs[0]) for t in trajs])
    if refs.get("normalize", False) and "random" not in shared:
        shared["random"] = measure(uniform, env_id, refs, kwargs)["headline"]
        top = refs.get("expert_score")
        shared["expert"] = measure(expert, env_id, refs, kwargs)["headline"] if top is None else top
    return shared


def _goals_headed_to(mdp: Any, expert: Any, starts: list[int]) -> list[int]:
    """From each start, the best-rewarded state the expert reaches first (-1: none), in order.

    Follows the expert's most likely action and the most likely next state for at most
    ``n_states`` steps.
    """
    goals = set(np.flatnonzero(mdp.reward == mdp.reward.max()).tolist())
    headed = []
    for s in starts:
        for _ in range(mdp.n_states):
            if s in goals:
                break
            action = int(np.asarray(expert.act(np.array([s]), deterministic=True)).reshape(-1)[0])
            s = int(mdp.transitions[s, action].argmax())
        headed.append(s if s in goals else -1)
    return headed


def _run_irl(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    """Train the cell's learner as ``apprentice train`` does; measure it (module docstring)."""
    from apprentice import registry
    from apprentice.registry import Task
    from apprentice.runs.imitation import fit, settings

    refs = suite.references
    env_id, kwargs = world(suite, str(cell.params["task"]))
    algorithm = registry.get(str(cell.settings.get("algo", cell.params["learner"])), "reward")
    items = list(cell.settings.get("set", []))
    config = settings(algorithm, items)
    k, seed = int(cell.params["demos"]), int(cell.params["seed"])
    demos = shared["demos"].take(k)
    if algorithm.check is not None:
        algorithm.check(config, env_id, demos, kwargs)
    meta = demos.metadata
    task = Task(
        env_id=env_id,
        env_kwargs=kwargs,
        demos=demos,
        seed=seed,
        learner=(
            learner := cell_learner(
                algorithm, config, items, (meta.observation_space, meta.action_space), seed
            )
        ),
        steps=algorithm.steps(env_id, learner),
        progress=False,
    )
    trained, train_s = fit(algorithm, config, task)
    out: dict[str, Any] = dict(trained.figures)
    measured = measure(trained.policy, env_id, refs, kwargs)
    headline = measured.pop("headline")
    for name, extra in refs.get("conditions", {}).items():
        there = measure(trained.policy, env_id, refs, {**kwargs, **extra})
        there.pop("headline")
        measured.update({f"{name}_{figure}": value for figure, value in there.items()})
    clash = sorted(set(out) & set(measured))
    if clash:
        raise RuntimeError(
            f"{algorithm.name} reports {clash[0]!r}, a figure the metric measures too"
        )
    out.update(measured)
    out["score"] = headline
    if refs.get("normalize", False):
        gap = float(shared["expert"]) - float(shared["random"])
        if gap == 0:
            raise UserError(f"{cell.params['task']}: the expert scores what a random policy does")
        out.update(random=shared["random"], expert=shared["expert"])
        out["score"] = (headline - float(shared["random"])) / gap
    if "goals" in shared:
        out["goals_demonstrated"] = len({g for g in shared["goals"][:k] if g >= 0})
    out.update(env_steps=int(trained.env_steps), train_s=train_s)
    return out


def _task_seed_group(cell: Cell) -> str:
    return f"{cell.params['task']}-seed{cell.params['seed']}"


register_kind(
    CellKind(
        name="irl",
        summary="a reward learner (inverse RL) trained as `apprentice train` trains it on a "
        "named world, from its expert's demonstrations of each seed; scored by a metric (the "
        "true return, the share of states with an optimal action), with the algorithm's own "
        "figures (margins, generations)",
        axes={"task": str, "learner": str, "demos": int, "seed": int},
        required=("task", "learner", "demos", "seed"),
        settings={
            "algo": "the registered reward learner this grid learner runs (default: its "
            "name); a variant such as apprenticeship's max-margin is algo = 'apprenticeship' "
            "with its own set",
            "set": "FIELD=VALUE settings, as `apprentice train ALGO --set`",
        },
        references={
            "worlds": "[references.worlds.NAME]: a task NAME's env = 'ENV-ID' and the env's "
            "keyword arguments (goals, features, horizon, ...); a task not named here is an "
            "env id",
            "expert": f"who demonstrates: {OPTIMAL!r} (the optimal policy of a world with "
            "known dynamics; default) or scripted:NAME",
            "normalize": "score the headline figure between a random policy (0) and the "
            "expert (1) (default false: the figure itself)",
            "conditions": "[references.conditions.NAME]: keyword arguments of the world under "
            "which the policy is measured again, its figures named NAME_FIGURE",
            **MEASURING,
        },
        metric="score",
        check=_check_irl,
        run=_run_irl,
        group=_task_seed_group,
        prepare=_prepare_irl,
    )
)
