"""The ``expert`` kind: an RL expert trained on the task's reward, as ``apprentice expert train``.

Scored against the random policy and the preset's published reference (or the suite's
``expert_score``); a budget may stop it at a wall time or at a fraction of that reference.
A stable-baselines3 cell runs the peer's script with the same budget and scoring.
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
    from apprentice.bench.suite import Cell, Suite


EXPERT_SETTINGS = {
    "steps": "env steps (default: the preset's budget)",
    "set": "FIELD=VALUE settings of the learner, as `apprentice expert train --set`",
    "time": "stop training at this wall time (`--time`: 90s, 30m, 1h)",
    "target_fraction": "stop training once an evaluation (every eval_every steps) reaches this "
    "fraction of the preset's published reference (`--target`): wall time to that score",
    "eval_every": "env steps between those evaluations (default 10000)",
}


def _check_expert(suite: Suite, where: str) -> None:
    import apprentice.runs  # noqa: F401  (registers every algorithm)
    from apprentice import registry

    check_measuring(suite, where)
    check_tasks(suite.grid["task"] + suite.quick.get("task", ()), where)
    for name in suite.grid.get("learner", ()) + suite.quick.get("learner", ()):
        if name != "auto":
            try:
                registry.get(name, "learner")
            except UserError as exc:
                raise UserError(f"{where}: learner {name!r}: {exc}") from exc
    for name in suite.settings:
        try:
            _expert_budget(suite.settings_for(name))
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


EXPERT_PEERS: dict[str, tuple[str, ...]] = {"stable-baselines3": ("td3", "sac", "crossq")}
"""Peer libraries of expert cells and the learners their script runs (``sb3_expert.py``:
stable-baselines3's TD3 and SAC, sb3-contrib's CrossQ, with rl-zoo's settings)."""


def _run_expert_peer(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    """A peer library's expert cell: its script in its Python, the same budget and scoring."""
    from importlib import resources

    lib = str(cell.params["lib"])
    python = peer_python(lib)
    if python is None or not Path(python).is_file():
        raise UserError(
            f"{lib} cells need its Python: give --peer {lib}=PATH/TO/bin/python (apprentice's "
            "[bench] extra installs stable-baselines3 and sb3-contrib, so its own Python will do)"
        )
    budget = _expert_budget(cell.settings, shared.get("expert"))
    task = str(cell.params["task"])
    episodes = int(suite.references.get("eval_episodes", EVAL_EPISODES))
    script = resources.files("apprentice.bench").joinpath("peers", "sb3_expert.py")
    with tempfile.TemporaryDirectory(prefix="apprentice-bench-peer-") as tmp:
        out = Path(tmp) / "peer.json"
        args = [
            *("--env", task, "--algo", str(cell.params["learner"])),
            *("--seed", str(cell.params["seed"]), "--eval-every", str(budget.eval_every)),
            *("--check-episodes", str(budget.eval_episodes), "--eval-episodes", str(episodes)),
            *("--eval-seed", str(suite.references.get("eval_seed", EVAL_SEED)), "--out", str(out)),
        ]
        if cell.settings.get("steps") is not None:
            args += ["--steps", str(cell.settings["steps"])]
        if budget.time_s is not None:
            args += ["--time-s", str(budget.time_s)]
        if budget.target is not None:
            args += ["--target", str(budget.target)]
        run_script(python, script, args, f"{lib} {cell.params['learner']}")
        record = json.loads(out.read_text())
    out_record: dict[str, Any] = {
        "return": float(record["return"]),
        "headline": float(record["return"]),
        "algo": record["algo"],
        "env_steps": int(record["env_steps"]),
        "train_s": float(record["train_s"]),
        "steps_per_second": record.get("steps_per_second"),
        "stopped": record["stopped"],
        "random": shared["random"],
        "expert": shared["expert"],
        "peer_version": record.get("version", ""),
        "peer_settings": record.get("settings", ""),
    }
    if record.get("target") is not None:
        out_record["target"] = record["target"]
        out_record["target_evaluations"] = record["target_evaluations"]
    if shared.get("expert") is not None:
        out_record["normalized"] = normalized(out_record["return"], shared)
    return out_record


def _expert_budget(given: Mapping[str, Any], reference: float | None = None) -> Any:
    """The :class:`~apprentice.runs.budget.Budget` of an expert cell's settings."""
    from apprentice.runs.budget import Budget, parse_duration

    fraction = given.get("target_fraction")
    if fraction is not None and not (isinstance(fraction, int | float) and fraction > 0):
        raise UserError("target_fraction is a positive number (0.9: 90% of the reference)")
    every = given.get("eval_every", 10_000)
    if not isinstance(every, int) or every < 1:
        raise UserError("eval_every is a positive number of env steps")
    limit = given.get("time")
    return Budget(
        time_s=None if limit is None else parse_duration(str(limit), "time"),
        target=None if fraction is None or reference is None else float(fraction) * reference,
        eval_every=every,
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


def _run_expert(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    from apprentice.nn import load_policy
    from apprentice.runs.expert import ExpertArgs, train_expert

    if str(cell.params.get("lib", "apprentice")) != "apprentice":
        return _run_expert_peer(suite, cell, shared)
    task, learner = str(cell.params["task"]), cell.params.get("learner", "auto")
    with tempfile.TemporaryDirectory(prefix="apprentice-bench-expert-") as tmp:
        result = train_expert(
            ExpertArgs(
                env=task,
                algo=None if learner == "auto" else str(learner),
                steps=cell.settings.get("steps"),
                seed=int(cell.params["seed"]),
                overrides=tuple(cell.settings.get("set", ())),
            ),
            Path(tmp) / "run",
            progress=False,
            budget=_expert_budget(cell.settings, shared.get("expert")),
        )
        figures = measure(load_policy(Path(tmp) / "run" / "policy"), task, suite.references)
    out: dict[str, Any] = {
        **figures,
        "algo": result.algo,
        "env_steps": result.env_steps,
        "train_s": result.train_s,
        "steps_per_second": result.figures.get("steps_per_second"),
        "stopped": result.figures.get("stopped"),
        "random": shared["random"],
        "expert": shared["expert"],
    }
    if "target" in result.figures:
        out["target"] = result.figures["target"]
        out["target_evaluations"] = result.figures["target_evaluations"]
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
