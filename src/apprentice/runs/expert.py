"""Expert training: an RL learner trained on a task's reward (or a learned one) into a run folder.

What ``apprentice expert train`` calls. The folder holds ``args.json``, ``policy/``,
``checkpoint/`` (rewritten every ``checkpoint_every`` steps, for ``--resume``), ``runs/`` and
``train.json`` (see :mod:`apprentice.runs.folder`).
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gymnasium import spaces

from apprentice import registry
from apprentice.config import build_config
from apprentice.envs import make_vec
from apprentice.envs.vector import fastest_vectorization, limit_fraction, make_vector
from apprentice.errors import Note, UserError
from apprentice.nn.networks import image_layout
from apprentice.rewards import load_reward
from apprentice.rewards.features import LinearFeatureReward
from apprentice.rl.common import check_env_id
from apprentice.rl.learner import Learner, load_learner
from apprentice.rl.presets import Preset, resolve
from apprentice.runs.budget import Budget, Watch, stop_text
from apprentice.runs.folder import RunFolder
from apprentice.runs.result import RunResult, final_evaluation


@dataclass(frozen=True, kw_only=True)
class ExpertArgs:
    """The arguments of an expert-training run, as its ``args.json`` holds them."""

    env: str
    """Gymnasium environment id."""
    algo: str | None = None
    """The RL learner (default: the best one with a preset for ``env``, else the safe default)."""
    steps: int | None = None
    """Env steps to train for (default: the preset's budget)."""
    preset: str = "auto"
    """``auto``: the task's tuned settings (:mod:`apprentice.rl.presets`), else safe defaults;
    ``none``: the safe defaults, as for a task with no preset."""
    seed: int | None = None
    """Seed of everything random (default 0)."""
    overrides: tuple[str, ...] = ()
    """``FIELD=VALUE`` settings of the learner's config."""
    reward: str | None = None
    """A learned reward folder to train on instead of the env's reward."""
    vectorize: str = "auto"
    """Env copies in one process (``sync``), one process each (``async``), or the faster of the
    two for this task (``auto``; see :func:`~apprentice.envs.vector.fastest_vectorization`)."""
    checkpoint_every: int = 50_000
    """Save a resumable checkpoint every this many env steps."""
    eval_episodes: int = 20
    """Episodes of the final evaluation."""
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    """Keyword arguments of the environment (``--env-set``), e.g. the pursuit game's opponent."""
    init: str | None = None
    """A checkpoint folder of an earlier run whose learner (weights, optimizer, observation
    statistics) trains on for ``steps`` more env steps here, on this env: a warm start."""


def choose_preset(
    env_id: str, algo: str | None, preset: str, env_kwargs: dict[str, Any] | None = None
) -> Preset:
    """The settings a run of ``algo`` (None: the best known) on ``env_id`` starts from.

    Looks at one copy of the env for its action space (the safe default's learner) and its
    ``max_episode_steps`` (the safe default's budget); observation standardisation, part of
    the safe defaults, is dropped for observations that are not vectors. A preset's measured
    score is of the env's own settings: ``env_kwargs`` that change them are the preset's
    :attr:`~apprentice.rl.presets.Preset.env_changes` (see :func:`env_changes`).
    """
    if algo is not None:
        registry.learner(algo)  # an unknown name is an error before any env is made
    env = make_vec(env_id, 1, **(env_kwargs or {}))
    try:
        horizon = env.spec.max_episode_steps if env.spec is not None else None
        chosen = resolve(
            env_id, algo, preset, action_space=env.single_action_space, horizon=horizon
        )
        obs = env.single_observation_space
        if chosen.measured and env_kwargs:
            chosen = dataclasses.replace(chosen, env_changes=env_changes(env_id, env, env_kwargs))
    finally:
        env.close()
    vector = isinstance(obs, spaces.Box) and image_layout(obs) is None
    if not vector and chosen.settings.get("normalize_obs"):
        settings = {k: v for k, v in chosen.settings.items() if k != "normalize_obs"}
        chosen = dataclasses.replace(chosen, settings=settings)
    return chosen


def _rules(env: Any) -> Any:
    """The config dataclass holding an env's rules (the pursuit game's), else None."""
    base = env.unwrapped
    copies = getattr(base, "envs", None)
    if isinstance(copies, list | tuple) and copies:
        base = copies[0].unwrapped
    config = getattr(base, "config", None)
    is_config = dataclasses.is_dataclass(config) and not isinstance(config, type)
    return config if is_config else None


def env_changes(env_id: str, env: Any, env_kwargs: Mapping[str, Any]) -> tuple[str, ...]:
    """The settings of ``env`` (``env_id`` made with ``env_kwargs``) unlike ``env_id``'s own.

    An env whose rules are one config dataclass (``env.unwrapped.config``: the pursuit game's
    :class:`~apprentice.envs.pursuit.PursuitConfig`) is compared field by field with the
    config of ``env_id`` made without them, so a setting given at its own value (``team=human``)
    changes nothing; any other keyword argument counts as a change. ``KEY=VALUE`` each.
    """
    mine = _rules(env)
    if mine is None:
        return tuple(f"{k}={v}" for k, v in env_kwargs.items())
    own = make_vec(env_id, 1)
    try:
        theirs = _rules(own)
    finally:
        own.close()
    names = [f.name for f in dataclasses.fields(mine) if f.init]
    if type(theirs) is not type(mine):
        names = []
    changed = [f"{n}={getattr(mine, n)}" for n in names if getattr(mine, n) != getattr(theirs, n)]
    return (*changed, *(f"{k}={v}" for k, v in env_kwargs.items() if k not in names))


def new_learner(
    env_id: str,
    algo: str | None,
    preset: str,
    overrides: Sequence[str],
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
) -> tuple[Learner, Preset]:
    """The learner a new run of ``apprentice expert train`` trains, and the preset it starts from.

    ``overrides`` (``--set`` items) apply over the preset's settings.
    """
    chosen = choose_preset(env_id, algo, preset, env_kwargs)
    cls = registry.learner(chosen.algo)
    config = build_config(cls.config_class, (*chosen.overrides(), *overrides))
    return cls(config, seed=seed), chosen


def _simulator_figures(raw: float | None, speed: float) -> dict[str, float]:
    """One env's raw steps/s and the run's share of the machine's limit, when measured."""
    if raw is None:
        return {}
    return {
        "simulator_steps_per_second": raw,
        "simulator_limit_fraction": limit_fraction(speed, raw),
    }


def train_expert(
    args: ExpertArgs,
    out: str | Path,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
    budget: Budget | None = None,
) -> RunResult:
    """Train ``args.algo`` on ``args.env`` into ``out``; return what ``train.json`` holds.

    ``budget`` (``--time``, ``--target``) may end training before ``args.steps``: the run then
    finishes as a whole one does, its checkpoint still resumable to the full budget, and
    ``train.json``'s ``stopped`` says why (see :mod:`apprentice.runs.budget`).

    With ``args.reward`` (a learned reward folder, e.g. a gail or airl run's ``reward/``), the
    learner optimises that reward instead of the env's (a feature MaxEnt reward, which reads the
    simulator, by wrapping the training env in its ``FeatureReward``); the final evaluation still
    reports the env's own return.

    With ``overwrite``, the run already in ``out`` is removed when training starts. With
    ``resume``, ``out/checkpoint`` is loaded and its interrupted run finished; the algorithm,
    steps, seed, settings and reward then come from the run (giving different ones is an error).
    Every check runs before anything in ``out`` is written or removed.
    """
    folder = RunFolder(out)
    ckpt = folder.path / "checkpoint"
    if min(args.checkpoint_every, args.eval_episodes, args.steps or 1) < 1:
        raise UserError("--steps, --checkpoint-every and --eval-episodes must be at least 1")
    if resume and overwrite:
        raise UserError("give --resume (finish the run in --out) or --overwrite (replace it)")
    reward = None if args.reward is None else str(Path(args.reward).resolve())
    chosen: Preset | None = None
    if resume:
        folder.check_resumable("checkpoint")
        saved = (folder.saved_args() or {}).get("reward")
        if reward is not None and reward != saved:
            raise UserError(f"--resume: the run in {folder.path} was trained with --reward {saved}")
        if args.overrides:
            raise UserError("--resume continues a run with its saved config; drop --set")
        if args.steps is not None:
            raise UserError("--resume finishes the saved run's own --steps; drop --steps")
        if args.preset != "auto":
            raise UserError("--resume continues a run with its saved config; drop --preset")
        learner = load_learner(ckpt)
        given = (("--algo", args.algo, learner.algo), ("--seed", args.seed, learner.seed))
        for name, value, kept in given:
            if value is not None and value != kept:
                raise UserError(f"--resume: {ckpt} is a run with {name} {kept}, not {value}")
        if learner.span is None or learner.env_steps >= learner.span[1]:
            raise UserError(
                f"{folder.path}: the run there is finished ({learner.env_steps} steps), nothing "
                "to resume; pass --overwrite to train it again"
            )
        reward, total = saved, learner.span[1]
    elif args.init is not None:
        folder.check_new(overwrite=overwrite)
        if args.overrides or args.preset != "auto" or args.steps is None:
            raise UserError(
                "a warm start (init) continues a learner with its own settings: give its "
                "--steps, no --set or --preset"
            )
        learner = load_learner(Path(args.init))
        if args.algo is not None and args.algo != learner.algo:
            raise UserError(f"init {args.init}: a {learner.algo} learner, not {args.algo}")
        total = args.steps
    else:
        folder.check_new(overwrite=overwrite)
        learner, chosen = new_learner(
            args.env,
            args.algo,
            args.preset,
            args.overrides,
            0 if args.seed is None else args.seed,
            args.env_kwargs,
        )
        total = chosen.steps if args.steps is None else args.steps
        chosen = dataclasses.replace(chosen, steps=total)
    reward_fn: Any = None
    wrappers: dict[str, Any] = {}
    if reward is not None:
        reward_fn = load_reward(reward)
        what = f"--reward {reward}: does not fit {args.env}"
        check_env_id(args.env, reward_fn.observation_space, reward_fn.action_space, what)
        if isinstance(reward_fn, LinearFeatureReward):  # it reads the simulator: the env pays it
            wrappers = {"wrappers": [reward_fn.wrapper()], "vectorization_mode": "sync"}
            reward_fn = None
    run_args = dataclasses.replace(
        args,
        algo=learner.algo,
        steps=total,
        seed=learner.seed,
        reward=reward,
        overrides=tuple(args.overrides) or (folder.saved_args() or {}).get("overrides", ()),
        preset=chosen.name
        if chosen is not None
        else (folder.saved_args() or {}).get("preset", "auto"),
    )
    n_envs = learner.config.n_envs
    vector = fastest_vectorization(args.env, n_envs, "sync" if wrappers else args.vectorize)
    kwargs = dict(args.env_kwargs or (folder.saved_args() or {}).get("env_kwargs") or {})
    run_args = dataclasses.replace(run_args, env_kwargs=kwargs)
    if wrappers:
        env = make_vec(args.env, n_envs, **wrappers, **kwargs)
    else:
        env = make_vector(args.env, n_envs, vector.mode, **kwargs)
    eval_env = make_vec(args.env, min(n_envs, args.eval_episodes), **kwargs)
    next_save = [learner.env_steps + args.checkpoint_every]

    def save_periodically(lrn: Learner, metrics: dict[str, float]) -> None:
        if lrn.env_steps >= next_save[0]:
            lrn.save(ckpt, overwrite=True)
            next_save[0] = lrn.env_steps + args.checkpoint_every

    end = learner.span[1] if resume and learner.span is not None else learner.env_steps + total
    watch = Watch(budget or Budget(), end, eval_env, seed=learner.seed + 2, then=save_periodically)

    def watched(lrn: Learner, metrics: dict[str, float]) -> bool | None:
        if watch(lrn, metrics) is False:
            lrn.save(ckpt, overwrite=True)  # inside learn(): --resume finishes the budget
            return False
        return None

    log_dir = folder.log_dir(learner.algo)
    steps0, start = learner.env_steps, time.perf_counter()
    try:
        learner.setup(env)  # the learner fits the env's spaces: checked before --out is touched
        if chosen is not None:
            warnings.warn(Note(chosen.line()), stacklevel=2)
        folder.start(dataclasses.asdict(run_args), resume=resume)  # every check is behind us
        watch.start(learner.env_steps)
        common: dict[str, Any] = {
            "reward_fn": reward_fn,
            "callback": watched,
            "log_dir": log_dir,
            "progress": progress,
        }
        if resume:
            learner.resume(env, **common)
        else:
            learner.learn(env, total, **common)
        train_s = time.perf_counter() - start
        if watch.stopped == "budget":
            learner.save(ckpt, overwrite=True)
        learner.policy.save(folder.path / "policy", overwrite=True)
        evaluation = final_evaluation(
            learner.policy, eval_env, args.eval_episodes, seed=learner.seed + 1, progress=progress
        )
    finally:
        env.close()
        eval_env.close()
    # of training alone: a --target's evaluations are part of the clock, not of the learner's speed
    speed = (learner.env_steps - steps0) / max(train_s - watch.eval_s, 1e-9)
    result = RunResult(
        algo=learner.algo,
        kind="learner",
        env_id=args.env,
        seed=learner.seed,
        config=dataclasses.asdict(learner.config),
        env_steps=learner.env_steps,
        train_s=train_s,
        eval=evaluation,
        headline=f"{learner.env_steps} steps ({speed:.0f} steps/s){stop_text(watch)}",
        policy=str(folder.path / "policy"),
        reward=reward,
        figures={
            "steps_per_second": speed,
            "checkpoint": str(ckpt),
            "preset": run_args.preset,
            "vectorization": vector.mode,
            **watch.figures(),
            **_simulator_figures(vector.raw_steps_per_second, speed),
            **(
                {}
                if chosen is None or chosen.reference is None
                else {"reference": chosen.reference}
            ),
        },
        log_dir=str(log_dir),
    )
    folder.write_json("train.json", result.to_dict())
    return result
