"""The ``expert`` kind: an RL expert trained on the task's reward, as ``apprentice expert train``.

Scored against the random policy and the preset's published reference (or the suite's
``expert_score``); a budget may stop it at a wall time or at a fraction of that reference, or,
with ``stop_at_target = false``, only record when that fraction was first reached
(``time_to_target_s``: training seconds, the evaluations taken out). ``steps_per_second`` is of
training alone too, and ``simulator_limit_fraction`` puts it against the machine's limit (the
cores times one copy's raw steps/s under random actions, measured in the cell).

A stable-baselines3 cell (a ``[[peers]]`` entry) runs ``peers/sb3_expert.py`` in the peer's
Python with the same task, seed, env steps, budget and scoring, and the settings the suite's
``peer_settings`` names: rl-zoo's for the task (``peers/rl_zoo.json``) or the apprentice cell's
own config, translated field by field. The learner ``auto`` is the task's preset learner, on
both sides.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from apprentice.bench.kinds.common import (
    EVAL_EPISODES,
    EVAL_SEED,
    MEASURING,
    check_measuring,
    check_tasks,
    measure,
    normalized,
    peer_python,
    random_policy,
    run_script,
    task_group,
)
from apprentice.bench.suite import CellKind, register_kind
from apprentice.errors import UserError

if TYPE_CHECKING:
    from apprentice.bench.suite import Cell, Peer, Suite


EXPERT_SETTINGS = {
    "steps": "env steps (default: the preset's budget)",
    "preset": "'auto' (the task's tuned settings, the default) or 'none' (the safe defaults a "
    "task with no preset gets), as `apprentice expert train --preset`",
    "set": "FIELD=VALUE settings of the learner, as `apprentice expert train --set` (apprentice's "
    "cells, and a peer's with peer_settings = 'apprentice')",
    "time": "stop training at this wall time (`--time`: 90s, 30m, 1h)",
    "target_fraction": "evaluate every eval_every steps against this fraction of the preset's "
    "published reference (`--target`): training stops there, its wall time is the time to it",
    "stop_at_target": "false: reaching target_fraction does not stop training; the record says "
    "when it was first reached (time_to_target_s, steps_to_target) (default true)",
    "eval_every": "env steps between those evaluations (default 10000), or a share of the cell's "
    "env steps (0.1: every tenth)",
    "peer_settings": "what a peer library's cells train with: 'rl-zoo' (rl-zoo's hyperparameters "
    "for the task, the default) or 'apprentice' (the apprentice cell's config, translated)",
}
PEER_SETTINGS = ("rl-zoo", "apprentice")
EXPERT_PEERS: dict[str, tuple[str, ...]] = {
    "stable-baselines3": ("auto", "ppo", "a2c", "trpo", "dqn", "sac", "td3", "crossq")
}
"""Peer libraries of expert cells and the learners their script runs (``sb3_expert.py``:
stable-baselines3's PPO, A2C, DQN, SAC and TD3, sb3-contrib's TRPO and CrossQ; ``auto``: the
task's preset learner). stable-baselines3 has no ACKTR."""


def _check_expert(suite: Suite, where: str) -> None:
    import apprentice.runs  # noqa: F401  (registers every algorithm)
    from apprentice import registry
    from apprentice.rl.presets import PRESET_CHOICES

    check_measuring(suite, where)
    check_tasks(suite.grid["task"] + suite.quick.get("task", ()), where)
    for name in suite.grid.get("learner", ()) + suite.quick.get("learner", ()):
        if name != "auto":
            try:
                registry.get(name, "learner")
            except UserError as exc:
                raise UserError(f"{where}: learner {name!r}: {exc}") from exc
    for name in suite.settings:
        given = suite.settings_for(name)
        try:
            _expert_budget(given, None, 1)
            if given.get("preset", "auto") not in PRESET_CHOICES:
                raise UserError(f"preset {given['preset']!r}: give {' or '.join(PRESET_CHOICES)}")
            if given.get("peer_settings", "rl-zoo") not in PEER_SETTINGS:
                raise UserError(
                    f"peer_settings {given['peer_settings']!r}: give {' or '.join(PEER_SETTINGS)}"
                )
        except UserError as exc:
            raise UserError(f"{where}: [settings.{name}]: {exc}") from exc
    refs = suite.references
    if suite.peers and (
        str(refs.get("metrics", "returns")) != "returns" or "eval_env_kwargs" in refs
    ):
        raise UserError(
            f"{where}: [[peers]] a peer's expert cells measure returns on the task as made, only "
            "(no metrics or eval_env_kwargs in [references])"
        )
    for peer in suite.peers:
        runs = EXPERT_PEERS.get(peer.lib)
        if runs is None:
            raise UserError(
                f"{where}: [[peers]] lib {peer.lib!r}: expert cells run {', '.join(EXPERT_PEERS)}"
            )
        for entry in peer.learners:
            theirs = entry.partition("=")[2] or entry.partition("=")[0]
            if theirs not in runs:
                raise UserError(
                    f"{where}: [[peers]] {peer.lib} has no {theirs!r} here; it runs "
                    f"{', '.join(runs)}"
                )
        _check_zoo(suite, peer, where)


def _check_zoo(suite: Suite, peer: Peer, where: str) -> None:
    """Every cell of ``peer`` that trains with rl-zoo's settings has an entry in the zoo's table."""
    from importlib import resources

    from apprentice.rl.presets import presets_for

    text = resources.files("apprentice.bench").joinpath("peers", "rl_zoo.json").read_text()
    zoo = json.loads(text)
    group = {env_id: g for g, ids in zoo["groups"].items() for env_id in ids}
    seen = set()
    for quick in (False, True):
        for cell in suite.cells(quick=quick, seeds=[0], peers=[peer.lib]):
            p = cell.params
            if p["lib"] == peer.lib and (p["task"], p["learner"]) not in seen:
                seen.add((p["task"], p["learner"]))
                settings = cell.settings.get("peer_settings", "rl-zoo")
                algo = str(p["learner"])
                if algo == "auto":
                    preset = next(iter(presets_for(str(p["task"])).values()), None)
                    if preset is None:
                        raise UserError(
                            f"{where}: [[peers]] learner auto on {p['task']}: the task has no "
                            "preset (name the learner)"
                        )
                    algo = preset.algo
                if algo not in EXPERT_PEERS[peer.lib]:
                    raise UserError(
                        f"{where}: [[peers]] {peer.lib} has no {algo!r} (the preset learner of "
                        f"{p['task']}); leave the task out of the peer's tasks"
                    )
                entries = zoo.get(algo, {})
                if settings == "rl-zoo" and not {p["task"], group.get(p["task"])} & set(entries):
                    raise UserError(
                        f"{where}: [[peers]] rl-zoo has no {algo} settings for {p['task']} "
                        "(bench/peers/rl_zoo.json); leave the task out of the peer's tasks or "
                        "set peer_settings = 'apprentice'"
                    )


def _expert_budget(given: Mapping[str, Any], reference: float | None, steps: int) -> Any:
    """The :class:`~apprentice.runs.budget.Budget` of an expert cell's settings (of ``steps``)."""
    from apprentice.runs.budget import Budget, parse_duration

    fraction = given.get("target_fraction")
    if fraction is not None and not (isinstance(fraction, int | float) and fraction > 0):
        raise UserError("target_fraction is a positive number (0.9: 90% of the reference)")
    every = given.get("eval_every", 10_000)
    if isinstance(every, float) and 0 < every <= 1:
        every = max(1, round(every * steps))
    if not isinstance(every, int) or isinstance(every, bool) or every < 1:
        raise UserError("eval_every is a positive number of env steps, or a share (0, 1] of them")
    stop = given.get("stop_at_target", True)
    if not isinstance(stop, bool):
        raise UserError("stop_at_target is true or false")
    limit = given.get("time")
    return Budget(
        time_s=None if limit is None else parse_duration(str(limit), "time"),
        target=None if fraction is None or reference is None else float(fraction) * reference,
        eval_every=every,
        stop_at_target=stop,
        estimate=False,
    )


def _prepare_expert(suite: Suite, cell: Cell, cached: Mapping[str, Any] | None) -> dict[str, Any]:
    """The random policy's return and the preset's reference score of the task."""
    if cached is not None:
        return dict(cached)
    from apprentice.rl.presets import presets_for
    from apprentice.runs.expert import choose_preset

    task = str(cell.params["task"])
    learner = cell.params.get("learner")
    preset = choose_preset(task, None if learner in (None, "auto") else str(learner), "auto")
    published = [p.reference for p in presets_for(task).values() if p.reference is not None]
    # a learner with no preset of the task is held to the best published score of the task
    default = preset.reference if preset.reference is not None else max(published, default=None)
    reference = suite.references.get("expert_score", default)
    return {
        "random": measure(random_policy(task), task, suite.references)["headline"],
        "expert": reference,
        "expert_source": getattr(preset, "source", ""),
    }


def _cell_learner(cell: Cell) -> tuple[Any, Any]:
    """The learner the cell trains (``auto``: the task's preset one) and the preset it starts from.

    What ``apprentice expert train TASK [--algo LEARNER]`` builds, with the cell's ``set`` items.
    """
    from apprentice.runs.expert import new_learner

    learner = cell.params.get("learner", "auto")
    return new_learner(
        str(cell.params["task"]),
        None if learner == "auto" else str(learner),
        str(cell.settings.get("preset", "auto")),
        tuple(cell.settings.get("set", ())),
        int(cell.params["seed"]),
    )


def _figures(task: str, run: Mapping[str, Any], shared: Mapping[str, Any]) -> dict[str, Any]:
    """What both libraries' records carry beyond the score, from a run's own figures.

    ``run`` holds ``env_steps``, ``train_s``, ``eval_s`` (the target's evaluations, inside
    ``train_s``) and, with a target, ``target`` and ``target_evaluations``.
    """
    from apprentice.envs.vector import limit_fraction, raw_steps_per_second

    training = float(run["train_s"]) - float(run.get("eval_s", 0.0))
    speed = int(run["env_steps"]) / training if training > 0 else float("nan")
    # our runs measured their simulator already (train_expert); a peer's record has no such figure
    raw = run.get("simulator_steps_per_second") or raw_steps_per_second(task, 0.5)
    out: dict[str, Any] = {
        "env_steps": int(run["env_steps"]),
        "train_s": float(run["train_s"]),
        "eval_s": float(run.get("eval_s", 0.0)),
        "steps_per_second": speed,
        "simulator_steps_per_second": raw,
        "simulator_limit_fraction": limit_fraction(speed, raw),
        "stopped": run["stopped"],
        "random": shared["random"],
        "expert": shared["expert"],
    }
    if run.get("target") is not None:
        evaluations = list(run["target_evaluations"])
        first = next((e for e in evaluations if e["mean_return"] >= run["target"]), None)
        out["target"] = float(run["target"])
        out["target_evaluations"] = evaluations
        out["target_reached"] = "no" if first is None else "yes"
        if first is not None:  # training seconds to it, its evaluations and those before out
            out["time_to_target_s"] = float(first["train_s"]) - float(first["eval_s"])
            out["steps_to_target"] = int(first["env_steps"])
    return out


def _run_expert_peer(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    """A peer library's expert cell: its script in its Python, the same budget and scoring."""
    import dataclasses
    from importlib import resources

    lib = str(cell.params["lib"])
    python = peer_python(lib)
    if python is None or not Path(python).is_file():
        raise UserError(
            f"{lib} cells need its Python: give --peer {lib}=PYTHON (apprentice's [bench] extra "
            "installs stable-baselines3 and sb3-contrib, so its own Python will do)"
        )
    task = str(cell.params["task"])
    learner, preset = _cell_learner(cell)
    steps = int(cell.settings.get("steps") or preset.steps)
    budget = _expert_budget(cell.settings, shared.get("expert"), steps)
    episodes = int(suite.references.get("eval_episodes", EVAL_EPISODES))
    script = resources.files("apprentice.bench").joinpath("peers", "sb3_expert.py")
    with tempfile.TemporaryDirectory(prefix="apprentice-bench-peer-") as tmp:
        out, settings = Path(tmp) / "peer.json", "rl-zoo"
        if cell.settings.get("peer_settings", "rl-zoo") == "apprentice":
            settings = str(Path(tmp) / "config.json")
            Path(settings).write_text(json.dumps(dataclasses.asdict(learner.config)))
        args = [
            *("--env", task, "--algo", learner.algo, "--settings", settings),
            *("--seed", str(cell.params["seed"]), "--steps", str(steps)),
            *(
                "--eval-every",
                str(budget.eval_every),
                "--check-episodes",
                str(budget.eval_episodes),
            ),
            *("--eval-episodes", str(episodes), "--out", str(out)),
            *("--eval-seed", str(suite.references.get("eval_seed", EVAL_SEED))),
        ]
        if budget.time_s is not None:
            args += ["--time-s", str(budget.time_s)]
        if budget.target is not None:
            args += ["--target", str(budget.target)]
        if not budget.stop_at_target:
            args.append("--train-on")
        run_script(python, script, args, f"{lib} {learner.algo}")
        record = json.loads(out.read_text())
    result: dict[str, Any] = {
        "return": float(record["return"]),
        "headline": float(record["return"]),
        "algo": record["algo"],
        **_figures(task, record, shared),
        "peer_version": record.get("version", ""),
        "peer_settings": record.get("settings", ""),
        "peer_settings_from": record.get("settings_from", ""),
    }
    if shared.get("expert") is not None:
        result["normalized"] = normalized(result["return"], shared)
    return result


def _run_expert(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    from apprentice.nn import load_policy
    from apprentice.runs.expert import ExpertArgs, train_expert

    if str(cell.params.get("lib", "apprentice")) != "apprentice":
        return _run_expert_peer(suite, cell, shared)
    task, learner = str(cell.params["task"]), cell.params.get("learner", "auto")
    steps = cell.settings.get("steps")
    if steps is None and isinstance(cell.settings.get("eval_every"), float):
        steps = _cell_learner(cell)[1].steps  # a share of the preset's budget
    budget = _expert_budget(cell.settings, shared.get("expert"), int(steps or 1))
    with tempfile.TemporaryDirectory(prefix="apprentice-bench-expert-") as tmp:
        result = train_expert(
            ExpertArgs(
                env=task,
                algo=None if learner == "auto" else str(learner),
                steps=cell.settings.get("steps"),
                seed=int(cell.params["seed"]),
                preset=str(cell.settings.get("preset", "auto")),
                overrides=tuple(cell.settings.get("set", ())),
            ),
            Path(tmp) / "run",
            progress=False,
            budget=budget,
        )
        figures = measure(load_policy(Path(tmp) / "run" / "policy"), task, suite.references)
    run = {"env_steps": result.env_steps, "train_s": result.train_s, **result.figures}
    out: dict[str, Any] = {**figures, "algo": result.algo, **_figures(task, run, shared)}
    if shared.get("expert") is not None:
        out["normalized"] = normalized(figures["headline"], shared)
    return out


register_kind(
    CellKind(
        name="expert",
        summary="an RL expert trained on the task's reward, scored against the random policy "
        "and the preset's published reference",
        axes={"task": str, "learner": str, "seed": int},
        required=("task", "seed"),
        settings=EXPERT_SETTINGS,
        references=MEASURING,
        metric="normalized",
        check=_check_expert,
        run=_run_expert,
        group=task_group,
        prepare=_prepare_expert,
    )
)
