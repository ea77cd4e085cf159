"""BC, DAgger and SMILe on the GAIL paper's classic-control protocol, against imitation 1.0.1.

Protocol (Ho & Ermon 2016, classic control): an RL expert per task; datasets of 1, 4, 7 and 10
of its trajectories; every learner scored by the expert-normalized return
``(R - R_random) / (R_expert - R_random)``. The experts are apprentice's own, trained here once
and cached under ``--experts``: PPO on CartPole-v1 (100k steps) and Acrobot-v1 (200k), DQN on
MountainCar-v0 (120k, rl-zoo's hyperparameters). For each seed, 10 expert episodes (most likely
actions) are recorded; the first k make the dataset. ``R_random`` and ``R_expert`` and every
learner's return are means over the same 50 episodes (episode i reset with seed 1000 + i),
deterministic actions.

apprentice runs its defaults: BC (``BCConfig()``), DAgger (``DAggerConfig()``: 4 rounds of 2000
labeled env steps, the learner driving) and SMILe (``SMILeConfig()``). The peer is the library a
user would pick instead, imitation 1.0.1 (BC and SimpleDAggerTrainer, its defaults), run in its
own virtual env (``benchmarks/peers/README.md``) on the same demonstrations and the same expert,
with the same batch size and, per cell, as many gradient steps as apprentice's BC took (per round
for DAgger: the mean of apprentice's rounds), 4 rounds of >= 2000 steps. Wall times are training
only, one torch thread each; nothing else should run meanwhile.

    python benchmarks/bc_dagger.py [--envs CartPole-v1] [--seeds 0,1,2] [--no-peer]
    python benchmarks/bc_dagger.py --envs MountainCar-v0 --algos bc,bc-raw --no-peer

(``bc-raw``: BC without observation standardisation, an ablation.)

Prints a table (normalized score and training seconds per cell, imitation's beside) and writes
benchmarks/results/bc_dagger.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from apprentice.data import Dataset, collect, export_npz
from apprentice.envs import make_vec
from apprentice.eval import References, evaluate, normalized_score
from apprentice.il import BC, BCConfig, DAggerConfig, SMILeConfig, dagger, smile
from apprentice.nn import Policy, RandomPolicy, load_policy
from apprentice.runs import ExpertArgs, train_expert

EXPERTS: dict[str, tuple[str, int, tuple[str, ...]]] = {
    "CartPole-v1": ("ppo", 100_000, ()),
    "Acrobot-v1": ("ppo", 200_000, ()),
    "MountainCar-v0": (
        "dqn",
        120_000,
        (
            "n_envs=1",
            "learning_rate=4e-3",
            "batch_size=128",
            "buffer_size=10000",
            "gamma=0.98",
            "target_update_interval=600",
            "train_freq=16",
            "gradient_steps=8",
            "exploration_fraction=0.2",
            "exploration_final_eps=0.07",
        ),
    ),
}
PAPER_BC_ONE_TRAJ = {"CartPole-v1": 0.29, "Acrobot-v1": 0.56, "MountainCar-v0": 0.62}
"""The GAIL paper's BC at one trajectory, as issue 4 quotes it."""
EVAL_SEED = 1000
DEFAULT_PEER = Path("/work/peer-venvs/imitation/bin/python")


def expert_for(env_id: str, root: Path) -> Policy:
    """The task's expert: trained into ``root/ENV`` once, loaded afterwards."""
    folder = root / env_id
    if not (folder / "policy" / "config.json").is_file():
        algo, steps, overrides = EXPERTS[env_id]
        print(f"training the {algo} expert for {env_id} ({steps} steps) into {folder}", flush=True)
        args = ExpertArgs(env=env_id, algo=algo, steps=steps, overrides=overrides, seed=0)
        train_expert(args, folder, overwrite=True, progress=False)
    return load_policy(folder / "policy")


def score(policy: Policy, env_id: str, episodes: int) -> float:
    """Mean return over ``episodes`` episodes, episode i reset with seed EVAL_SEED + i."""
    env = make_vec(env_id, episodes)
    try:
        return evaluate(policy, env, episodes, seed=EVAL_SEED, deterministic=True).mean_return
    finally:
        env.close()


def run_ours(
    env_id: str, demos: Dataset, expert: Policy, algos: list[str], seed: int, episodes: int
) -> list[dict[str, Any]]:
    meta = demos.metadata
    out = []
    for algo in algos:
        start = time.perf_counter()
        if algo in ("bc", "bc-raw"):  # bc-raw: without observation standardisation (ablation)
            cfg = BCConfig(normalize_obs=algo == "bc")
            bc = BC(meta.observation_space, meta.action_space, cfg, seed=seed)
            report = bc.fit(demos, progress=False)
            policy: Policy = bc.policy
            extra = {
                "env_steps": 0,
                "gradient_steps": report.gradient_steps,
                "epochs": report.epochs,
            }
        else:
            run = dagger if algo == "dagger" else smile
            config = DAggerConfig() if algo == "dagger" else SMILeConfig()
            result = run(env_id, demos, expert, config, seed=seed, progress=False)  # type: ignore[operator]
            policy = result.policy
            steps = [r["bc"]["gradient_steps"] for r in result.rounds[1:]]
            extra = {
                "env_steps": result.env_steps,
                "gradient_steps": sum(r["bc"]["gradient_steps"] for r in result.rounds),
                "gradient_steps_per_round": round(float(np.mean(steps))),
            }
        train_s = time.perf_counter() - start
        out.append(
            {
                "lib": "apprentice",
                "algo": algo,
                "env": env_id,
                "n_traj": len(demos),
                "seed": seed,
                "return": score(policy, env_id, episodes),
                "train_s": train_s,
                **extra,
            }
        )
        print(
            f"apprentice {algo:6s} {env_id} n_traj={len(demos)} seed={seed} "
            f"return={out[-1]['return']:.1f} train_s={train_s:.2f}",
            flush=True,
        )
    return out


def run_peer(
    python: Path,
    env_id: str,
    demos: Dataset,
    expert_dir: Path,
    ours: list[dict[str, Any]],
    trajs: list[int],
    seed: int,
    episodes: int,
) -> list[dict[str, Any]]:
    """imitation's BC and DAgger on the same data, with apprentice's budgets per cell."""

    def budget(algo: str, key: str) -> list[str]:
        cells = {r["n_traj"]: r[key] for r in ours if r["algo"] == algo}
        return [str(max(1, int(cells[k]))) for k in trajs]

    with tempfile.TemporaryDirectory(prefix="bc-dagger-peer-") as tmp:
        npz = export_npz(demos, Path(tmp) / "demos.npz")
        out = Path(tmp) / "peer.json"
        cmd = [
            str(python),
            str(Path(__file__).parent / "peers" / "imitation_bc_dagger.py"),
            "--env",
            env_id,
            "--demos",
            str(npz),
            "--expert",
            str(expert_dir),
            "--n-traj",
            *map(str, trajs),
            "--seeds",
            str(seed),
            "--algos",
            "bc,dagger",
            "--bc-batches",
            *budget("bc", "gradient_steps"),
            "--dagger-bc-batches",
            *budget("dagger", "gradient_steps_per_round"),
            "--batch-size",
            "64",
            "--dagger-rounds",
            "4",
            "--dagger-steps-per-round",
            "2000",
            "--eval-episodes",
            str(episodes),
            "--out",
            str(out),
        ]
        subprocess.run(cmd, check=True)
        return list(json.loads(out.read_text()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", default=",".join(EXPERTS))
    parser.add_argument("--trajs", default="1,4,7,10")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--algos", default="bc,dagger,smile", help="of bc, dagger, smile, bc-raw")
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--experts", type=Path, default=Path("benchmarks/results/experts"))
    parser.add_argument("--peer-python", type=Path, default=DEFAULT_PEER)
    parser.add_argument("--no-peer", action="store_true", help="apprentice only")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bc_dagger.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    envs = args.envs.split(",")
    trajs = [int(k) for k in args.trajs.split(",")]
    seeds = [int(s) for s in args.seeds.split(",")]
    algos = args.algos.split(",")
    peer = not args.no_peer
    if peer and not args.peer_python.is_file():
        raise SystemExit(
            f"{args.peer_python}: no imitation venv; see benchmarks/peers/README.md, "
            "or pass --no-peer"
        )
    records: list[dict[str, Any]] = []
    refs: dict[str, dict[str, float]] = {}
    for env_id in envs:
        expert = expert_for(env_id, args.experts)
        env = make_vec(env_id, 1)
        space = env.single_observation_space, env.single_action_space
        refs[env_id] = {
            "random": score(RandomPolicy(*space, seed=0), env_id, args.eval_episodes),
            "expert": score(expert, env_id, args.eval_episodes),
        }
        for seed in seeds:
            trajectories = collect(
                expert, env, n_episodes=max(trajs), seed=100 * seed, deterministic=True
            )
            full = Dataset.from_trajectories(trajectories, env=env, env_id=env_id, expert="rl")
            ours: list[dict[str, Any]] = []
            for k in trajs:
                ours += run_ours(env_id, full.take(k), expert, algos, seed, args.eval_episodes)
            records += ours
            if peer:
                records += run_peer(
                    args.peer_python,
                    env_id,
                    full,
                    args.experts / env_id / "policy",
                    ours,
                    trajs,
                    seed,
                    args.eval_episodes,
                )
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps({"refs": refs, "records": records}, indent=1) + "\n")
        env.close()
    for r in records:
        if r.get("return") is not None:
            ref = refs[r["env"]]
            r["normalized"] = normalized_score(
                r["return"], References(ref["random"], ref["expert"])
            )
    summary = report(records, refs, envs, trajs, algos, peer)
    args.out.write_text(
        json.dumps(
            {
                "machine": platform.processor() or platform.machine(),
                "torch": torch.__version__,
                "refs": refs,
                "summary": summary,
                "records": records,
            },
            indent=1,
        )
        + "\n"
    )
    print(f"wrote {args.out}")


def report(
    records: list[dict[str, Any]],
    refs: dict[str, dict[str, float]],
    envs: list[str],
    trajs: list[int],
    algos: list[str],
    peer: bool,
) -> list[dict[str, Any]]:
    """Print the table; return its rows (mean over seeds)."""

    def cell(lib: str, algo: str, env_id: str, k: int) -> tuple[float, float, float] | None:
        rows = [
            r
            for r in records
            if (r["lib"], r["algo"], r["env"], r["n_traj"]) == (lib, algo, env_id, k)
            and r.get("normalized") is not None
        ]
        if not rows:
            return None
        return (
            float(np.mean([r["normalized"] for r in rows])),
            float(np.min([r["normalized"] for r in rows])),
            float(np.mean([r["train_s"] for r in rows])),
        )

    table = Table(title="normalized score, mean (min) over seeds / training seconds")
    for col in ("env", "algo", *[f"{k} traj" for k in trajs]):
        table.add_column(col)
    summary = []
    for env_id in envs:
        for algo in algos:
            libs = ["apprentice"] + (["imitation"] if peer and algo in ("bc", "dagger") else [])
            for lib in libs:
                cells = [cell(lib, algo, env_id, k) for k in trajs]
                summary.append(
                    {
                        "env": env_id,
                        "lib": lib,
                        "algo": algo,
                        "cells": dict(zip(map(str, trajs), cells, strict=True)),
                    }
                )
                text = [
                    "—" if c is None else f"{c[0]:.2f} ({c[1]:.2f}) / {c[2]:.1f}s" for c in cells
                ]
                table.add_row(env_id, f"{algo} ({lib})", *text)
            if peer and algo in ("bc", "dagger"):
                ratio = []
                for k in trajs:
                    a, b = cell("apprentice", algo, env_id, k), cell("imitation", algo, env_id, k)
                    ratio.append("—" if a is None or b is None else f"time x{b[2] / a[2]:.1f}")
                table.add_row(env_id, f"{algo}: imitation / apprentice", *ratio)
        table.add_row(
            env_id, "paper BC, 1 traj", f"{PAPER_BC_ONE_TRAJ[env_id]:.2f}", *[""] * (len(trajs) - 1)
        )
    Console(width=200).print(table)
    for env_id, ref in refs.items():
        print(f"{env_id}: random {ref['random']:.1f}, expert {ref['expert']:.1f}")
    return summary


if __name__ == "__main__":
    main()
