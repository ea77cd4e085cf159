"""Learning from demonstrations into a run folder: what ``apprentice train ALGO`` calls.

One driver for every imitation and reward-learning algorithm of :mod:`apprentice.registry`:
resolve the inputs (settings, demonstrations, the expert, the RL learner in the loop), check
everything before ``--out`` is touched, train through the algorithm's registered ``make``, save
the policy, the learned reward and the plots, evaluate, and write ``train.json`` (see
:mod:`apprentice.runs.folder` for the folder's layout).
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apprentice import registry
from apprentice.config import build_config, parse_overrides
from apprentice.data import Dataset, load_dataset
from apprentice.envs import make, make_vec
from apprentice.envs.tabular import TabularMDP
from apprentice.errors import DataError, Note, UserError
from apprentice.eval.plots import curve, grid_maps
from apprentice.experts import resolve_expert
from apprentice.experts.human import KeyboardExpert
from apprentice.nn.policy import Policy
from apprentice.registry import Algorithm, Task, Trained
from apprentice.rl.common import check_env_id
from apprentice.rl.learner import Learner
from apprentice.runlog import RunLog
from apprentice.runs.budget import Budget, Watch, stop_text
from apprentice.runs.folder import RunFolder
from apprentice.runs.result import RunResult, final_evaluation

LEARNER = "learner."
"""Prefix of the ``--set`` items that set the RL learner in the loop."""
EVAL_EPISODES = 20
"""Episodes of the final evaluation when none are given."""


@dataclass(frozen=True, kw_only=True)
class ImitationArgs:
    """The arguments of a run, as its ``args.json`` holds them (so that --resume needs --out)."""

    algo: str
    """A registered imitation or reward-learning algorithm."""
    env: str | None = None
    """Gymnasium environment id."""
    demos: str | None = None
    """Dataset folder or Minari id of the demonstrations."""
    expert: str | None = None
    """Labels the states of algorithms that ask (default: the dataset's expert) and sets the
    normalized score: a policy or run folder, ``scripted:NAME``, ``random`` or ``human``."""
    overrides: tuple[str, ...] = ()
    """``FIELD=VALUE`` settings (``learner.FIELD=VALUE`` for the RL learner in the loop)."""
    preset: str | None = None
    """Settings made for a task, applied before ``overrides``."""
    seed: int | None = None
    """Seed of everything random (default 0)."""
    eval_episodes: int | None = None
    """Episodes of the final evaluation (default :data:`EVAL_EPISODES`)."""
    steps: int | None = None
    """Env steps of the RL learner in the loop (default: the algorithm's)."""
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    """Keyword arguments of the environment (``--env-set``), e.g. the pursuit game's opponent."""


def _listed(names: Sequence[str]) -> str:
    """``a, b and c``."""
    return " and ".join([", ".join(names[:-1]), names[-1]] if len(names) > 1 else names)


def settings(algorithm: Algorithm, overrides: Sequence[str], preset: str | None = None) -> Any:
    """The algorithm's config with ``preset``'s and then ``overrides``' items set.

    ``learner.FIELD=V`` items are left for :func:`build_learner`.
    """
    items = [*_preset(algorithm, preset), *overrides]
    own = [i for i in items if not i.strip().startswith(LEARNER)]
    if len(own) < len(items) and algorithm.learner is None:
        users = sorted(a.name for a in registry.algorithms() if a.learner is not None)
        raise UserError(
            f"--set learner.*: {algorithm.name} has no RL learner in the loop; it is for "
            f"{_listed(users)}"
        )
    return build_config(algorithm.config, own)


def _preset(algorithm: Algorithm, preset: str | None) -> tuple[str, ...]:
    if preset is None:
        return ()
    if preset not in algorithm.presets:
        known: dict[str, list[str]] = {}
        for entry in registry.algorithms():
            for name in entry.presets:
                known.setdefault(name, []).append(entry.name)
        listed = "; ".join(f"{name} ({', '.join(algos)})" for name, algos in known.items())
        raise UserError(
            f"--preset {preset!r}: none for {algorithm.name}; presets: {listed or 'none'}"
        )
    return algorithm.presets[preset]


def build_learner(
    algorithm: Algorithm,
    config: Any,
    overrides: Sequence[str],
    *,
    seed: int,
    observation_space: Any,
    action_space: Any = None,
    preset: str | None = None,
) -> Learner | None:
    """The RL learner ``algorithm`` drives (None if none), with the ``learner.*`` items set."""
    if algorithm.learner is None:
        return None
    learner = algorithm.learner(config, seed, observation_space, action_space)
    items = [*_preset(algorithm, preset), *overrides]
    mine = [i.strip()[len(LEARNER) :] for i in items if i.strip().startswith(LEARNER)]
    if mine and learner is None:
        raise UserError(
            f"--set learner.*: {algorithm.name} trains no RL learner on a task observed as "
            f"{observation_space}; drop the learner.* items"
        )
    if mine and learner is not None:
        cls = type(learner.config)
        fields = parse_overrides(cls, mine, LEARNER)
        try:
            learner.config = dataclasses.replace(learner.config, **fields)
        except TypeError as exc:
            raise UserError(f"--set learner.*: {exc}") from exc
    return learner


def fit(algorithm: Algorithm, config: Any, task: Task) -> tuple[Trained, float]:
    """Train ``algorithm`` on ``task``; return what it handed back and the wall time."""
    start = time.perf_counter()
    trained: Trained = algorithm.make(config, task)
    return trained, time.perf_counter() - start


def train_imitation(
    args: ImitationArgs,
    out: str | Path,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
    budget: Budget | None = None,
) -> RunResult:
    """Train ``args.algo`` on ``args.demos`` in ``args.env`` into ``out``.

    ``budget`` (``--time``, ``--target``) may end the RL learner in the loop's training early
    (algorithms without one refuse it); ``train.json``'s ``stopped`` says why it ended.

    ``args.expert`` labels the rounds of algorithms that ask for labels (default: the expert the
    dataset names) and sets the normalized score (default: the dataset's expert, when it can be
    found here). With ``resume``, an interrupted run of a resumable algorithm in ``out``
    continues after its last finished round, with the arguments saved in ``out/args.json``
    (arguments given again must be the same). Every check runs before anything in ``out`` is
    written or removed, so a mistake never costs a saved run.
    """
    algorithm = registry.get(args.algo, "imitation", "reward")
    if args.eval_episodes is not None and args.eval_episodes < 1:
        raise UserError("--eval-episodes must be at least 1")
    # an algorithm whose RL learner's env steps are its own setting (learner_steps None)
    # trains fresh learners of that config: no one run of a learner to count or to stop
    stepped = [a.name for a in registry.algorithms() if a.learner_steps is not None]
    if args.steps is not None and (algorithm.learner_steps is None or args.steps < 1):
        raise UserError(f"--steps is the env steps of {_listed(stepped)} runs, at least 1")
    if budget is not None and budget.active and algorithm.learner_steps is None:
        raise UserError(
            f"--time and --target stop the RL learner in the loop of {_listed(stepped)} runs; "
            f"{algorithm.name} has "
            + ("none" if algorithm.learner is None else "a fresh one per step")
        )
    if resume and overwrite:
        raise UserError("give --resume (continue the run in --out) or --overwrite (replace it)")
    folder = RunFolder(out)
    if resume:
        args = _resumed(algorithm, folder, args)
    else:
        folder.check_new(overwrite=overwrite)
        demos = args.demos
        if demos is not None and Path(demos).exists():  # absolute: --resume works from anywhere
            demos = str(Path(demos).resolve())
        args = dataclasses.replace(args, demos=demos, seed=args.seed or 0)
    if algorithm.takes_demos and args.demos is None:
        raise UserError("--demos is required: the dataset of demonstrations to learn from")
    if not algorithm.takes_demos and args.demos is not None:
        raise UserError(
            f"--demos: {algorithm.name} learns from comparisons of its own learner's behaviour, "
            "not from demonstrations; drop --demos"
        )
    if args.env is None:
        demos_option = " --demos ..." if algorithm.takes_demos else ""
        raise UserError(
            f"give the environment id, e.g. `apprentice train {args.algo} CartPole-v1{demos_option}`"
        )
    env_id, seed = args.env, int(args.seed or 0)
    eval_episodes = args.eval_episodes or EVAL_EPISODES
    config = settings(algorithm, args.overrides, args.preset)
    dataset = None if args.demos is None else load_dataset(args.demos)
    if dataset is None:
        with make(env_id, **args.env_kwargs) as probe:
            obs_space, act_space = probe.observation_space, probe.action_space
    else:
        obs_space, act_space = dataset.metadata.observation_space, dataset.metadata.action_space
        check_env_id(
            env_id,
            obs_space,
            act_space,
            f"{env_id} does not match the demonstrations",
            **args.env_kwargs,
        )
    if algorithm.check is not None:
        algorithm.check(config, env_id, dataset, args.env_kwargs)
    spec, labeler, scorer = _experts(algorithm, args.expert, dataset, (obs_space, act_space), seed)
    if isinstance(labeler, KeyboardExpert):
        if getattr(config, "n_envs", 1) != 1:
            config = dataclasses.replace(config, n_envs=1)  # a person labels one game at a time
        progress = False  # a live progress bar would overwrite the questions at the terminal
        warnings.warn(
            f"{algorithm.name}: you will be asked for the action in "
            f"{getattr(config, 'steps_per_round', 'the')} states in each of "
            f"{getattr(config, 'rounds', 'its')} rounds (--set steps_per_round=N to change); q "
            "stops, and --resume continues after the last finished round",
            Note,
            stacklevel=2,
        )
    learner = build_learner(
        algorithm,
        config,
        args.overrides,
        seed=seed,
        observation_space=obs_space,
        action_space=act_space,
        preset=args.preset,
    )
    eval_env = make_vec(env_id, min(8, eval_episodes), **args.env_kwargs)
    log_dir = folder.log_dir(algorithm.name)
    steps = args.steps or algorithm.steps(env_id, learner)
    watch = None
    if learner is not None and steps is not None:
        watch = Watch(budget or Budget(), learner.env_steps + steps, eval_env, seed=seed + 2)
    task = Task(
        env_id=env_id,
        env_kwargs=dict(args.env_kwargs),
        demos=dataset,
        seed=seed,
        expert=labeler,
        learner=learner,
        steps=steps,
        folder=folder.path / "rounds" if algorithm.resumable else None,
        progress=progress,
        callback=watch,
    )
    try:
        # every mistake above is found before the folder is touched
        saved = dataclasses.replace(args, eval_episodes=eval_episodes)
        folder.start(dataclasses.asdict(saved), resume=resume)
        with RunLog(log_dir) as log:
            if watch is not None:
                watch.start(learner.env_steps if learner is not None else 0)
            trained, train_s = fit(algorithm, config, dataclasses.replace(task, log=log))
        _save(folder, trained, algorithm.name, env_id, args.env_kwargs)
        evaluation = final_evaluation(
            trained.policy, eval_env, eval_episodes, seed=seed + 1, expert=scorer, progress=progress
        )
        start_eval = None
        if trained.start_policy is not None:
            start_eval = final_evaluation(
                trained.start_policy, eval_env, eval_episodes, seed=seed + 1, expert=scorer
            )
    finally:
        eval_env.close()
    result = RunResult(
        algo=algorithm.name,
        kind=algorithm.kind,
        env_id=env_id,
        seed=seed,
        config=dataclasses.asdict(config),
        env_steps=trained.env_steps,
        train_s=train_s,
        eval=evaluation,
        headline=("" if dataset is None else f"{dataset.n_steps} demonstrated steps, ")
        + trained.headline
        + ("" if watch is None else stop_text(watch)),
        policy=str(folder.path / "policy"),
        reward=None if trained.reward is None else str(folder.path / "reward"),
        figures={**trained.figures, **({} if watch is None else watch.figures())},
        demos=None if dataset is None else {"path": str(args.demos), **dataset.fingerprint()},
        expert=spec,
        log_dir=str(log_dir),
        start_eval=start_eval,
    )
    folder.write_json("train.json", result.to_dict())
    return result


def _resumed(algorithm: Algorithm, folder: RunFolder, given: ImitationArgs) -> ImitationArgs:
    """The arguments saved in ``folder``; those given again must agree with them."""
    if not algorithm.resumable:
        users = [a.name for a in registry.algorithms() if a.resumable]
        raise UserError(
            f"--resume continues {_listed(users)} runs; a {algorithm.name} run has no rounds"
        )
    folder.check_resumable("args.json")
    saved = folder.saved_args()
    assert saved is not None  # check_resumable found args.json
    try:
        kept = ImitationArgs(**{**saved, "overrides": tuple(saved.get("overrides", ()))})
    except TypeError as exc:
        raise DataError(
            f"{folder.path / 'args.json'}: not the arguments of an apprentice train run ({exc}); "
            "start a new run with --overwrite"
        ) from exc
    for name in (f.name for f in dataclasses.fields(ImitationArgs)):
        value, was = getattr(given, name), getattr(kept, name)
        if name == "demos" and value is not None and Path(value).exists():
            value = str(Path(value).resolve())
        if value not in (None, (), {}) and value != was:
            raise UserError(
                f"--resume: the run in {folder.path} was started with {name} {was!r}, not "
                f"{value!r}; drop the option or start a new run"
            )
    return kept


def _experts(
    algorithm: Algorithm,
    given: str | None,
    dataset: Dataset | None,
    spaces: tuple[Any, Any],
    seed: int,
) -> tuple[str | None, Policy | None, Policy | None]:
    """``(spec, labeler, scorer)``: the expert named, the one that labels, the one to score by.

    The labeler is for algorithms that ask an expert to label states (``--expert``, else the
    dataset's, and an error without either); the scorer sets the normalized score (``--expert``,
    else the dataset's expert when it resolves here; never a person at the keyboard).
    """
    spec = given or (None if dataset is None else dataset.metadata.expert)
    if algorithm.needs_expert:
        if not spec:
            raise UserError(
                f"{algorithm.name} asks an expert to label the states the learner visits: give "
                "--expert (a policy folder, scripted:NAME or human); the dataset names none"
            )
        labeler = resolve_expert(spec, *spaces, seed=seed)
        return spec, labeler, None if isinstance(labeler, KeyboardExpert) else labeler
    if not spec or spec == "human":
        return None, None, None
    if given is not None:
        return spec, None, resolve_expert(spec, *spaces, seed=seed)
    try:
        return spec, None, resolve_expert(spec, *spaces, seed=seed)
    except UserError as exc:
        warnings.warn(
            f"the dataset names its expert {spec!r}, which is not an expert here ({exc}); no "
            "normalized score (give --expert to have one)",
            Note,
            stacklevel=3,
        )
        return None, None, None


def _save(
    folder: RunFolder, trained: Trained, algo: str, env_id: str, env_kwargs: dict[str, Any]
) -> None:
    """The policy, the learned reward and the plots of a finished training, into ``folder``."""
    trained.policy.save(folder.path / "policy", overwrite=(folder.path / "policy").exists())
    if trained.reward is not None:
        trained.reward.save(folder.path / "reward", overwrite=(folder.path / "reward").exists())
    title = f"{algo} on {env_id}"
    if trained.curve is not None and trained.curve.values:
        c = trained.curve
        curve(
            c.values,
            folder.path / "curve.png",
            ylabel=c.ylabel,
            xlabel=c.xlabel,
            steps=c.steps,
            title=title,
        )
    if trained.reward_map is not None:
        with make(env_id, **env_kwargs) as env:
            mdp = getattr(env.unwrapped, "mdp", None)
        if isinstance(mdp, TabularMDP) and mdp.grid_shape is not None:
            grid_maps(mdp, trained.reward_map, folder.path / "reward.png", title=title)
