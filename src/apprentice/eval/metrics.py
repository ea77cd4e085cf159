"""The metric registry: what an evaluation measures, looked up by name.

A metric runs a policy for some episodes of a task and hands back its figures (the summary a
table or a suite scores), the rows ``apprentice eval`` prints and the JSON it writes. The
modules of :mod:`apprentice.eval` register theirs where they define them:

- ``returns`` (:mod:`apprentice.eval.evaluate`): returns, lengths and, where the task reports
  one, the success rate (the pursuit game's games won, a goal reached);
- ``driving`` (:mod:`apprentice.eval.driving`): the Duckietown thesis's survival time, distance,
  lateral deviation and infractions, medians over episodes;
- ``highway`` (:mod:`apprentice.eval.highway`): highway-env's collision and merge rates, speed
  and return;
- ``optimal-actions`` (:mod:`apprentice.eval.tabular`): on a world with known dynamics, the
  share of states whose most likely action is optimal under the true reward.

``apprentice eval --metrics NAME`` and a suite's ``[references] metrics = NAME`` read this
registry; neither knows the metrics by name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from apprentice.errors import UserError


@dataclass(frozen=True, kw_only=True)
class Measured:
    """What a metric measured over some episodes."""

    figures: dict[str, float]
    """The summary: each figure a table, a suite's ``headline`` or a normalized score can use."""
    rows: list[dict[str, Any]]
    """The table ``apprentice eval`` prints."""
    data: dict[str, Any]
    """What ``apprentice eval --json`` writes."""
    episodes: list[Any] = field(default_factory=list)
    """Each episode's own record (a driven episode, to draw its path)."""


class Measure(Protocol):
    """``measure(policy, env_id, episodes, *, n_envs, seed, deterministic, progress, **kwargs)``."""

    def __call__(
        self,
        policy: Any,
        env_id: str,
        episodes: int,
        *,
        n_envs: int,
        seed: int,
        deterministic: bool,
        progress: bool = False,
        **env_kwargs: Any,
    ) -> Measured:
        """Run ``episodes`` episodes of ``policy`` in ``n_envs`` copies of ``env_id``."""
        ...


@dataclass(frozen=True, kw_only=True)
class Metric:
    """One registered metric (see the module docstring)."""

    name: str
    summary: str
    """What it reports, for ``--metrics``' help."""
    headline: str
    """The figure a normalized score is of unless a suite names another."""
    measure: Measure
    most_envs: int
    """The most env copies a suite steps at once (simulators stepped in one process: fewer)."""


_METRICS: dict[str, Metric] = {}


def register_metric(
    name: str, *, summary: str, headline: str, measure: Callable[..., Measured], most_envs: int
) -> Metric:
    """Register (or replace) the metric ``name``."""
    entry = Metric(
        name=name, summary=summary, headline=headline, measure=measure, most_envs=most_envs
    )
    _METRICS[name] = entry
    return entry


def metric(name: str, where: str = "--metrics") -> Metric:
    """The metric called ``name``; an error naming ``where`` lists the metrics."""
    if name not in _METRICS:
        raise UserError(f"{where}: {name!r} is not one of {', '.join(_METRICS)}")
    return _METRICS[name]


def registered_metrics() -> dict[str, Metric]:
    """Every registered metric by name."""
    return dict(_METRICS)
