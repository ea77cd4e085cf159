"""The ``imitation`` kind: an imitation or reward learner from a task expert's demonstrations.

A cell runs what ``apprentice train ALGO`` runs (:mod:`apprentice.runs.imitation`'s settings,
learner and ``fit``) on the first ``demos`` episodes of the task's expert, and is scored by
the expert-normalized figure of the suite's metric. A peer library's cells run its own script in
its own Python on the same demonstrations (the GAIL paper's protocol).

A grid learner whose settings name a ``policy`` is a reference row: that policy (the suite's
expert, ``random``, ``constant:ACTION``, ``scripted:NAME`` or a saved one) scored as it is, as
``apprentice eval`` scores it, with the same metric, so a learner's figures can be read beside
the expert's and beside a policy that always takes one action.

A cell's result holds every figure of the metric (``collision_rate``, ``distance``, ...), the
``normalized`` score, ``of_expert`` (the headline figure over the expert's: a distance's share),
``train_s``, ``eval_s`` (the scoring's seconds), ``env_steps`` and ``figures`` (the algorithm's
own, as ``train.json`` holds them: feature MaxEnt's weights and gaps, BC's epochs). A learner
warm-started by BC (GAIL's ``bc``) adds its warm start's figures, scored the same way, as
``start_FIGURE`` (``start_distance``, ``start_normalized``): BC pretraining alone, from the same
run.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from apprentice.bench.kinds.common import (
    CHECK_EPISODES,
    EVAL_EPISODES,
    MEASURING,
    THRESHOLD,
    Curve,
    cell_folder,
    cell_learner,
    check_measuring,
    check_tasks,
    load_files,
    measure,
    normalized,
    peer_python,
    policy_files,
    random_policy,
    run_script,
    task_group,
)
from apprentice.bench.suite import CellKind, register_kind
from apprentice.errors import UserError

if TYPE_CHECKING:
    from apprentice.bench.suite import Cell, Suite


EXPERT = "expert"
"""A ``policy`` setting: the suite's expert (``[references] expert``) scored as a row."""
IMITATION_SETTINGS = {
    "policy": "score this policy as it is, in place of training one: expert (the suite's), "
    "random, constant:ACTION, scripted:NAME or a policy folder (it takes no other setting)",
    "algo": "the registered algorithm this grid learner runs (default: its name); a variant "
    "such as bc-cnn is algo = 'bc' with its own set",
    "steps": "env steps of the RL learner in the loop (default: the learner's)",
    "set": "FIELD=VALUE settings, as `apprentice train ALGO --set` takes them",
    "preset": "a preset of the learner (`apprentice train ALGO --preset`)",
    "check_every": "a learning-curve point every this many env steps (learners in the loop)",
}
IMITATION_REFERENCES = {
    "expert": "preset (each task's preset expert, `apprentice expert train TASK`) or scripted:NAME",
    "demo_episodes": "expert episodes recorded per task (default: the most the grid asks)",
    "features": "record these features in the demonstrations (driving, or module:function), "
    "as `apprentice demos collect --features` (feature MaxEnt IRL reads them)",
    **MEASURING,
}


def _expert_task(task: str) -> str:
    """The task whose expert demonstrates ``task``: a fixed-horizon variant's base task."""
    prefix = "apprentice/FixedHorizon"
    return task[len(prefix) :] if task.startswith(prefix) else task


def _check_imitation(suite: Suite, where: str) -> None:
    from apprentice import registry
    from apprentice.envs import make
    from apprentice.runs import imitation

    check_tasks(suite.grid["task"] + suite.quick.get("task", ()), where)
    learners = suite.grid["learner"] + suite.quick.get("learner", ())
    for name in learners:
        given = suite.settings_for(name)
        if "policy" in given:
            _check_policy(suite, name, given, where)
            continue
        try:
            algorithm = registry.get(str(given.get("algo", name)), "imitation", "reward")
        except UserError as exc:
            raise UserError(f"{where}: learner {name!r}: {exc}") from exc
        items = given.get("set", [])
        if not isinstance(items, list) or not all(isinstance(i, str) for i in items):
            raise UserError(f"{where}: [settings.{name}] set is a list of 'FIELD=VALUE'")
        try:
            config = imitation.settings(algorithm, items, given.get("preset"))
            if algorithm.learner is not None:  # learner.* items name the learner's fields
                task = (given.get("tasks") or suite.grid["task"])[0]  # one its cells run on
                with make(task) as env:
                    spaces = env.observation_space, env.action_space
                cell_learner(algorithm, config, items, spaces, 0, given.get("preset"))
        except UserError as exc:
            raise UserError(f"{where}: [settings.{name}]: {exc}") from exc
        for key in ("steps", "check_every"):
            if key in given and (not isinstance(given[key], int) or given[key] < 1):
                raise UserError(f"{where}: [settings.{name}] {key} must be a positive integer")
            if key in given and algorithm.learner_steps is None:
                raise UserError(
                    f"{where}: [settings.{name}] {key}: {name} has no RL learner in the loop "
                    "that a run gives env steps"
                )
    expert = suite.references.get("expert", "preset")
    if expert != "preset" and not str(expert).startswith("scripted:"):
        raise UserError(f"{where}: [references] expert is 'preset' or 'scripted:NAME'")
    check_measuring(suite, where)
    if "features" in suite.references:
        from apprentice.rewards.features import env_features

        try:
            env_features(str(suite.references["features"]))
        except UserError as exc:
            raise UserError(f"{where}: [references] features: {exc}") from exc
    demos = suite.grid["demos"] + suite.quick.get("demos", ())
    if any(k < 1 for k in demos):
        raise UserError(f"{where}: [grid] demos are numbers of episodes, at least 1")
    most = suite.references.get("demo_episodes", max(demos))
    if most < max(demos):
        raise UserError(f"{where}: [references] demo_episodes {most} < the grid's {max(demos)}")
    for peer in suite.peers:
        if peer.lib not in PEER_SCRIPTS:
            raise UserError(
                f"{where}: [[peers]] lib {peer.lib!r}: apprentice runs {', '.join(PEER_SCRIPTS)}"
            )
        for entry in peer.learners:
            ours, _, theirs = entry.partition("=")
            if ours not in learners:
                raise UserError(
                    f"{where}: [[peers]] {peer.lib} learner {ours!r} is not in the grid's learners"
                )
            if (theirs or ours) not in PEER_SCRIPTS[peer.lib]:
                raise UserError(
                    f"{where}: [[peers]] {peer.lib} has no {theirs or ours!r} here; it runs "
                    f"{', '.join(PEER_SCRIPTS[peer.lib])}"
                )


def _check_policy(suite: Suite, name: str, given: Mapping[str, Any], where: str) -> None:
    """A reference row's policy: alone in its settings, and one that can act in each task."""
    from apprentice.bench.suite import TASKS
    from apprentice.envs import make
    from apprentice.experts import resolve_expert

    spec = given["policy"]
    extra = sorted(set(given) - {"policy", TASKS})
    if extra:
        raise UserError(
            f"{where}: [settings.{name}] policy is scored as it is, with no {extra[0]!r}; give "
            "a trained row its own learner"
        )
    if not isinstance(spec, str) or not spec or spec == "human":
        raise UserError(
            f"{where}: [settings.{name}] policy: expert, random, constant:ACTION, "
            f"scripted:NAME or a policy folder, got {spec!r}"
        )
    if spec == EXPERT:
        return
    for task in dict.fromkeys(given.get(TASKS, suite.grid["task"] + suite.quick.get("task", ()))):
        with make(task) as env:
            try:
                resolve_expert(spec, env.observation_space, env.action_space, env=env)
            except UserError as exc:
                raise UserError(f"{where}: [settings.{name}] policy on {task}: {exc}") from exc


def _prepare_imitation(
    suite: Suite, cell: Cell, cached: Mapping[str, Any] | None
) -> dict[str, Any]:
    """The task's expert (trained once), its demonstrations and the two reference returns."""
    from apprentice.data import Dataset, collect
    from apprentice.envs import make_vec
    from apprentice.experts import resolve_expert
    from apprentice.runs.expert import ExpertArgs, train_expert

    task = str(cell.params["task"])
    refs = suite.references
    source = str(refs.get("expert", "preset"))
    if cached is not None:
        shared = dict(cached)
        expert = load_files(shared["files"]) if shared.get("files") else None
    else:
        shared = {"expert_source": source}
        expert = None
    if expert is None:
        if source == "preset":
            with tempfile.TemporaryDirectory(prefix="apprentice-bench-expert-") as tmp:
                base = _expert_task(task)
                train_expert(ExpertArgs(env=base, seed=0), Path(tmp) / "run", progress=False)
                shared["files"] = policy_files(Path(tmp) / "run" / "policy")
            expert = load_files(shared["files"])
        else:
            env = make_vec(task, 1)
            expert = resolve_expert(
                source, env.single_observation_space, env.single_action_space, env=env
            )
            env.close()
            shared["files"] = {}
    if "random" not in shared:
        shared["random"] = measure(random_policy(task), task, refs)["headline"]
        shared["expert"] = refs.get("expert_score", measure(expert, task, refs)["headline"])
    grid_demos = max(suite.grid["demos"] + suite.quick.get("demos", ()))
    n = int(refs.get("demo_episodes", grid_demos))
    kwargs: dict[str, Any] = {}
    if "features" in refs:
        import functools

        from apprentice.rewards.features import FeatureReward, env_features

        phi = env_features(str(refs["features"]))
        kwargs = {"wrappers": [functools.partial(FeatureReward, features=phi)]}
        kwargs["vectorization_mode"] = "sync"
    env = make_vec(task, 1, **kwargs)
    try:
        trajs = collect(
            expert, env, n_episodes=n, seed=0, deterministic=True, record_infos=bool(kwargs)
        )
        shared["demos"] = Dataset.from_trajectories(trajs, env=env, env_id=task, expert=source)
    finally:
        env.close()
    return shared


def _task_expert(shared: Mapping[str, Any], meta: Any, seed: int) -> Any:
    """The task's expert, as its group prepared it (a preset's files or ``scripted:NAME``)."""
    expert = load_files(shared["files"]) if shared.get("files") else None
    if expert is None:
        from apprentice.experts import resolve_expert

        expert = resolve_expert(
            str(shared["expert_source"]), meta.observation_space, meta.action_space, seed=seed
        )
    return expert


def _scored(policy: Any, task: str, suite: Suite, shared: Mapping[str, Any]) -> dict[str, Any]:
    """A policy's figures by the suite's metric, its scores and the seconds they took."""
    start = time.perf_counter()
    figures = measure(policy, task, suite.references)
    out: dict[str, Any] = {
        **figures,
        "normalized": normalized(figures["headline"], shared),
        "random": shared["random"],
        "expert": shared["expert"],
        "eval_s": time.perf_counter() - start,
    }
    if float(shared["expert"]) != 0:
        out["of_expert"] = figures["headline"] / float(shared["expert"])
    return out


def _run_policy(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    """A reference row: its policy scored as ``apprentice eval POLICY TASK`` scores it."""
    from apprentice.envs import make
    from apprentice.experts import resolve_expert

    task, seed, spec = str(cell.params["task"]), int(cell.params["seed"]), cell.settings["policy"]
    if spec == EXPERT:
        policy = _task_expert(shared, shared["demos"].metadata, seed)
    else:
        with make(task) as env:  # a scripted controller is built for the task
            policy = resolve_expert(
                str(spec), env.observation_space, env.action_space, seed=seed, env=env
            )
    return {**_scored(policy, task, suite, shared), "env_steps": 0, "train_s": 0.0}


def _run_imitation(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    """Train the cell's learner as ``apprentice train`` does; score it."""
    lib = str(cell.params.get("lib", "apprentice"))
    if lib != "apprentice":
        return _run_peer(suite, cell, shared)
    if "policy" in cell.settings:
        return _run_policy(suite, cell, shared)
    from apprentice import registry
    from apprentice.registry import Task
    from apprentice.runs.imitation import fit, settings

    task, given = str(cell.params["task"]), cell.settings
    algorithm = registry.get(str(given.get("algo", cell.params["learner"])), "imitation", "reward")
    items = list(given.get("set", []))
    config = settings(algorithm, items, given.get("preset"))
    demos = shared["demos"].take(int(cell.params["demos"]))
    seed = int(cell.params["seed"])
    meta = demos.metadata
    spaces = meta.observation_space, meta.action_space
    learner = cell_learner(algorithm, config, items, spaces, seed, given.get("preset"))
    curve, folder = None, None
    if "check_every" in given:
        every = int(given["check_every"])
        # a learner that checkpoints every N env steps: at the curve's points, so a resumed
        # cell keeps its curve and its clock
        if algorithm.resumable and hasattr(config, "checkpoint_every"):
            folder = cell_folder(cell)
            config = replace(config, checkpoint_every=every)
        curve = Curve(task, shared, every, None if folder is None else folder / "curve.json")
    expert = _task_expert(shared, meta, seed)
    trained, train_s = fit(
        algorithm,
        config,
        Task(
            env_id=task,
            demos=demos,
            seed=seed,
            expert=expert,
            learner=learner,
            steps=given.get("steps") or algorithm.steps(task, learner),
            progress=False,
            callback=curve,
            folder=folder,
        ),
    )
    if curve is not None:  # evaluations out; the runs before a resumed one's in
        curve.settle(trained.env_steps)
        train_s += curve.before - curve.eval_s
    out: dict[str, Any] = {
        **_scored(trained.policy, task, suite, shared),
        "env_steps": trained.env_steps,
        "train_s": train_s,
        "figures": dict(trained.figures),
    }
    if trained.start_policy is not None:  # a BC warm start alone, scored the same way
        start = _scored(trained.start_policy, task, suite, shared)
        out.update({f"start_{k}": v for k, v in start.items() if k not in ("random", "expert")})
    if curve is not None:
        out["curve"] = curve.points
        out["reached"] = curve.reached
    return out


PEER_SCRIPTS: dict[str, dict[str, str]] = {
    "imitation": {
        "bc": "imitation_bc_dagger.py",
        "dagger": "imitation_bc_dagger.py",
        "gail": "imitation_adversarial.py",
        "airl": "imitation_adversarial.py",
        "sqil": "imitation_adversarial.py",
    }
}
"""Peer libraries apprentice can run cells of: lib -> learner -> its script (package data)."""


def _run_peer(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    """A peer library's cell: its script, in its Python, on the same demonstrations."""
    from importlib import resources

    from apprentice.data import export_npz

    lib, name = str(cell.params["lib"]), str(cell.params["learner"])
    python = peer_python(lib)
    if python is None or not Path(python).is_file():
        raise UserError(
            f"{lib} cells need its Python: give --peer {lib}=PATH/TO/VENV/bin/python "
            "(benchmarks/peers/README.md sets one up)"
        )
    task, k, seed = str(cell.params["task"]), int(cell.params["demos"]), int(cell.params["seed"])
    episodes = int(suite.references.get("eval_episodes", EVAL_EPISODES))
    script = resources.files("apprentice.bench").joinpath("peers", PEER_SCRIPTS[lib][name])
    demos = shared["demos"].take(k)
    with tempfile.TemporaryDirectory(prefix="apprentice-bench-peer-") as tmp:
        npz = export_npz(demos, Path(tmp) / "demos.npz")
        out = Path(tmp) / "peer.json"
        expert_dir = Path(tmp) / "expert"
        expert_dir.mkdir()
        for fname, data in shared["files"].items():
            (expert_dir / fname).write_bytes(data)
        if PEER_SCRIPTS[lib][name] == "imitation_bc_dagger.py":
            args = [
                *("--env", task, "--demos", str(npz), "--expert", str(expert_dir)),
                *("--n-traj", str(k), "--seeds", str(seed), "--algos", name),
            ]
        else:
            steps = cell.settings.get("steps", 300_000)
            every = cell.settings.get("check_every", steps)
            args = [
                *("--env", task, "--demos", str(npz), "--n-traj", str(k), "--algo", name),
                *("--steps", str(steps), "--seed", str(seed), "--eval-every", str(every)),
                *("--check-episodes", str(CHECK_EPISODES), "--threshold", str(THRESHOLD)),
                *("--random-return", str(shared["random"])),
                *("--expert-return", str(shared["expert"])),
            ]
        args += ["--eval-episodes", str(episodes), "--out", str(out)]
        run_script(python, script, args, f"{lib} {name}")
        loaded = json.loads(out.read_text())
    record: dict[str, Any] = loaded[-1] if isinstance(loaded, list) else loaded
    ret = float(record["return"])
    return {
        "return": ret,
        "normalized": normalized(ret, shared),
        "random": shared["random"],
        "expert": shared["expert"],
        "train_s": float(record.get("train_s", 0.0)),
        "reached": record.get("reached"),
        "curve": record.get("curve"),
        "peer_version": record.get("version", ""),
        "peer_env": record.get("env_run", task),
        "peer_settings": record.get("settings", ""),
    }


register_kind(
    CellKind(
        name="imitation",
        summary="an imitation or reward learner from a task expert's demonstrations (or a "
        "reference policy as it is), scored by the expert-normalized return",
        axes={"task": str, "learner": str, "demos": int, "seed": int},
        required=("task", "learner", "demos", "seed"),
        settings=IMITATION_SETTINGS,
        references=IMITATION_REFERENCES,
        metric="normalized",
        check=_check_imitation,
        run=_run_imitation,
        group=task_group,
        prepare=_prepare_imitation,
    )
)
