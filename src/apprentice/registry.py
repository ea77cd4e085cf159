"""The algorithm registry: every algorithm of apprentice, registered once, read by everything else.

An algorithm's config class names it (``algo``, as the CLI and saved runs spell it) and its kind
(``kind``): an RL ``learner``, an ``imitation`` algorithm (a policy from demonstrations) or a
``reward`` learner (inverse RL: the reward behind the demonstrations, and a policy for it). The
module that implements the algorithm registers it once, at its end::

    register(BCConfig, make=train, summary="Behaviour cloning: ...", check=check)

The CLI's ``train`` and ``expert`` verbs, ``train config``, ``expert config``, presets and the
run layer (:mod:`apprentice.runs`) all read this registry; no other place lists algorithms.
Importing :mod:`apprentice.runs` imports every algorithm package, so every registration has
run by the time a run or the CLI looks here.

Imitation and reward learners run through one contract: ``make(config, task) -> Trained``.
:class:`Task` is what a run hands the algorithm (the env id, the demonstrations, an expert to
label states, an RL learner to drive, a folder for its rounds); :class:`Trained` is what it hands
back (the policy, the learned reward, its own figures).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, cast, get_args

from apprentice.errors import UserError

if TYPE_CHECKING:  # annotations only: the registry imports no algorithm
    import numpy as np

    from apprentice.data.dataset import Dataset
    from apprentice.nn.policy import Policy
    from apprentice.rl.learner import Learner
    from apprentice.runlog import RunLog

Kind = Literal["learner", "imitation", "reward"]
KINDS: Mapping[Kind, str] = {
    "learner": "RL learners (experts trained on a task's reward; the inner loop of imitation)",
    "imitation": "Imitation: a policy learned from demonstrations",
    "reward": "Reward learning (inverse RL): the reward behind the demonstrations, and a policy",
}
"""Each kind of algorithm, as the CLI's help headings name it."""
_NOUNS: Mapping[Kind, str] = {
    "learner": "RL",
    "imitation": "imitation",
    "reward": "reward-learning",
}


@dataclass(frozen=True, kw_only=True)
class Task:
    """What a run hands an imitation or reward learner."""

    env_id: str
    """The environment to learn in (its spaces match the demonstrations')."""
    demos: Dataset | None = None
    """The demonstrations (None for an algorithm registered ``takes_demos=False``)."""
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    """Keyword arguments of the environment (``--env-set``; the pursuit game's opponent, say)."""
    seed: int
    """Seed of everything random in the algorithm."""
    expert: Policy | None = None
    """Labels the states the learner visits (algorithms registered ``needs_expert``)."""
    learner: Learner | None = None
    """The RL learner in the loop, not yet trained (algorithms registered with ``learner``)."""
    steps: int | None = None
    """Env steps of that learner."""
    folder: Path | None = None
    """Where a ``resumable`` algorithm saves its rounds (continued if they are there)."""
    log: RunLog | None = None
    """TensorBoard log of the run."""
    callback: Callable[[Learner, Mapping[str, float]], bool | None] | None = None
    """Called with the RL learner in the loop and its metrics after each of its updates (a
    benchmark's learning curve, a run's ``--time``); returning False ends training there.
    Algorithms without a learner ignore it."""
    progress: bool = True
    """Show progress bars."""

    def demonstrations(self) -> Dataset:
        """The demonstrations, which every algorithm registered ``takes_demos`` is handed."""
        if self.demos is None:
            raise UserError(f"learning in {self.env_id} needs demonstrations; none were given")
        return self.demos


@dataclass(frozen=True, kw_only=True)
class Curve:
    """A figure per iteration, drawn by the run as ``curve.png``."""

    values: list[float]
    ylabel: str
    xlabel: str = "iteration"
    steps: list[int] | None = None
    """The x value of each point (default 0, 1, ...)."""


@dataclass(frozen=True, kw_only=True)
class Trained:
    """What an imitation or reward learner hands back to the run."""

    policy: Policy
    """The policy to save and evaluate."""
    headline: str
    """One phrase on what the training did, for the line the CLI prints ("12 epochs", ...)."""
    reward: Any = None
    """The learned reward (something with ``save(path, overwrite=...)``), if any."""
    env_steps: int = 0
    """Env steps the training took."""
    figures: Mapping[str, Any] = field(default_factory=dict)
    """The algorithm's own figures for ``train.json`` (JSON-serialisable)."""
    curve: Curve | None = None
    """A per-iteration figure to draw (EVD, margin, fitness, feature gap)."""
    start_policy: Policy | None = None
    """The policy the training started from (a BC warm start), evaluated beside the final one."""
    reward_map: np.ndarray | None = None
    """Per-state learned reward on a grid world, drawn with the true one as ``reward.png``."""


@dataclass(frozen=True, kw_only=True)
class Example:
    """A small run of an algorithm: a task it learns and a budget of about a second.

    ``apprentice train ALGO --help`` (``expert train`` for learners) shows it as a command, and
    the conformance test runs it for every registered algorithm: the same seed gives the same
    policy, a saved policy (and reward) loads and acts the same, and a resumable run stopped
    halfway and continued ends where an uninterrupted one does.
    """

    env: str
    """The task (an env id)."""
    steps: int | None = None
    """Env steps: a learner's, or the RL learner's in the loop (None: the algorithm's own)."""
    settings: tuple[str, ...] = ()
    """``FIELD=VALUE`` items (``learner.FIELD=VALUE`` for the RL learner in the loop)."""
    expert: str | None = None
    """Imitation and reward learners: who demonstrates (``scripted:NAME``); None for one that
    takes no demonstrations."""
    demos: int = 2
    """Episodes demonstrated."""
    features: str | None = None
    """Features the demonstrations record (``demos collect --features``)."""

    def command(self, algo: str, kind: Kind) -> str:
        """The example as ``apprentice`` command lines."""
        sets = "".join(f" --set {item}" for item in self.settings)
        steps = "" if self.steps is None else f" --steps {self.steps}"
        if kind == "learner":
            return (
                f"apprentice expert train {self.env} --algo {algo}{steps}{sets} --out runs/{algo}"
            )
        if self.expert is None:  # an algorithm that learns without demonstrations
            return f"apprentice train {algo} {self.env}{steps}{sets} --out runs/{algo}"
        feats = "" if self.features is None else f" --features {self.features}"
        return (
            f"apprentice demos collect {self.expert} {self.env} --episodes {self.demos}{feats} "
            f"--out demos/{algo}\n"
            f"apprentice train {algo} --env {self.env} --demos demos/{algo}{steps}{sets} "
            f"--out runs/{algo}"
        )


@dataclass(frozen=True, kw_only=True)
class Algorithm:
    """One registered algorithm (see the module docstring)."""

    config: type[Any]
    """Its config class: a frozen dataclass whose ``algo`` and ``kind`` name it."""
    summary: str
    """What it does, in a sentence or two (``apprentice train --help``)."""
    make: Callable[..., Any]
    """A learner: its :class:`~apprentice.rl.learner.Learner` class, ``make(config, seed=)``.
    Imitation and reward learners: ``make(config, task) -> Trained``."""
    check: Callable[[Any, str, Any, Mapping[str, Any]], None] | None = None
    """``check(config, env_id, demos, env_kwargs)`` (``demos`` None for an algorithm that takes
    none): what the run would trip on later (the env
    made with ``env_kwargs`` lacks known dynamics, the demonstrations lack features, ...), raised
    before anything is written."""
    needs_expert: bool = False
    """It asks an expert to label the states its learner visits (DAgger's rounds)."""
    learner: Callable[[Any, int, Any, Any], Learner | None] | None = None
    """``learner(config, seed, observation_space, action_space)``: the RL learner it drives, which the run
    builds (so that ``--set learner.FIELD=V`` can change it) and hands over in ``task.learner``,
    or None where it drives none on a task of these spaces (apprenticeship learning plans a grid
    world exactly; ``learner.*`` settings are then refused); None: it drives none."""
    learner_steps: int | Callable[[str, Learner], int] | None = None
    """Default env steps of that learner (``--steps``), or ``steps(env_id, learner)`` where they
    follow the task (its preset's budget); None with a ``learner``: the algorithm
    trains fresh learners of its config for env steps its own config sets (apprenticeship
    learning's ``rl_steps`` per RL step), so its runs take no ``--steps``, ``--time`` or
    ``--target``."""
    resumable: bool = False
    """It saves rounds into ``task.folder`` and continues them (``--resume``)."""
    takes_demos: bool = True
    """It learns from demonstrations (``--demos``); False: from something else (preferences
    asked about its own learner's behaviour)."""
    on_policy: bool = False
    """Learners only: trains from its own latest rollouts, so adversarial imitation can drive
    it through ``reward_fn`` (PPO, TRPO, A2C, ACKTR)."""
    presets: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    """Settings made for a task (``--preset NAME``): ``FIELD=VALUE`` items applied before
    ``--set``."""
    example: Example
    """A small run of it (:class:`Example`)."""

    @property
    def name(self) -> str:
        """The algorithm's name, as the CLI spells it."""
        return str(self.config.algo)

    @property
    def kind(self) -> Kind:
        """learner, imitation or reward."""
        kind: Kind = self.config.kind
        return kind

    def steps(self, env_id: str, learner: Learner | None) -> int | None:
        """Default env steps of the RL learner in the loop on ``env_id`` (None: it has none)."""
        if callable(self.learner_steps):
            return None if learner is None else self.learner_steps(env_id, learner)
        return self.learner_steps


_ALGORITHMS: dict[str, Algorithm] = {}


def register(
    config: type[Any],
    *,
    make: Callable[..., Any],
    summary: str,
    check: Callable[[Any, str, Any, Mapping[str, Any]], None] | None = None,
    needs_expert: bool = False,
    learner: Callable[[Any, int, Any, Any], Learner | None] | None = None,
    learner_steps: int | Callable[[str, Learner], int] | None = None,
    resumable: bool = False,
    takes_demos: bool = True,
    on_policy: bool = False,
    presets: Mapping[str, tuple[str, ...]] | None = None,
    example: Example,
) -> Algorithm:
    """Register the algorithm whose config class is ``config``; return its entry.

    ``config`` must define ``algo`` itself (a subclass does not inherit its parent's name) and
    have a ``kind`` of :data:`Kind`. Registering a name again replaces the entry (a module
    reloaded, or a test's toy algorithm).
    """
    name = config.__dict__.get("algo")
    if not isinstance(name, str) or not name:
        raise TypeError(f"{config.__name__} must name its algorithm: algo: ClassVar[str] = ...")
    kind = getattr(config, "kind", None)
    if kind not in get_args(Kind):
        raise TypeError(f"{config.__name__}.kind must be one of {get_args(Kind)}, got {kind!r}")
    if learner is None and learner_steps is not None:
        raise TypeError(f"{name}: learner_steps are the env steps of a learner; give learner")
    entry = Algorithm(
        config=config,
        make=make,
        summary=summary,
        check=check,
        needs_expert=needs_expert,
        learner=learner,
        learner_steps=learner_steps,
        resumable=resumable,
        takes_demos=takes_demos,
        on_policy=on_policy,
        presets=dict(presets or {}),
        example=example,
    )
    _ALGORITHMS[name] = entry
    return entry


def unregister(name: str) -> None:
    """Remove a registration (for tests that register a toy algorithm)."""
    _ALGORITHMS.pop(name, None)


def algorithms(*kinds: Kind) -> list[Algorithm]:
    """The registered algorithms of these kinds (all kinds when none given), by kind and name."""
    order = list(get_args(Kind))
    chosen = [a for a in _ALGORITHMS.values() if not kinds or a.kind in kinds]
    return sorted(chosen, key=lambda a: (order.index(a.kind), a.name))


def names(*kinds: Kind) -> list[str]:
    """The names of :func:`algorithms` of these kinds."""
    return [a.name for a in algorithms(*kinds)]


def get(name: str, *kinds: Kind) -> Algorithm:
    """The algorithm called ``name`` (of one of ``kinds``, when given); an error lists choices."""
    entry = _ALGORITHMS.get(name)
    if entry is None or (kinds and entry.kind not in kinds):
        what = "".join(f"{_NOUNS[k]} " for k in kinds[:1])
        choices = ", ".join(names(*kinds)) or "none registered"
        raise UserError(f"unknown {what}algorithm {name!r}; choose one of {choices}")
    return entry


def learner(name: str) -> type[Learner]:
    """The :class:`~apprentice.rl.learner.Learner` class registered as ``name``."""
    return cast("type[Learner]", get(name, "learner").make)


def of_config(config: Any) -> Algorithm:
    """The algorithm a config (or config class) belongs to."""
    cls = config if isinstance(config, type) else type(config)
    for entry in _ALGORITHMS.values():
        if entry.config is cls:
            return entry
    raise UserError(f"{cls.__name__} is not the config of a registered algorithm")
