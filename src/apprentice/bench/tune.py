"""``apprentice tune ALGO ENV``: a hyperparameter search on Ray Tune, written as a preset.

The search: Optuna's TPE sampler (``OptunaSearch``) proposes ``samples`` settings from the
learner's search space (``bench/search/ALGO.toml``, package data; every other field keeps the
task's preset, or the safe default), each trial trains from the same seed, and ASHA
(``ASHAScheduler``) stops the trials that are behind at each rung of env steps. A trial plays
``eval_episodes`` seeded episodes every ``every`` env steps; it ends when their mean return
reaches ``target`` (default: the task's own "solved" threshold, Gymnasium's
``reward_threshold``: 475 on CartPole-v1; else the preset's published reference). Its objective is the env steps it took to get there, and for
a trial that never did, the budget plus its shortfall, so that trials that reach the target
sooner rank higher and those that miss rank by how close they came.

The task's current settings (with ``sets``, ``--set FIELD=VALUE``, on top) run first, alone and
never stopped early by ASHA (the baseline); at the end the best trial's settings and the baseline
are each trained again on ``confirm`` more seeds, so the preset written says what the settings do,
not what one lucky seed did. ``preset.toml`` is in the format of ``rl/hyperparams/ALGO.toml``
(paste it there to make it the task's preset), with the command that found it and both figures;
``trials.jsonl`` holds every trial, and ``runs.jsonl`` every run of the baseline and of the best
settings with its score at each evaluation (``marks``: env steps, training seconds, score).

A score is the ``returns`` metric's mean return unless ``headline`` names another of its figures
(``success_rate``: the pursuit game's share of games won). With ``samples = 0`` nothing is
searched: the current settings alone train on ``1 + confirm`` seeds, scored every ``every`` env
steps: one tuning run, as the pursuit game's preset was found::

    apprentice tune ppo apprentice/PursuitEvasion-v0 --samples 0 --confirm 0 --steps 18000000 \
        --every 4500000 --eval-episodes 1000 --headline success_rate --target 1
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path
from typing import Any

from apprentice.bench.kinds import EVAL_SEED
from apprentice.errors import UserError

FORMS = ("log", "uniform", "int", "choice")


@dataclass(frozen=True, kw_only=True)
class TuneArgs:
    """The arguments of ``apprentice tune``."""

    algo: str
    env: str
    samples: int = 16
    steps: int | None = None
    """Env steps per trial at most (default: the task's preset budget)."""
    target: float | None = None
    """The mean return to reach (default: see the module docstring)."""
    every: int | None = None
    """Env steps between evaluations (default: a twentieth of the budget)."""
    eval_episodes: int = 10
    confirm: int = 2
    """Seeds beyond the search's on which the best and the baseline are trained again."""
    sets: tuple[str, ...] = ()
    """``FIELD=VALUE`` settings on top of the task's current ones: the baseline's, and every
    trial's unless it samples the field."""
    headline: str = "return"
    """The ``returns`` metric's figure a trial is scored by (``success_rate``: games won)."""
    seed: int = 0
    address: str | None = None
    workers: int | None = None


def search_space(algo: str) -> dict[str, dict[str, list[Any]]]:
    """The fields ``apprentice tune ALGO`` searches and their ranges (package data)."""
    entry = resources.files("apprentice.bench").joinpath("search", f"{algo}.toml")
    if not entry.is_file():
        have = sorted(
            p.name.removesuffix(".toml")
            for p in resources.files("apprentice.bench").joinpath("search").iterdir()
            if p.name.endswith(".toml")
        )
        raise UserError(
            f"apprentice tune has no search space for {algo!r}; it tunes {', '.join(have)}"
        )
    space: dict[str, dict[str, list[Any]]] = tomllib.loads(entry.read_text())
    for name, spec in space.items():
        if len(spec) != 1 or next(iter(spec)) not in FORMS:
            raise UserError(f"search/{algo}.toml: {name} must be one of {', '.join(FORMS)}")
    return space


def _optuna_space(space: Mapping[str, Mapping[str, list[Any]]]) -> dict[str, Any]:
    from ray import tune

    out: dict[str, Any] = {}
    for name, spec in space.items():
        form, values = next(iter(spec.items()))
        if form == "log":
            out[name] = tune.loguniform(float(values[0]), float(values[1]))
        elif form == "uniform":
            out[name] = tune.uniform(float(values[0]), float(values[1]))
        elif form == "int":
            out[name] = tune.randint(int(values[0]), int(values[1]) + 1)
        else:
            out[name] = tune.choice(list(values))
    return out


def _items(settings: Mapping[str, Any]) -> tuple[str, ...]:
    return tuple(f"{k}={_value(v)}" for k, v in settings.items())


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, list | tuple):  # a preset's hidden_sizes = [128, 128]: --set's 128,128
        return ",".join(_value(x) for x in v)
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _plain(v: Any) -> Any:
    """NumPy scalars (what Tune samples) as Python numbers."""
    return v.item() if hasattr(v, "item") else v


@dataclass(frozen=True)
class Plan:
    """What every trial of a search shares."""

    algo: str
    env: str
    budget: int
    every: int
    target: float
    eval_episodes: int
    base: Mapping[str, Any]
    """The task's current settings (preset or safe default)."""
    sets: tuple[str, ...] = ()
    """``FIELD=VALUE`` items applied after ``base`` (before a trial's own)."""
    headline: str = "return"


def train_trial(
    plan: Plan, settings: Mapping[str, Any], seed: int, report: Any = None
) -> dict[str, Any]:
    """Train with the plan's settings updated by ``settings`` until the target or the budget.

    ``report(metrics)`` is called at every evaluation (Ray Tune's, in a trial); the returned
    dict holds ``reached`` (env steps to the target, None if never), the best score, the
    objective, the training seconds (evaluations taken out) and ``marks``: ``(env steps,
    training seconds, score)`` at every evaluation.
    """
    import torch

    from apprentice.bench.kinds import measure
    from apprentice.runs.expert import new_learner

    torch.set_num_threads(1)
    overrides = (*_items(plan.base), *plan.sets, *_items(settings))
    learner, _ = new_learner(plan.env, plan.algo, "auto", overrides, seed)
    learner.config = dataclasses.replace(learner.config, threads=1)
    state: dict[str, Any] = {"last": 0, "best": -math.inf, "reached": None, "eval_s": 0.0}
    marks: list[tuple[int, float, float]] = []
    refs = {"headline": plan.headline, "eval_episodes": plan.eval_episodes}
    start = time.perf_counter()

    def objective() -> float:
        if state["reached"] is not None:
            return -float(state["reached"])
        gap = max(1.0, abs(plan.target))
        shortfall = max(0.0, plan.target - float(state["best"]))
        return -float(plan.budget) * (1.0 + shortfall / gap)

    def callback(lrn: Any, _: Any) -> bool | None:
        if lrn.env_steps - state["last"] < plan.every and lrn.env_steps < plan.budget:
            return None
        t = time.perf_counter()
        state["last"] = lrn.env_steps
        ret = measure(lrn.policy, plan.env, refs)["headline"]
        marks.append((lrn.env_steps, t - start - state["eval_s"], ret))
        state["best"] = max(state["best"], ret)
        if state["reached"] is None and ret >= plan.target:
            state["reached"] = lrn.env_steps
        state["eval_s"] += time.perf_counter() - t
        if report is not None:
            report(
                {
                    "objective": objective(),
                    "return": ret,
                    "env_steps": lrn.env_steps,
                    "reached": state["reached"] is not None,
                }
            )
        return False if state["reached"] is not None else None

    learner.learn(plan.env, plan.budget, callback=callback, progress=False)
    if learner.env_steps - state["last"] > 0 and state["reached"] is None:
        callback(learner, {})
    return {
        "reached": state["reached"],
        "best_return": state["best"],
        "objective": objective(),
        "env_steps": learner.env_steps,
        "train_s": time.perf_counter() - start - state["eval_s"],
        "marks": marks,
    }


@dataclass(frozen=True)
class TuneResult:
    """What a search found, and where it wrote it."""

    folder: Path
    target: float
    baseline: list[dict[str, Any]]
    best: dict[str, Any]
    best_runs: list[dict[str, Any]]
    trials: int
    wall_s: float

    def lines(self) -> list[str]:
        """What the command prints: both figures, the settings, the files."""

        def steps(runs: list[dict[str, Any]]) -> str:
            got = [r["reached"] for r in runs]
            shown = ", ".join("never" if s is None else f"{s:,}" for s in got)
            return f"{_mean_steps(runs)} (seeds: {shown})"

        if not self.trials:
            marks = [
                f"  run {i + 1}: "
                + ", ".join(f"{m[2]:.3f} at {m[0]:,} ({m[1]:.0f} s)" for m in r["marks"])
                for i, r in enumerate(self.baseline)
            ]
            return [
                f"no search: the current settings on {len(self.baseline)} seeds in "
                f"{self.wall_s:.0f} s; env steps to {self.target:g}: {steps(self.baseline)}",
                "score (env steps, training seconds) at each evaluation:",
                *marks,
                f"every run: {self.folder / 'runs.jsonl'}",
            ]
        return [
            f"{self.trials} trials in {self.wall_s:.0f} s; env steps to a score of "
            f"{self.target:g}:",
            f"  current settings: {steps(self.baseline)}",
            f"  best found:       {steps(self.best_runs)}",
            f"  best settings: {' '.join(_items(self.best))}",
            f"preset: {self.folder / 'preset.toml'}; every trial: {self.folder / 'trials.jsonl'}",
        ]


def _mean_steps(runs: list[dict[str, Any]]) -> str:
    got = [r["reached"] for r in runs]
    if any(s is None for s in got):
        return f"{sum(s is not None for s in got)} of {len(got)} seeds reached it"
    return f"{sum(got) / len(got):,.0f} mean"


def current_settings(plan: Plan) -> dict[str, Any]:
    """The settings a run of the plan has before a trial's own: the task's, then ``--set``'s."""
    from apprentice import registry
    from apprentice.config import parse_overrides

    given = parse_overrides(registry.learner(plan.algo).config_class, list(plan.sets))
    return {**plan.base, **given}


def plan_for(args: TuneArgs) -> tuple[Plan, Any]:
    """The plan of a search, and the preset the task has now; everything checked."""
    from apprentice import registry
    from apprentice.config import build_config
    from apprentice.runs.expert import choose_preset

    if args.samples < 0:
        raise UserError("--samples must be at least 0 (0: no search, the current settings alone)")
    cls = registry.learner(args.algo).config_class
    space = search_space(args.algo) if args.samples else {}
    fields = {f.name for f in dataclasses.fields(cls)}
    bad = sorted(set(space) - fields)
    if bad:
        raise UserError(f"search/{args.algo}.toml: {cls.__name__} has no field {bad[0]!r}")
    preset = choose_preset(args.env, args.algo, "auto")
    build_config(cls, [*preset.overrides(), *args.sets])  # the settings are valid
    budget = args.steps or preset.steps
    if budget < 1:
        raise UserError("--steps must be at least 1")
    _check_headline(args)
    target = args.target
    if target is None:
        from apprentice.envs import make

        with make(args.env) as env:
            threshold = None if env.spec is None else env.spec.reward_threshold
        target = threshold if threshold is not None else preset.reference
        if target is None:
            raise UserError(
                f"{args.env} has no solved threshold and no published score for {args.algo}; "
                "give --target"
            )
    every = args.every or max(1, budget // 20)
    plan = Plan(
        algo=args.algo,
        env=args.env,
        budget=budget,
        every=every,
        target=float(target),
        eval_episodes=args.eval_episodes,
        base=dict(preset.settings),
        sets=tuple(args.sets),
        headline=args.headline,
    )
    return plan, preset


def run_tune(args: TuneArgs, out: str | Path) -> TuneResult:
    """Search, confirm, write ``preset.toml``, ``trials.jsonl`` and ``runs.jsonl`` into ``out``.

    With ``args.samples == 0``, only the baseline runs, and only ``runs.jsonl`` is written.
    """
    plan, preset = plan_for(args)
    folder = Path(out)
    if folder.exists() and any(folder.iterdir()):
        raise UserError(f"{folder} is not empty; give another --out")
    from apprentice.bench.executor import LOOPBACK, start_ray

    if not args.address:  # a local Ray listens on the loopback address only
        os.environ.setdefault(LOOPBACK, "0")
    try:
        import ray
    except ImportError:
        raise UserError("apprentice tune runs on Ray Tune: pip install 'apprentice[ray]'") from None
    start = time.perf_counter()
    start_ray(ray, args.address, args.workers, {"OMP_NUM_THREADS": "1", "APPRENTICE_QUIET": "1"})
    folder.mkdir(parents=True, exist_ok=True)
    try:
        seeds = [args.seed + 1 + i for i in range(args.confirm)]
        trial = ray.remote(train_trial).options(num_cpus=1)
        baseline = ray.get([trial.remote(plan, {}, s) for s in (args.seed, *seeds)])
        rows: list[dict[str, Any]] = []
        best: dict[str, Any] = {"settings": {}}
        best_runs: list[dict[str, Any]] = []
        if args.samples:
            rows = _search(args, plan, folder)
            ranked = [r for r in rows if r["objective"] is not None]
            if not ranked:
                raise UserError(f"every trial failed; see {folder / 'ray'}")
            best = max(ranked, key=lambda r: float(r["objective"]))
            again = ray.get([trial.remote(plan, best["settings"], s) for s in seeds])
            found = {"reached": -int(best["objective"]) if best["reached"] else None}
            best_runs = [found, *again]
    finally:
        ray.shutdown()
    result = TuneResult(
        folder=folder,
        target=plan.target,
        baseline=baseline,
        best=best["settings"],
        best_runs=best_runs,
        trials=len(rows),
        wall_s=time.perf_counter() - start,
    )
    current = [("current", s, r) for s, r in zip((args.seed, *seeds), baseline, strict=True)]
    confirmed = [("best", s, r) for s, r in zip(seeds, best_runs[1:], strict=False)]
    with (folder / "runs.jsonl").open("w") as f:
        for which, seed, run in (*current, *confirmed):
            f.write(json.dumps({"settings": which, "seed": seed, **run}, sort_keys=True) + "\n")
    if args.samples:
        with (folder / "trials.jsonl").open("w") as f:
            for row in rows:
                f.write(json.dumps(row, sort_keys=True) + "\n")
        _write_preset(folder / "preset.toml", args, plan, preset, result)
    return result


def _search(args: TuneArgs, plan: Plan, folder: Path) -> list[dict[str, Any]]:
    """The search on Ray Tune (Optuna's TPE sampler, ASHA): one row per trial."""
    import optuna
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.optuna import OptunaSearch

    optuna.logging.set_verbosity(optuna.logging.WARNING)  # the study's lines are Tune's to show
    space = search_space(args.algo)
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    os.environ["TUNE_DISABLE_AUTO_CALLBACK_LOGGERS"] = "1"

    def trainable(config: dict[str, Any]) -> None:
        train_trial(plan, {k: _plain(v) for k, v in config.items()}, args.seed, tune.report)

    now = current_settings(plan)
    current = {k: now[k] for k in space if k in now}
    searcher = OptunaSearch(
        metric="objective",
        mode="max",
        seed=args.seed,
        points_to_evaluate=[current] if len(current) == len(space) else None,
    )
    scheduler = ASHAScheduler(
        time_attr="env_steps",
        metric="objective",
        mode="max",
        max_t=plan.budget,
        grace_period=max(plan.every, plan.budget // 8),
        reduction_factor=3,
    )
    tuner = tune.Tuner(
        tune.with_resources(trainable, {"cpu": 1}),
        param_space=_optuna_space(space),
        tune_config=tune.TuneConfig(
            search_alg=searcher, scheduler=scheduler, num_samples=args.samples
        ),
        run_config=tune.RunConfig(
            name="search",
            storage_path=str((folder / "ray").resolve()),
            verbose=0,
        ),
    )
    grid = tuner.fit()
    rows: list[dict[str, Any]] = []
    for res in (grid[i] for i in range(len(grid))):
        metrics = res.metrics or {}
        rows.append(
            {
                "settings": {k: _plain(v) for k, v in (res.config or {}).items()},
                "objective": metrics.get("objective"),
                "return": metrics.get("return"),
                "env_steps": metrics.get("env_steps"),
                "reached": bool(metrics.get("reached")),
                "error": None if res.error is None else str(res.error).splitlines()[-1],
            }
        )
    return rows


def _check_headline(args: TuneArgs) -> None:
    """``--headline``: a figure the returns metric measures on the task, with a fitting target.

    One random episode tells which figures it measures; a figure that is no return
    (``success_rate``) needs a ``--target`` of its own, as the default target (a solved
    threshold, a published score) is a return.
    """
    from apprentice.bench.kinds.common import random_policy
    from apprentice.eval import metric

    if args.headline not in ("return", "median_return") and args.target is None:
        raise UserError(
            f"--headline {args.headline}: give --target in its units (the default target, the "
            "task's solved threshold or published score, is a return)"
        )
    figures = (
        metric("returns")
        .measure(random_policy(args.env), args.env, 1, n_envs=1, seed=EVAL_SEED, deterministic=True)
        .figures
    )
    if args.headline not in figures:
        raise UserError(
            f"--headline {args.headline!r}: the returns metric measures {', '.join(figures)} "
            f"on {args.env}"
        )


def _command(args: TuneArgs) -> str:
    parts = ["apprentice tune", args.algo, args.env, f"--samples {args.samples}"]
    if args.steps:
        parts.append(f"--steps {args.steps}")
    if args.target is not None:
        parts.append(f"--target {args.target:g}")
    if args.seed:
        parts.append(f"--seed {args.seed}")
    if args.headline != "return":
        parts.append(f"--headline {args.headline}")
    parts += [f"--set {item}" for item in args.sets]
    return " ".join(parts)


_SCORE = {"return": "mean return", "success_rate": "success rate"}


def _write_preset(path: Path, args: TuneArgs, plan: Plan, preset: Any, result: TuneResult) -> None:
    settings = {**current_settings(plan), **result.best}
    env = json.dumps(args.env)
    when = datetime.now(UTC).date().isoformat()
    reached = [r["reached"] for r in result.best_runs]
    base = [r["reached"] for r in result.baseline]
    lines = [
        f"# {_command(args)} ({when}): Ray Tune, Optuna's TPE sampler, ASHA early stopping.",
        f"# Env steps to a {_SCORE.get(plan.headline, plan.headline)} of {plan.target:g} "
        f"({plan.eval_episodes} episodes, seeds "
        f"{EVAL_SEED}+i), over {len(reached)} seeds:",
        f"#   these settings: {_mean_steps(result.best_runs)} ({reached})",
        f"#   the settings before: {_mean_steps(result.baseline)} ({base})",
        "# Paste this entry into rl/hyperparams/"
        + f"{args.algo}.toml to make it the task's preset.",
        f"[{env}]",
        f"steps = {plan.budget}",
        f"source = {json.dumps('apprentice tune: ' + _command(args))}",
    ]
    if preset.reference is not None:
        lines.append(f"reference = {float(preset.reference)}")
    lines.append(f"[{env}.config]")
    for k, v in settings.items():
        lines.append(f"{k} = {json.dumps(_plain(v))}")
    lines.append(f"[{env}.measured]")
    finite = [r for r in reached if r is not None]
    if finite:
        lines.append(f"steps_to_target = {round(sum(finite) / len(finite))}")
    lines.append(f"target = {plan.target:g}")
    lines.append(f"seeds = {len(reached)}")
    lines.append(f"command = {json.dumps(_command(args))}")
    path.write_text("\n".join(lines) + "\n")
