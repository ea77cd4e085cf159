"""The end-to-end flow on CartPole-v1, with defaults that need no arguments.

expert -> demonstrations on disk (Minari) -> checked and loaded back -> each policy evaluated ->
a table of returns, expert-normalized scores and wall times (and TensorBoard events, and JSON).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from gymnasium.vector import VectorEnv

from apprentice.data import Dataset, check_dataset, collect, load_dataset, save_dataset
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.eval import References, evaluate
from apprentice.experts import resolve_expert
from apprentice.nn import Policy, RandomPolicy
from apprentice.runlog import RunLog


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

    dagger_rounds: int = 2
    """DAgger rounds after its initial behaviour cloning."""

    adversarial_steps: int = 300_000
    """Generator env steps of GAIL and AIRL, which learn from the first demonstration only."""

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
    sizes = (config.n_demos, config.eval_episodes, config.expert_steps, config.dagger_rounds)
    if min(*sizes, config.adversarial_steps) < 1:
        raise UserError(
            "quickstart: n_demos, eval_episodes, expert_steps, dagger_rounds and "
            "adversarial_steps must be at least 1"
        )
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
                *_imitators(config, dataset, expert, env, log, progress),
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
    dataset: Dataset,
    expert: Policy,
    env: VectorEnv,
    log: RunLog,
    progress: bool,
) -> list[tuple[str, Policy, float]]:
    """BC and DAgger on the demonstrations, GAIL and AIRL on the first; saved to out/NAME.

    GAIL's and AIRL's learned rewards are saved to out/NAME-reward.
    """
    from apprentice.il import BC, DAggerConfig, airl, dagger, gail

    out = Path(config.out)
    start = time.perf_counter()
    bc = BC(dataset.metadata.observation_space, dataset.metadata.action_space, seed=config.seed)
    bc.fit(dataset, log=log, progress=progress)
    bc_s = time.perf_counter() - start
    rounds = DAggerConfig(rounds=config.dagger_rounds, n_envs=env.num_envs)
    result = dagger(env, dataset, expert, rounds, seed=config.seed, progress=progress)
    trained = [("bc", bc.policy, bc_s), ("dagger", result.policy, result.train_s)]
    one = dataset.take(1)
    for name, run in (("gail", gail), ("airl", airl)):
        # the env id, not the 8-copy env: the generator steps its own n_envs (32 for PPO)
        adv = run(config.env_id, one, config.adversarial_steps, seed=config.seed, progress=progress)
        adv.reward.save(out / f"{name}-reward", overwrite=(out / f"{name}-reward").is_dir())
        trained.append((name, adv.policy, adv.train_s))
    for name, policy, _ in trained:
        policy.save(out / name, overwrite=(out / name / "config.json").is_file())
    return trained


def _expert(
    config: QuickstartConfig, env: VectorEnv, out: Path, progress: bool
) -> tuple[Policy, float]:
    """The demonstrator and the seconds spent training it (an RL expert is saved to out/expert)."""
    from apprentice.rl import LEARNERS

    obs_space, act_space = env.single_observation_space, env.single_action_space
    if config.expert not in LEARNERS:
        return resolve_expert(config.expert, obs_space, act_space, seed=config.seed), 0.0
    learner = LEARNERS[config.expert](seed=config.seed)
    start = time.perf_counter()
    policy = learner.learn(config.env_id, config.expert_steps, progress=progress)
    train_s = time.perf_counter() - start
    policy.save(out / "expert", overwrite=(out / "expert" / "config.json").is_file())
    return policy, train_s
