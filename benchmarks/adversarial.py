"""GAIL and AIRL on the GAIL paper's classic-control protocol, against imitation 1.0.1.

Protocol (Ho & Ermon 2016, classic control; as ``benchmarks/bc_dagger.py``): the cached RL
experts of ``bc_dagger.py`` (PPO CartPole-v1 and Acrobot-v1, DQN MountainCar-v0); datasets of the
first 1, 4, 7 and 10 of 10 recorded expert episodes (most likely actions); scores
``(R - R_random) / (R_expert - R_random)`` with every return a mean over the same 50 episodes
(episode i reset with seed 1000 + i), deterministic actions.

apprentice runs its defaults (``GAILConfig()``, ``AIRLConfig()``: PPO generator, 2 discriminator
steps per rollout, absorbing state on) for ``--steps`` generator env steps. Every 16 rollouts
(16384 steps) the policy plays 10 seeded episodes, untimed, to find the env steps and training
seconds at which it first reaches ``--threshold`` (0.97) normalized; the final policy is scored
on the 50 episodes. The peer, imitation 1.0.1 (its GAIL/AIRL tutorial settings, see
``benchmarks/peers/imitation_adversarial.py``), runs on the same demonstrations for the cells in
``--peer-cells`` with the same checks. One torch thread each; nothing else should run meanwhile.

    python benchmarks/adversarial.py [--envs CartPole-v1] [--trajs 1,4] [--seeds 0] [--no-peer]
    python benchmarks/adversarial.py --envs CartPole-v1 --algos airl --trajs 1 --seeds 0,1,2,3 \
        --no-peer --retrain 200000 --out benchmarks/results/airl_retrain.json

``--retrain N`` also trains a fresh PPO (``gamma=0.995``, ``normalize_reward=True``) for N steps
on each AIRL run's exported reward and scores it on the env's own reward (``retrain``).

Prints a table and writes benchmarks/results/adversarial.json.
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
from apprentice.eval import evaluate
from apprentice.il import AIRLConfig, GAILConfig, airl, gail
from apprentice.nn import RandomPolicy
from apprentice.rl import PPO, PPOConfig
from apprentice.rl.learner import Learner
from bc_dagger import DEFAULT_PEER, EVAL_SEED, EXPERTS, expert_for, score

PAPER_GAIL = {"CartPole-v1": 1.0, "Acrobot-v1": 0.98, "MountainCar-v0": 0.97}
"""The GAIL paper's GAIL at one trajectory (after 1.5M env steps), as issue 5 quotes it."""
REFERENCE_PEER = {
    "gail": "imitation GAIL, this machine (issue 5): 0.988 after 164k env steps, 40.6 s",
    "airl": "imitation AIRL, this machine (issue 5): stalls at 0.5 after 197k env steps",
}
CHECK_EVERY = 16_384
CHECK_EPISODES = 10


def run_ours(
    algo: str,
    env_id: str,
    demos: Dataset,
    refs: tuple[float, float],
    steps: int,
    seed: int,
    threshold: float,
    episodes: int,
    retrain: int = 0,
) -> dict[str, Any]:
    rnd, exp = refs
    check_env = make_vec(env_id, CHECK_EPISODES)
    reached: dict[str, float] | None = None
    eval_s = 0.0
    start = time.perf_counter()
    last = 0

    def check(learner: Learner, _: dict[str, float]) -> None:
        nonlocal reached, eval_s, last
        if learner.env_steps - last < CHECK_EVERY:
            return
        last = learner.env_steps
        t = time.perf_counter()
        ret = evaluate(
            learner.policy, check_env, CHECK_EPISODES, seed=EVAL_SEED, deterministic=True
        ).mean_return
        eval_s += time.perf_counter() - t
        if reached is None and (ret - rnd) / (exp - rnd) >= threshold:
            reached = {
                "env_steps": learner.env_steps,
                "train_s": time.perf_counter() - start - eval_s,
            }

    run, config = (gail, GAILConfig()) if algo == "gail" else (airl, AIRLConfig())
    result = run(env_id, demos, steps, config, seed=seed, callback=check, progress=False)  # type: ignore[operator]
    train_s = time.perf_counter() - start - eval_s
    check_env.close()
    ret = score(result.policy, env_id, episodes)
    record = {
        "lib": "apprentice",
        "algo": algo,
        "env": env_id,
        "n_traj": len(demos),
        "seed": seed,
        "return": ret,
        "normalized": (ret - rnd) / (exp - rnd),
        "env_steps": result.env_steps,
        "train_s": train_s,
        "reached": reached,
    }
    if retrain and algo == "airl":
        fresh = PPO(PPOConfig(normalize_reward=True, gamma=0.995), seed=seed)
        policy = fresh.learn(env_id, retrain, reward_fn=result.reward, progress=False)
        record["retrain"] = {
            "env_steps": retrain,
            "normalized": (score(policy, env_id, episodes) - rnd) / (exp - rnd),
        }
        print(f"  retrained PPO on the AIRL reward: {record['retrain']}", flush=True)
    print(
        f"apprentice {algo} {env_id} n_traj={len(demos)} seed={seed} return={ret:.1f} "
        f"normalized={record['normalized']:.3f} reached={reached} train_s={train_s:.1f}",
        flush=True,
    )
    return record


def run_peer(
    python: Path,
    algo: str,
    env_id: str,
    demos: Dataset,
    refs: tuple[float, float],
    steps: int,
    seed: int,
    threshold: float,
    episodes: int,
) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="adversarial-peer-") as tmp:
        npz = export_npz(demos, Path(tmp) / "demos.npz")
        out = Path(tmp) / "peer.json"
        cmd = [
            str(python),
            str(Path(__file__).parent / "peers" / "imitation_adversarial.py"),
            *("--env", env_id, "--demos", str(npz), "--n-traj", str(len(demos))),
            *("--algo", algo, "--steps", str(steps), "--seed", str(seed)),
            *("--eval-every", str(CHECK_EVERY), "--check-episodes", str(CHECK_EPISODES)),
            *("--eval-episodes", str(episodes), "--threshold", str(threshold)),
            *("--random-return", str(refs[0]), "--expert-return", str(refs[1])),
            *("--out", str(out)),
        ]
        subprocess.run(cmd, check=True)
        record: dict[str, Any] = json.loads(out.read_text())
    record["normalized"] = (record["return"] - refs[0]) / (refs[1] - refs[0])
    print(
        f"imitation {algo} {env_id} n_traj={len(demos)} return={record['return']:.1f} "
        f"normalized={record['normalized']:.3f} reached={record['reached']}",
        flush=True,
    )
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", default=",".join(EXPERTS))
    parser.add_argument("--trajs", default="1,4,7,10")
    parser.add_argument("--algos", default="gail,airl")
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("--peer-steps", type=int, default=200_000)
    parser.add_argument("--threshold", type=float, default=0.97)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--peer-cells", default="CartPole-v1:1", help="ENV:K,... for imitation")
    parser.add_argument("--no-peer", action="store_true")
    parser.add_argument("--retrain", type=int, default=0, help="PPO steps on AIRL's reward")
    parser.add_argument("--peer-python", type=Path, default=DEFAULT_PEER)
    parser.add_argument(
        "--experts", type=Path, default=Path(__file__).parent / "results" / "experts"
    )
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "adversarial.json"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    envs, algos = args.envs.split(","), args.algos.split(",")
    trajs = [int(k) for k in args.trajs.split(",")]
    seeds = [int(s) for s in args.seeds.split(",")]
    peer_cells = (
        set() if args.no_peer else {tuple(c.split(":")) for c in args.peer_cells.split(",")}
    )
    records: list[dict[str, Any]] = []
    refs_by_env: dict[str, tuple[float, float]] = {}
    for env_id in envs:
        expert = expert_for(env_id, args.experts)
        env = make_vec(env_id, 1)
        space = (env.single_observation_space, env.single_action_space)
        refs = (
            score(RandomPolicy(*space, seed=0), env_id, args.episodes),
            score(expert, env_id, args.episodes),
        )
        refs_by_env[env_id] = refs
        for seed in seeds:
            trajectories = collect(
                expert, env, n_episodes=max(trajs), seed=seed, deterministic=True
            )
            for k in trajs:
                demos = Dataset.from_trajectories(trajectories[:k], env=env)
                for algo in algos:
                    records.append(
                        run_ours(
                            algo,
                            env_id,
                            demos,
                            refs,
                            args.steps,
                            seed,
                            args.threshold,
                            args.episodes,
                            args.retrain,
                        )
                    )
                    if (env_id, str(k)) in peer_cells and seed == seeds[0]:
                        records.append(
                            run_peer(
                                args.peer_python,
                                algo,
                                env_id,
                                demos,
                                refs,
                                args.peer_steps,
                                seed,
                                args.threshold,
                                args.episodes,
                            )
                        )
        env.close()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "machine": platform.processor() or platform.machine(),
        "torch": torch.__version__,
        "steps": args.steps,
        "peer_steps": args.peer_steps,
        "threshold": args.threshold,
        "references": refs_by_env,
    }
    args.out.write_text(json.dumps({"meta": meta, "records": records}, indent=2) + "\n")
    report(records, envs, trajs, algos)


def report(
    records: list[dict[str, Any]], envs: list[str], trajs: list[int], algos: list[str]
) -> None:
    table = Table(
        title="GAIL / AIRL: normalized score (final), env steps and train s to first reach the threshold"
    )
    for col in (
        "algo",
        "env",
        "k",
        "apprentice",
        "steps@thr",
        "s@thr",
        "total s",
        "imitation",
        "its steps@thr",
        "its s@thr",
    ):
        table.add_column(col)

    def mean(rows: list[dict[str, Any]], key: str) -> str:
        vals = [r[key] for r in rows]
        return f"{np.mean(vals):.3f}" if vals else "-"

    def at(rows: list[dict[str, Any]], key: str) -> str:
        hits = [r["reached"][key] for r in rows if r.get("reached")]
        if not rows:
            return "-"
        if len(hits) < len(rows):
            return (
                f"never ({len(rows) - len(hits)}/{len(rows)})"
                if not hits
                else f"{np.mean(hits):.1f}*"
            )
        return f"{np.mean(hits):.0f}" if key == "env_steps" else f"{np.mean(hits):.1f}"

    for algo in algos:
        for env_id in envs:
            for k in trajs:
                ours = [
                    r
                    for r in records
                    if r["lib"] == "apprentice"
                    and (r["algo"], r["env"], r["n_traj"]) == (algo, env_id, k)
                ]
                peer = [
                    r
                    for r in records
                    if r["lib"] == "imitation"
                    and (r["algo"], r["env"], r["n_traj"]) == (algo, env_id, k)
                ]
                table.add_row(
                    algo,
                    env_id,
                    str(k),
                    mean(ours, "normalized"),
                    at(ours, "env_steps"),
                    at(ours, "train_s"),
                    mean(ours, "train_s") if ours else "-",
                    mean(peer, "normalized"),
                    at(peer, "env_steps"),
                    at(peer, "train_s"),
                )
    Console(width=170).print(table)
    retrained = [r for r in records if "retrain" in r]
    for r in retrained:
        print(
            f"fresh PPO on the AIRL reward of {r['env']} k={r['n_traj']} seed={r['seed']}: "
            f"{r['retrain']['normalized']:.3f} after {r['retrain']['env_steps']} steps "
            f"(AIRL's own policy {r['normalized']:.3f})"
        )
    print("paper GAIL at 1 trajectory:", PAPER_GAIL)
    for line in REFERENCE_PEER.values():
        print(line)


if __name__ == "__main__":
    main()
