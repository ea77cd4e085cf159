"""Expert training: an RL learner trained on a task's reward (or a learned one) into a run folder.

What ``apprentice expert train`` calls. The folder holds ``args.json``, ``policy/``,
``checkpoint/`` (rewritten every ``checkpoint_every`` steps, for ``--resume``), ``runs/`` and
``train.json`` (see :mod:`apprentice.runs.folder`).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apprentice import registry
from apprentice.config import build_config
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.rewards import load_reward
from apprentice.rewards.features import LinearFeatureReward
from apprentice.rl.common import check_env_id
from apprentice.rl.learner import Learner, load_learner
from apprentice.runs.folder import RunFolder
from apprentice.runs.result import RunResult, final_evaluation

DEFAULT_STEPS = 100_000
"""Env steps of a run when none are given."""


@dataclass(frozen=True, kw_only=True)
class ExpertArgs:
    """The arguments of an expert-training run, as its ``args.json`` holds them."""

    env: str
    """Gymnasium environment id."""
    algo: str | None = None
    """The RL learner (default ``ppo``)."""
    steps: int | None = None
    """Env steps to train for (default :data:`DEFAULT_STEPS`)."""
    seed: int | None = None
    """Seed of everything random (default 0)."""
    overrides: tuple[str, ...] = ()
    """``FIELD=VALUE`` settings of the learner's config."""
    reward: str | None = None
    """A learned reward folder to train on instead of the env's reward."""
    checkpoint_every: int = 50_000
    """Save a resumable checkpoint every this many env steps."""
    eval_episodes: int = 20
    """Episodes of the final evaluation."""


def train_expert(
    args: ExpertArgs,
    out: str | Path,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
) -> RunResult:
    """Train ``args.algo`` on ``args.env`` into ``out``; return what ``train.json`` holds.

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
    if resume:
        folder.check_resumable("checkpoint")
        saved = (folder.saved_args() or {}).get("reward")
        if reward is not None and reward != saved:
            raise UserError(f"--resume: the run in {folder.path} was trained with --reward {saved}")
        if args.overrides:
            raise UserError("--resume continues a run with its saved config; drop --set")
        if args.steps is not None:
            raise UserError("--resume finishes the saved run's own --steps; drop --steps")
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
    else:
        folder.check_new(overwrite=overwrite)
        cls = registry.learner(args.algo or "ppo")
        config = build_config(cls.config_class, args.overrides)
        learner = cls(config, seed=0 if args.seed is None else args.seed)
        total = DEFAULT_STEPS if args.steps is None else args.steps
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
    )
    n_envs = int(getattr(learner.config, "n_envs", 1))
    env = make_vec(args.env, n_envs, **wrappers)
    eval_env = make_vec(args.env, min(n_envs, args.eval_episodes))
    next_save = [learner.env_steps + args.checkpoint_every]

    def save_periodically(lrn: Learner, metrics: dict[str, float]) -> None:
        if lrn.env_steps >= next_save[0]:
            lrn.save(ckpt, overwrite=True)
            next_save[0] = lrn.env_steps + args.checkpoint_every

    log_dir = folder.log_dir(learner.algo)
    steps0, start = learner.env_steps, time.perf_counter()
    try:
        folder.start(dataclasses.asdict(run_args), resume=resume)  # every check is behind us
        common: dict[str, Any] = {
            "reward_fn": reward_fn,
            "callback": save_periodically,
            "log_dir": log_dir,
            "progress": progress,
        }
        if resume:
            learner.resume(env, **common)
        else:
            learner.learn(env, total, **common)
        train_s = time.perf_counter() - start
        learner.save(ckpt, overwrite=True)
        learner.policy.save(folder.path / "policy", overwrite=True)
        evaluation = final_evaluation(
            learner.policy, eval_env, args.eval_episodes, seed=learner.seed + 1, progress=progress
        )
    finally:
        env.close()
        eval_env.close()
    speed = (learner.env_steps - steps0) / max(train_s, 1e-9)
    result = RunResult(
        algo=learner.algo,
        kind="learner",
        env_id=args.env,
        seed=learner.seed,
        config=dataclasses.asdict(learner.config),
        env_steps=learner.env_steps,
        train_s=train_s,
        eval=evaluation,
        headline=f"{learner.env_steps} steps ({speed:.0f} steps/s)",
        policy=str(folder.path / "policy"),
        reward=reward,
        figures={"steps_per_second": speed, "checkpoint": str(ckpt)},
        log_dir=str(log_dir),
    )
    folder.write_json("train.json", result.to_dict())
    return result
