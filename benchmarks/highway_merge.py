"""Imitating the IDM/MOBIL expert on highway-env's merge-v0: BC, GAIL and feature MaxEnt IRL (issue 8).

Protocol: the expert is ``scripted:idm-mobil`` (:func:`apprentice.envs.highway.idm_mobil`,
which reads the simulator). It drives ``--demos`` episodes (``collect`` seed 0), most likely
actions; the learners see only its observations (merge-v0's Kinematics, 5 vehicles x 5
features, flattened by the MLPs) and meta-actions (Discrete(5)):

- ``bc``: :class:`apprentice.il.BC` with ``BCConfig()``;
- ``gail``: :func:`apprentice.il.gail` with ``GAILConfig()`` (PPO generator, its defaults,
  stepping ``--gail-envs`` copies of merge-v0 in an AsyncVectorEnv) for ``--gail-steps`` env
  steps; ``gail-bc`` (opt in with ``--algos``) is the same with a BC warm start;
- ``maxent``: :func:`apprentice.irl.feature_maxent`, a reward linear in the driving features
  (:func:`apprentice.envs.highway.driving_features`: speed, lane, headway, crashed, on the
  merge lane) recorded with the demonstrations, ``FeatureMaxEntConfig()`` with
  ``vectorization="async"``: ``--maxent-iterations`` reward updates, each after
  ``--maxent-steps`` PPO steps (PPO's defaults on ``--gail-envs`` copies); ``maxent-bc`` (opt
  in) is the same with a BC warm start;
- ``random``, ``expert`` and two constant policies, ``always IDLE`` (keep 25 m/s) and ``always
  SLOWER`` (drop to 20 m/s, the traffic's speed), are the references: a learner whose figures
  equal a constant policy's has learned that action.

Every policy then drives ``--episodes`` held-out episodes (``apprentice.eval.highway.drive_highway`` seed 1000, most
likely actions) through :class:`~apprentice.eval.highway.HighwayRecorder`: collision rate,
mean speed (m/s), merge success rate (past the merge, on the main road, no collision), mean
return and length, with the training seconds (one torch thread) and evaluation seconds.
merge-v0 starts every episode from nearly the same scene (three cars with a random lane,
+-5 m and +-1 m/s, and the merging car), so the held-out episodes resemble the demonstrations.

No peer: the imitation 1.0.1 venv
(``benchmarks/peers/README.md``) has no highway-env, so its BC could not be evaluated on
merge-v0 there; the script checks and says so.

    python benchmarks/highway_merge.py [--quick] [--algos bc,gail,gail-bc,maxent] [--gail-steps N]

Prints a table and writes benchmarks/results/highway_merge.json (``--quick``:
highway_merge_quick.json). Default sizes take about 10-12 minutes on this project's 2 cores.
"""

from __future__ import annotations

import argparse
import functools
import json
import platform
import subprocess
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from apprentice.data import Dataset, collect
from apprentice.envs import make_vec
from apprentice.envs.highway import ACTIONS, FEATURE_NAMES, driving_features
from apprentice.eval.highway import drive_highway, summarize_highway
from apprentice.experts import resolve_expert
from apprentice.il import BC, BCConfig, GAILConfig, gail
from apprentice.irl import FeatureMaxEntConfig, feature_maxent
from apprentice.nn import FunctionPolicy, Policy, RandomPolicy
from apprentice.rewards.features import FeatureReward

ENV = "merge-v0"
EXPERT = "scripted:idm-mobil"
EVAL_SEED = 1000
IDLE, SLOWER = ACTIONS.index("IDLE"), ACTIONS.index("SLOWER")
RESULTS = Path(__file__).parent / "results"
DEFAULT_PEER = Path("/work/peer-venvs/imitation/bin/python")
ALGOS = ("bc", "gail", "gail-bc", "maxent", "maxent-bc")
SIZES = {
    # demos, eval episodes, GAIL env steps, MaxEnt iterations, PPO steps per iteration
    "default": (30, 50, 20_000, 10, 2_048),
    "quick": (8, 10, 2_048, 2, 512),
}


def peer_status(python: Path) -> str:
    """Why there is no peer row (the imitation venv must have highway-env to evaluate on merge-v0)."""
    if not python.is_file():
        return f"skipped: no imitation venv at {python}"
    probe = subprocess.run([str(python), "-c", "import highway_env"], capture_output=True)
    if probe.returncode != 0:
        return (
            f"skipped: {python} has no highway-env, so imitation's BC cannot drive merge-v0 there"
        )
    return "skipped: highway-env is in the imitation venv, but no peer runner is written for it"


def _constant(action: int, space: tuple[Any, Any]) -> Policy:
    """The policy that always takes meta-action ``action``."""
    return FunctionPolicy(lambda obs: np.full(len(obs), action, np.int64), *space)


def measure(policy: Policy, name: str, episodes: int, n_envs: int) -> dict[str, Any]:
    """The policy's highway metrics over ``episodes`` held-out episodes."""
    start = time.perf_counter()
    metrics = drive_highway(policy, ENV, episodes, n_envs=n_envs, seed=EVAL_SEED)
    summary = summarize_highway(metrics).to_dict()
    summary["eval_s"] = time.perf_counter() - start
    print(
        f"{name:14s} collisions {summary['collision_rate']:.2f} speed {summary['mean_speed']:.2f} "
        f"merged {summary['merge_rate']:.2f} return {summary['mean_return']:.2f} "
        f"({summary['eval_s']:.1f} s)",
        flush=True,
    )
    return summary


def train(
    algo: str, demos: Dataset, seed: int, args: argparse.Namespace
) -> tuple[Policy, dict[str, Any]]:
    """Train ``algo`` on ``demos``; return its policy and what the training took."""
    meta = demos.metadata
    start = time.perf_counter()
    if algo == "bc":
        bc = BC(meta.observation_space, meta.action_space, BCConfig(), seed=seed)
        report = bc.fit(demos, progress=False)
        info = {"gradient_steps": report.gradient_steps, "epochs": report.epochs, "env_steps": 0}
        return bc.policy, {"train_s": time.perf_counter() - start, **info}
    if algo in ("maxent", "maxent-bc"):
        cfg = FeatureMaxEntConfig(
            iterations=args.maxent_iterations,
            rl_steps=args.maxent_steps,
            n_envs=args.gail_envs,
            vectorization="async",
            bc=BCConfig() if algo == "maxent-bc" else None,
        )
        found = feature_maxent(ENV, demos, cfg, seed=seed, progress=False)
        weights = dict(zip(FEATURE_NAMES, found.weights.round(3).tolist(), strict=True))
        print(f"{algo}: weights {weights}; feature gap per iteration {found.gaps.round(2)}")
        return found.policy, {
            "train_s": found.train_s,
            "env_steps": found.env_steps,
            "weights": weights,
            "expert_features": found.expert_features.tolist(),
            "learner_features": found.features[-1].tolist(),
            "gaps": found.gaps.tolist(),
        }
    config = GAILConfig(bc=BCConfig()) if algo == "gail-bc" else GAILConfig()
    venv = make_vec(ENV, args.gail_envs, vectorization_mode="async")
    try:
        result = gail(venv, demos, args.gail_steps, config, seed=seed, progress=False)
    finally:
        venv.close()
    return result.policy, {"train_s": result.train_s, "env_steps": result.env_steps}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, about a minute")
    parser.add_argument("--algos", default="bc,gail,maxent", help="of " + ", ".join(ALGOS))
    parser.add_argument("--demos", type=int, help="expert episodes to learn from")
    parser.add_argument("--episodes", type=int, help="held-out evaluation episodes per policy")
    parser.add_argument("--gail-steps", type=int, help="GAIL generator env steps")
    parser.add_argument("--gail-envs", type=int, default=8, help="merge-v0 copies GAIL steps")
    parser.add_argument("--maxent-iterations", type=int, help="feature MaxEnt reward updates")
    parser.add_argument("--maxent-steps", type=int, help="PPO env steps per MaxEnt iteration")
    parser.add_argument("--n-envs", type=int, default=5, help="copies demos and evaluation use")
    parser.add_argument("--seed", type=int, default=0, help="seeds BC and GAIL")
    parser.add_argument("--peer-python", type=Path, default=DEFAULT_PEER)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(1)
    warnings.filterwarnings("ignore", message=".*merge-v0 is out of date")  # v1: another road
    demos_n, episodes, gail_steps, iterations, maxent_steps = SIZES[
        "quick" if args.quick else "default"
    ]
    demos_n = args.demos or demos_n
    episodes = args.episodes or episodes
    args.gail_steps = gail_steps = args.gail_steps or gail_steps
    args.maxent_iterations = args.maxent_iterations or iterations
    args.maxent_steps = args.maxent_steps or maxent_steps
    out = args.out or RESULTS / ("highway_merge_quick.json" if args.quick else "highway_merge.json")
    algos = args.algos.split(",")
    unknown = set(algos) - set(ALGOS)
    if unknown:
        raise SystemExit(f"--algos: unknown {', '.join(sorted(unknown))}; of {', '.join(ALGOS)}")

    # the demonstrations record the driving features in their infos, for feature MaxEnt IRL
    wrap = functools.partial(FeatureReward, features=driving_features)
    venv = make_vec(ENV, args.n_envs, vectorization_mode="sync", wrappers=[wrap])
    space = venv.single_observation_space, venv.single_action_space
    expert = resolve_expert(EXPERT, *space)
    start = time.perf_counter()
    trajs = collect(expert, venv, n_episodes=demos_n, seed=0, deterministic=True, record_infos=True)
    demos = Dataset.from_trajectories(trajs, env=venv, env_id=ENV, expert=EXPERT)
    venv.close()
    collect_s = time.perf_counter() - start
    print(
        f"demonstrations: {len(demos)} episodes, {demos.n_steps} steps of {EXPERT} "
        f"({collect_s:.1f} s)",
        flush=True,
    )

    rows: list[dict[str, Any]] = []
    references: list[tuple[str, Policy]] = [
        ("random", RandomPolicy(*space, seed=0)),
        ("expert", expert),
        *((f"always {ACTIONS[a]}", _constant(a, space)) for a in (IDLE, SLOWER)),
    ]
    for name, policy in references:
        rows.append(
            {"policy": name, "train_s": 0.0, **measure(policy, name, episodes, args.n_envs)}
        )
    for algo in algos:
        policy, info = train(algo, demos, args.seed, args)
        print(f"{algo}: trained in {info['train_s']:.1f} s", flush=True)
        rows.append({"policy": algo, **info, **measure(policy, algo, episodes, args.n_envs)})

    peer = peer_status(args.peer_python)
    report(rows, len(demos), demos.n_steps, episodes, args)
    print(f"peer (imitation 1.0.1): {peer}")
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "machine": platform.processor() or platform.machine(),
        "torch": torch.__version__,
        "env": ENV,
        "expert": EXPERT,
        "demos": len(demos),
        "demo_steps": demos.n_steps,
        "collect_s": collect_s,
        "episodes": episodes,
        "eval_seed": EVAL_SEED,
        "gail_steps": gail_steps,
        "gail_envs": args.gail_envs,
        "maxent_iterations": args.maxent_iterations,
        "maxent_steps": args.maxent_steps,
        "seed": args.seed,
        "peer": peer,
    }
    out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    print(f"wrote {out}")


def report(
    rows: list[dict[str, Any]], n_demos: int, n_steps: int, episodes: int, args: argparse.Namespace
) -> None:
    table = Table(
        title=(
            f"{ENV}: {n_demos} expert episodes ({n_steps} steps) to learn from, {episodes} "
            f"held-out episodes per policy; GAIL {args.gail_steps} env steps; feature MaxEnt "
            f"{args.maxent_iterations} iterations of {args.maxent_steps} PPO steps"
        )
    )
    for col in (
        "policy",
        "collisions",
        "speed m/s",
        "merged",
        "return",
        "length",
        "env steps",
        "train s",
        "eval s",
    ):
        table.add_column(col, justify="left" if col == "policy" else "right")
    for r in rows:
        table.add_row(
            r["policy"],
            f"{r['collision_rate']:.2f}",
            f"{r['mean_speed']:.2f}",
            f"{r['merge_rate']:.2f}",
            f"{r['mean_return']:.2f}",
            f"{r['mean_length']:.1f}",
            str(r.get("env_steps", 0)),
            f"{r['train_s']:.1f}",
            f"{r['eval_s']:.1f}",
        )
    Console(width=160).print(table)


if __name__ == "__main__":
    main()
