"""Evaluating a policy named as on the command line: what ``apprentice eval`` calls.

Three sets of metrics: ``returns`` (returns, lengths, success rate, the expert-normalized score),
``driving`` (Duckietown lane following's survival time, distance along the lane, lateral
deviation and time off the road, per episode and their medians; CarRacing) and ``highway``
(collision rate, mean speed and merge success; highway-env).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from apprentice.envs import make, make_vec
from apprentice.errors import UserError
from apprentice.eval import METRICS, References, evaluate, measure_references
from apprentice.eval.driving import drive, render_episode, summarize_driving
from apprentice.eval.highway import drive_highway, summarize_highway
from apprentice.eval.plots import driven_paths
from apprentice.experts import resolve_expert
from apprentice.nn.policy import Policy


@dataclass(frozen=True, kw_only=True)
class EvalArgs:
    """What ``apprentice eval`` evaluates, and how."""

    policy: str
    """A policy or run folder, ``random`` or ``scripted:NAME``."""
    env: str
    """Gymnasium environment id."""
    episodes: int = 100
    n_envs: int = 8
    """Env copies stepped together."""
    seed: int = 0
    deterministic: bool = False
    """Take the most likely action."""
    metrics: str = "returns"
    """One of :data:`METRICS`."""
    expert: str | None = None
    """``returns``: measure a random policy's and this expert's returns to normalize by."""
    random_return: float | None = None
    """``returns``: the random policy's reference return, given."""
    expert_return: float | None = None
    """``returns``: the expert's reference return, given."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the environment."""


@dataclass(frozen=True, kw_only=True)
class EvalReport:
    """What an evaluation measured: table rows to print and the data to write as JSON."""

    title: str
    rows: list[dict[str, Any]]
    data: dict[str, Any]
    files: list[str] = field(default_factory=list)
    """What it wrote (a plot of the driven paths, a GIF of an episode)."""


def check(args: EvalArgs, *, plot: Path | None = None, render: Path | None = None) -> None:
    """Mistakes in the arguments, found before anything runs."""
    if args.metrics not in METRICS:
        raise UserError(f"--metrics: {args.metrics!r} is not one of {', '.join(METRICS)}")
    if plot is not None and args.metrics != "driving":
        raise UserError("--plot draws driven paths: give it with --metrics driving")
    if render is not None and render.suffix.lower() != ".gif":
        raise UserError(f"--render {render}: the episode is written as a GIF; end the path in .gif")
    if args.metrics == "returns":
        if (args.random_return is None) != (args.expert_return is None):
            raise UserError("give both --random-return and --expert-return, or neither")
        if args.expert is not None and args.random_return is not None:
            raise UserError("give --expert or the two reference returns, not both")


def evaluate_policy(
    args: EvalArgs,
    *,
    plot: Path | None = None,
    render: Path | None = None,
    progress: bool = False,
) -> EvalReport:
    """Evaluate ``args.policy`` in ``args.env`` with ``args.metrics``.

    ``plot`` (driving metrics): draw the driven paths there (PNG); ``render``: write one episode
    as an animated GIF there.
    """
    check(args, plot=plot, render=render)
    measure: Callable[[EvalArgs, Path | None, bool], EvalReport] = {
        "returns": _returns,
        "driving": _driving,
        "highway": _highway,
    }[args.metrics]
    report = measure(args, plot, progress)
    if render is not None:
        policy = _policy(args)
        render_episode(
            policy,
            args.env,
            render,
            seed=args.seed,
            deterministic=args.deterministic,
            **args.env_kwargs,
        )
        report.files.append(str(render))
    return report


def _policy(args: EvalArgs) -> Policy:
    """The policy ``args.policy`` names, checked against the env's spaces."""
    probe = make(args.env, **args.env_kwargs)
    try:
        spaces = (probe.observation_space, probe.action_space)
        return resolve_expert(args.policy, *spaces, seed=args.seed, env=probe)
    finally:
        probe.close()


def _returns(args: EvalArgs, plot: Path | None, progress: bool) -> EvalReport:
    venv = make_vec(args.env, args.n_envs, **args.env_kwargs)
    try:
        spaces = (venv.single_observation_space, venv.single_action_space)
        target = resolve_expert(args.policy, *spaces, seed=args.seed, env=venv)
        refs = None
        if args.random_return is not None and args.expert_return is not None:
            refs = References(random=args.random_return, expert=args.expert_return)
        elif args.expert is not None:
            expert = resolve_expert(args.expert, *spaces, seed=args.seed, env=venv)
            refs = measure_references(
                venv, expert, args.episodes, seed=args.seed, deterministic=args.deterministic
            )
        result = evaluate(
            target,
            venv,
            args.episodes,
            seed=args.seed,
            deterministic=args.deterministic,
            references=refs,
            progress=progress,
        )
    finally:
        venv.close()
    row: dict[str, Any] = {
        "policy": args.policy,
        "env": args.env,
        "episodes": result.n_episodes,
        "mean_return": result.mean_return,
        "std_return": result.std_return,
        "median_return": result.median_return,
        "mean_length": result.mean_length,
        "success_rate": result.success_rate,
        "normalized": result.normalized,
    }
    data = {
        **result.to_dict(),
        "policy": args.policy,
        "env": args.env,
        "references": None if refs is None else asdict(refs),
    }
    return EvalReport(
        title="evaluation", rows=[{"metric": k, "value": v} for k, v in row.items()], data=data
    )


def _driving(args: EvalArgs, plot: Path | None, progress: bool) -> EvalReport:
    driven = drive(
        _policy(args),
        args.env,
        args.episodes,
        n_envs=args.n_envs,
        seed=args.seed,
        deterministic=args.deterministic,
        progress=progress,
        **args.env_kwargs,
    )
    rows = [
        {"episode": i, "track": e.track_seed, **e.metrics.to_dict()} for i, e in enumerate(driven)
    ]
    median = summarize_driving([e.metrics for e in driven]).to_dict()
    files = [] if plot is None else [str(driven_paths(driven, plot, title=args.policy))]
    return EvalReport(
        title="driving",
        rows=[*rows, {"episode": "median", "track": "", **median}],
        data={"policy": args.policy, "env": args.env, "median": median, "episodes": rows},
        files=files,
    )


def _highway(args: EvalArgs, plot: Path | None, progress: bool) -> EvalReport:
    episodes = drive_highway(
        _policy(args),
        args.env,
        args.episodes,
        n_envs=args.n_envs,
        seed=args.seed,
        deterministic=args.deterministic,
        progress=progress,
        **args.env_kwargs,
    )
    summary = summarize_highway(episodes).to_dict()
    return EvalReport(
        title="highway",
        rows=[{"metric": k, "value": v} for k, v in summary.items()],
        data={
            "policy": args.policy,
            "env": args.env,
            "summary": summary,
            "episodes": [e.to_dict() for e in episodes],
        },
    )
