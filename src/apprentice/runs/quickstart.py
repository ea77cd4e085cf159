"""The end-to-end flow on CartPole-v1, with defaults that need no arguments.

expert -> demonstrations on disk (Minari) -> checked and loaded back -> each policy evaluated ->
a table of returns, expert-normalized scores and wall times (and TensorBoard events, and JSON).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from gymnasium.vector import VectorEnv

from apprentice import registry
from apprentice.data import Dataset, check_dataset, collect, load_dataset, save_dataset
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.eval import References, evaluate
from apprentice.experts import resolve_expert
from apprentice.nn import Policy, RandomPolicy
from apprentice.registry import Algorithm, Task
from apprentice.runlog import RunLog
from apprentice.runs.imitation import build_learner, fit, settings


@dataclass(frozen=True, kw_only=True)
class QuickstartConfig:
    """Settings of ``apprentice quickstart``."""

    env_id: str = "CartPole-v1"
    """Gymnasium environment id."""

    expert: str = "ppo"
    """The demonstrator: an RL algorithm trained here (``ppo``, ``a2c``, ...), ``scripted:NAME``,
    ``random`` or a policy folder."""

    expert_steps: int = 100_000
    """Environment steps of the expert's training, when the expert is an RL algorithm."""

    n_demos: int = 10
    """Number of expert episodes recorded as demonstrations."""

    imitators: tuple[str, ...] = ("bc", "dagger", "gail", "airl")
    """The imitation learners compared, each with its defaults but for ``rounds`` and
    ``learner_steps``."""

    rounds: int = 2
    """Rounds of the learners that ask the expert to label (DAgger), after their initial BC."""

    learner_steps: int = 200_000
    """Env steps of the RL learner of those that drive one (GAIL, AIRL), which learn from the
    first demonstration alone (on CartPole-v1, seeds 0 and 2 reached 1.00 normalized with
    200k, seed 1 with 100k; seed 0 was at 0.63 after 100k)."""

    eval_episodes: int = 50
    """Episodes per policy evaluation."""

    n_envs: int = 8
    """Environment copies stepped together."""

    seed: int = 0
    """Seed of everything random in the run."""

    out: Path = Path("quickstart-out")
    """Folder for the run's outputs (its previous contents from a quickstart are replaced)."""


def run_quickstart(config: QuickstartConfig, *, progress: bool = True) -> dict[str, Any]:
    """Run the flow; return ``{"rows": [one per policy], "demos": {...}}``.

    The same is written to ``out/results.json``; TensorBoard events go to ``out/runs``.
    """
    sizes = (config.n_demos, config.eval_episodes, config.expert_steps, config.rounds)
    if min(*sizes, config.learner_steps) < 1:
        raise UserError(
            "quickstart: n_demos, eval_episodes, expert_steps, rounds and learner_steps must be "
            "at least 1"
        )
    imitators = [registry.get(name, "imitation", "reward") for name in config.imitators]
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    env = make_vec(config.env_id, config.n_envs)
    obs_space, act_space = env.single_observation_space, env.single_action_space
    rows: list[dict[str, Any]] = []
    try:
        with RunLog(out / "runs" / time.strftime("quickstart-%Y%m%d-%H%M%S")) as log:
            log.text("config", json.dumps(asdict(config), default=str))
            expert, expert_train_s = _expert(config, env, out, progress)

            start = time.perf_counter()
            demos = collect(
                expert,
                env,
                n_episodes=config.n_demos,
                seed=config.seed,
                deterministic=True,
                progress=progress,
            )
            dataset = Dataset.from_trajectories(
                demos,
                env=env,
                env_id=config.env_id,
                expert=config.expert,
                algorithm="apprentice quickstart",
                description="Expert demonstrations for the quickstart",
            )
            folder = save_dataset(dataset, out / "demos", overwrite=True)
            problems = check_dataset(folder)
            if problems:
                raise RuntimeError(
                    f"quickstart wrote a dataset that fails its check: {problems[0]}"
                )
            if load_dataset(folder) != dataset:
                raise RuntimeError("quickstart: the dataset read back differs from the one written")
            demo_time = time.perf_counter() - start

            policies: list[tuple[str, Policy, float]] = [
                ("random", RandomPolicy(obs_space, act_space, seed=config.seed), 0.0),
                ("expert", expert, expert_train_s),
                *_imitators(config, imitators, dataset, expert, log, progress),
            ]
            results = []
            for name, policy, train_time in policies:
                t0 = time.perf_counter()
                result = evaluate(
                    policy,
                    env,
                    config.eval_episodes,
                    seed=config.seed + 1,
                    deterministic=True,
                    progress=progress,
                )
                results.append((name, result, train_time, time.perf_counter() - t0))
            refs = References(random=results[0][1].mean_return, expert=results[1][1].mean_return)
            for step, (name, result, train_time, eval_time) in enumerate(results):
                row = {
                    "policy": name,
                    "return": result.mean_return,
                    "std": result.std_return,
                    "normalized": (result.mean_return - refs.random) / (refs.expert - refs.random)
                    if refs.expert != refs.random
                    else None,
                    "episodes": result.n_episodes,
                    "train_s": train_time,
                    "eval_s": eval_time,
                }
                rows.append(row)
                log.scalars(
                    {"mean_return": result.mean_return, "mean_length": result.mean_length},
                    step,
                    prefix=f"quickstart/{name}/",
                )
    finally:
        env.close()
    summary = {
        "config": asdict(config),
        "demos": {
            "path": str(folder),
            "episodes": len(dataset),
            "steps": dataset.n_steps,
            "mean_return": (dataset.return_stats() or {}).get("mean"),
            "collect_s": demo_time,
        },
        "rows": rows,
    }
    (out / "results.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    return summary


def _imitators(
    config: QuickstartConfig,
    imitators: list[Algorithm],
    dataset: Dataset,
    expert: Policy,
    log: RunLog,
    progress: bool,
) -> list[tuple[str, Policy, float]]:
    """Each imitation learner trained (and saved to out/NAME; a learned reward to out/NAME-reward).

    Those that label in rounds get ``config.rounds`` rounds on ``config.n_envs`` env copies;
    those that drive an RL learner learn from the first demonstration alone, for
    ``config.learner_steps`` env steps.
    """
    out = Path(config.out)
    meta = dataset.metadata
    trained = []
    for algorithm in imitators:
        own = {f.name for f in dataclasses.fields(algorithm.config)}
        given = {"rounds": config.rounds, "n_envs": config.n_envs} if algorithm.needs_expert else {}
        settings_ = settings(algorithm, [f"{k}={v}" for k, v in given.items() if k in own])
        learner = build_learner(
            algorithm,
            settings_,
            (),
            seed=config.seed,
            observation_space=meta.observation_space,
            action_space=meta.action_space,
        )
        task = Task(
            env_id=config.env_id,
            demos=dataset.take(1) if learner is not None else dataset,
            seed=config.seed,
            expert=expert if algorithm.needs_expert else None,
            learner=learner,
            steps=config.learner_steps,
            log=log,
            progress=progress,
        )
        result, train_s = fit(algorithm, settings_, task)
        name = algorithm.name
        result.policy.save(out / name, overwrite=(out / name / "config.json").is_file())
        if result.reward is not None:
            folder = out / f"{name}-reward"
            result.reward.save(folder, overwrite=folder.is_dir())
        trained.append((name, result.policy, train_s))
    return trained


def _expert(
    config: QuickstartConfig, env: VectorEnv, out: Path, progress: bool
) -> tuple[Policy, float]:
    """The demonstrator and the seconds spent training it (an RL expert is saved to out/expert)."""
    obs_space, act_space = env.single_observation_space, env.single_action_space
    if config.expert not in registry.names("learner"):
        return resolve_expert(config.expert, obs_space, act_space, seed=config.seed, env=env), 0.0
    learner = registry.learner(config.expert)(seed=config.seed)
    start = time.perf_counter()
    policy = learner.learn(config.env_id, config.expert_steps, progress=progress)
    train_s = time.perf_counter() - start
    policy.save(out / "expert", overwrite=(out / "expert" / "config.json").is_file())
    return policy, train_s
