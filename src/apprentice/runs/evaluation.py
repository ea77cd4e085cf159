"""Evaluating a policy named as on the command line: what ``apprentice eval`` calls.

The figures are a registered metric's (:mod:`apprentice.eval.metrics`: ``returns``, ``driving``,
``highway``); the expert-normalized score is of the metric's headline figure (the mean return,
the distance driven), with the random policy's and an expert's measured the same way or given.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from apprentice.envs import make
from apprentice.errors import UserError
from apprentice.eval import Measured, References, metric, normalized_score
from apprentice.eval.driving import render_episode
from apprentice.eval.plots import driven_paths
from apprentice.experts import resolve_expert
from apprentice.nn.policy import RandomPolicy


@dataclass(frozen=True, kw_only=True)
class EvalArgs:
    """What ``apprentice eval`` evaluates, and how."""

    policy: str
    """A policy or run folder, ``random``, ``scripted:NAME`` or ``constant:ACTION``."""
    env: str
    """Gymnasium environment id."""
    episodes: int = 100
    n_envs: int = 8
    """Env copies stepped together."""
    seed: int = 0
    deterministic: bool = False
    """Take the most likely action."""
    metrics: str = "returns"
    """A registered metric (:func:`apprentice.eval.metrics.registered_metrics`)."""
    expert: str | None = None
    """Measure a random policy's and this expert's headline figures to normalize by."""
    random_return: float | None = None
    """The random policy's reference (of the metric's headline figure), given."""
    expert_return: float | None = None
    """The expert's reference (of the metric's headline figure), given."""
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
    metric(args.metrics)
    if plot is not None and args.metrics != "driving":
        raise UserError("--plot draws driven paths: give it with --metrics driving")
    if render is not None and render.suffix.lower() != ".gif":
        raise UserError(f"--render {render}: the episode is written as a GIF; end the path in .gif")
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
    """Evaluate ``args.policy`` in ``args.env`` with the metric ``args.metrics``.

    ``plot`` (driving metrics): draw the driven paths there (PNG); ``render``: write one episode
    as an animated GIF there.
    """
    check(args, plot=plot, render=render)
    chosen = metric(args.metrics)
    with make(args.env, **args.env_kwargs) as probe:  # a scripted expert is built for it
        spaces = (probe.observation_space, probe.action_space)
        policy = resolve_expert(args.policy, *spaces, seed=args.seed, env=probe)
        expert = None
        if args.expert is not None:
            expert = resolve_expert(args.expert, *spaces, seed=args.seed, env=probe)

    def measure(of: Any, deterministic: bool) -> Measured:
        return chosen.measure(
            of,
            args.env,
            args.episodes,
            n_envs=args.n_envs,
            seed=args.seed,
            deterministic=deterministic,
            progress=progress and of is policy,
            **args.env_kwargs,
        )

    def headline(of: Any, deterministic: bool) -> float:
        return measure(of, deterministic).figures[chosen.headline]

    refs = None
    if args.random_return is not None and args.expert_return is not None:
        refs = References(random=args.random_return, expert=args.expert_return)
    elif expert is not None:  # the random policy samples; the expert acts as asked
        random = RandomPolicy(*spaces, seed=args.seed)
        refs = References(
            random=headline(random, False), expert=headline(expert, args.deterministic)
        )
    measured = measure(policy, args.deterministic)
    score = None if refs is None else normalized_score(measured.figures[chosen.headline], refs)
    named = {"policy": args.policy, "env": args.env}
    rows = measured.rows
    if "metric" in rows[0]:  # a table of figures: who, then what
        rows = [*({"metric": k, "value": v} for k, v in named.items()), *rows]
    if score is not None and "metric" in rows[0]:
        rows = [*rows, {"metric": "normalized", "value": score}]
    elif score is not None:  # a row per episode: the score under the figure it is of
        first = next(iter(rows[0]))
        rows = [*rows, {**dict.fromkeys(rows[0], ""), first: "normalized", chosen.headline: score}]
    data = {**measured.data, **named, "references": None if refs is None else asdict(refs)}
    if score is not None:
        data["normalized"] = score
    report = EvalReport(title=f"evaluation: {chosen.name}", rows=rows, data=data)
    if plot is not None:
        report.files.append(str(driven_paths(measured.episodes, plot, title=args.policy)))
    if render is not None:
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
