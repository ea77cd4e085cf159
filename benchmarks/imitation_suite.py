"""The imitation suite: BC, DAgger, GAIL, AIRL, DAC, SQIL and IQ-Learn on every task, against imitation 1.0.1.

Protocol (the GAIL paper's, Ho & Ermon 2016): each task's expert is apprentice's preset expert
(``apprentice expert train ENV`` with no options, trained once and cached under ``--experts``);
it records 11 episodes (most likely actions, episode i reset with seed i) on the task itself, and
a cell's dataset is the first 1, 4 or 11 of them. Fixed-horizon variants
(``apprentice/FixedHorizon<Task>``, the seals benchmark's kind: episodes always last the time
limit, see ``apprentice.envs.fixed_horizon``) use the same expert, recorded on the variant.
Scores are ``(R - R_random) / (R_expert - R_random)``, every return the mean over the same 50
episodes (episode i reset with seed 1000 + i), deterministic actions.

Learners run their defaults (no per-task ``--set``), through the same code as
``apprentice train ALGO``. GAIL and AIRL (PPO generators) get ``--steps`` env steps (300k on
classic control, 1M on MuJoCo); DAC, SQIL and IQ-Learn (off-policy: DQN for Discrete actions, SAC
for Box) get ``--offpolicy-steps`` (100k; 500k on MuJoCo). Every ``--check-every`` env steps
the policy plays 10 seeded episodes, untimed, to find the env steps and training seconds at
which it first reaches 0.9 normalized. BC and DAgger have no env-step budget of that kind (DAgger
counts the steps its rounds take).

The peer, imitation 1.0.1 (``benchmarks/peers/``, its own venv, see its README), runs the same
datasets on the cells it can (its GAIL, AIRL and SQIL through ``imitation_adversarial.py``, BC
and DAgger through ``imitation_bc_dagger.py``) in the same run, with the same checks: tasks of
Gymnasium 0.29 only (not the fixed-horizon variants, which need apprentice). imitation's own
published benchmark (its ``benchmarking/`` folder) ships its figures only as a release archive
of runs, not as a table, so no column quotes it.

One JSON record per cell in ``--out`` (``TASK--LIB--ALGO--kK--seedS.json``): a rerun skips the
cells already there. ``--report`` prints the table (Markdown for the README with ``--markdown``),
aggregates over tasks with rliable (interquartile mean with 95% stratified bootstrap intervals)
and draws performance profiles into ``--out``/profiles.png.

    python benchmarks/imitation_suite.py --quick                 # <= 20 min on 2 cores
    python benchmarks/imitation_suite.py --tasks CartPole-v1,FixedHorizonCartPole-v1 \\
        --learners gail,dac --demos 1,4 --seeds 0,1,2
    python benchmarks/imitation_suite.py --report --markdown

Needs the ``bench`` extra (rliable) for ``--report``; ``--no-peer`` skips imitation.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

import apprentice
import apprentice.runs
from apprentice import registry
from apprentice.data import Dataset, collect, export_npz
from apprentice.envs import make_vec
from apprentice.eval import evaluate
from apprentice.nn import Policy, RandomPolicy, load_policy
from apprentice.registry import Task
from apprentice.rl.learner import Learner
from apprentice.runs.expert import ExpertArgs, train_expert
from apprentice.runs.imitation import build_learner, fit, settings

EVAL_SEED = 1000
EVAL_EPISODES = 50
CHECK_EPISODES = 10
THRESHOLD = 0.9
DEMO_EPISODES = 11
DEFAULT_PEER = Path("/work/peer-venvs/imitation/bin/python")


@dataclass(frozen=True)
class SuiteTask:
    env_id: str
    """What the learners train and are scored in."""
    expert_env: str
    """The task whose preset expert demonstrates it."""
    mujoco: bool = False


def _fixed(name: str) -> SuiteTask:
    return SuiteTask(f"apprentice/FixedHorizon{name}", name)


TASKS: dict[str, SuiteTask] = {
    "CartPole-v1": SuiteTask("CartPole-v1", "CartPole-v1"),
    "Acrobot-v1": SuiteTask("Acrobot-v1", "Acrobot-v1"),
    "MountainCar-v0": SuiteTask("MountainCar-v0", "MountainCar-v0"),
    "FixedHorizonCartPole-v1": _fixed("CartPole-v1"),
    "FixedHorizonAcrobot-v1": _fixed("Acrobot-v1"),
    "FixedHorizonMountainCar-v0": _fixed("MountainCar-v0"),
    "Pendulum-v1": SuiteTask("Pendulum-v1", "Pendulum-v1"),
    "LunarLander-v3": SuiteTask("LunarLander-v3", "LunarLander-v3"),
    **{
        name: SuiteTask(name, name, mujoco=True)
        for name in ("Hopper-v5", "HalfCheetah-v5", "Walker2d-v5", "Ant-v5")
    },
}
LEARNERS = ("bc", "dagger", "gail", "airl", "dac", "sqil", "iq-learn")
OFF_POLICY = ("dac", "sqil", "iq-learn")
PEER_ALGOS = ("bc", "dagger", "gail", "airl", "sqil")
QUICK = {
    "tasks": ("CartPole-v1", "FixedHorizonCartPole-v1"),
    "demos": (1, 4),
    "seeds": (0,),
    "peer": (("CartPole-v1", "gail", 1), ("CartPole-v1", "sqil", 1), ("CartPole-v1", "bc", 1)),
}
"""The ``--quick`` subset: both CartPoles, 1 and 4 demonstrations, one seed, three peer cells."""


# -- experts, demonstrations, references --------------------------------------------------------
def expert_for(task: SuiteTask, root: Path) -> Policy:
    """The preset expert of the task's base env, trained once into ``root/ENV``."""
    folder = root / task.expert_env
    if not (folder / "policy" / "config.json").is_file():
        print(f"training the preset expert for {task.expert_env} into {folder}", flush=True)
        train_expert(
            ExpertArgs(env=task.expert_env, seed=0), folder, overwrite=True, progress=False
        )
    return load_policy(folder / "policy")


def score(policy: Any, env_id: str, episodes: int = EVAL_EPISODES) -> float:
    """Mean return over ``episodes`` episodes, episode i reset with seed EVAL_SEED + i."""
    env = make_vec(env_id, min(episodes, 25))
    try:
        return evaluate(policy, env, episodes, seed=EVAL_SEED, deterministic=True).mean_return
    finally:
        env.close()


def demonstrations(task: SuiteTask, expert: Policy) -> Dataset:
    """The expert's 11 episodes on the task, episode i reset with seed i."""
    env = make_vec(task.env_id, 1)
    try:
        trajs = collect(expert, env, n_episodes=DEMO_EPISODES, seed=0, deterministic=True)
        return Dataset.from_trajectories(trajs, env=env, expert="preset expert")
    finally:
        env.close()


def references(task: SuiteTask, expert: Policy, out: Path) -> tuple[float, float]:
    """``(R_random, R_expert)`` on the task, cached in ``out/refs.json``."""
    path = out / "refs.json"
    refs = json.loads(path.read_text()) if path.is_file() else {}
    if task.env_id not in refs:
        env = make_vec(task.env_id, 1)
        rnd = RandomPolicy(env.single_observation_space, env.single_action_space)
        env.close()
        rnd.seed(0)
        refs[task.env_id] = [score(rnd, task.env_id), score(expert, task.env_id)]
        out.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(refs, indent=1) + "\n")
    r_rnd, r_exp = refs[task.env_id]
    return float(r_rnd), float(r_exp)


# -- one cell ----------------------------------------------------------------------------------
class Checks:
    """Plays 10 episodes every ``every`` env steps (untimed) to find when 0.9 is first reached."""

    def __init__(self, env_id: str, refs: tuple[float, float], every: int) -> None:
        self.env_id, self.refs, self.every = env_id, refs, every
        self.reached: dict[str, float] | None = None
        self.eval_s, self.last = 0.0, 0
        self.start = time.perf_counter()
        self.curve: list[tuple[int, float]] = []

    def __call__(self, learner: Learner, _: dict[str, float]) -> None:
        if learner.env_steps - self.last < self.every:
            return
        t = time.perf_counter()
        self.last = learner.env_steps
        rnd, exp = self.refs
        norm = (score(learner.policy, self.env_id, CHECK_EPISODES) - rnd) / (exp - rnd)
        self.curve.append((learner.env_steps, norm))
        if self.reached is None and norm >= THRESHOLD:
            clock = t - self.start - self.eval_s
            self.reached = {"env_steps": learner.env_steps, "train_s": clock}
        self.eval_s += time.perf_counter() - t

    def train_s(self) -> float:
        return time.perf_counter() - self.start - self.eval_s


def run_ours(
    algo: str,
    task: SuiteTask,
    demos: Dataset,
    expert: Policy,
    refs: tuple[float, float],
    steps: int,
    seed: int,
    check_every: int,
) -> dict[str, Any]:
    """Train ``algo`` with its defaults as ``apprentice train`` does; score it."""
    algorithm = registry.get(algo, "imitation")
    config = settings(algorithm, ())
    meta = demos.metadata
    learner = build_learner(
        algorithm,
        config,
        (),
        seed=seed,
        observation_space=meta.observation_space,
        action_space=meta.action_space,
    )
    checks = Checks(task.env_id, refs, check_every)
    if learner is None:  # bc, dagger: the run contract, no env-step curve
        trained, train_s = fit(
            algorithm,
            config,
            Task(env_id=task.env_id, demos=demos, seed=seed, expert=expert, progress=False),
        )
        policy, env_steps = trained.policy, trained.env_steps
    else:
        run = _algorithm_class(algo)(demos, config, learner=learner, seed=seed)
        env = make_vec(task.env_id, int(getattr(learner.config, "n_envs", 1)))
        try:
            policy = run.learn(env, steps, callback=checks, progress=False)
        finally:
            env.close()
        train_s, env_steps = checks.train_s(), learner.env_steps
    ret = score(policy, task.env_id)
    rnd, exp = refs
    return {
        "return": ret,
        "normalized": (ret - rnd) / (exp - rnd),
        "env_steps": env_steps,
        "train_s": train_s,
        "reached": checks.reached,
        "curve": checks.curve,
    }


def _algorithm_class(algo: str) -> Any:
    from apprentice.il import AIRL, DAC, GAIL, SQIL, IQLearn

    return {"gail": GAIL, "airl": AIRL, "dac": DAC, "sqil": SQIL, "iq-learn": IQLearn}[algo]


def run_peer(
    python: Path,
    algo: str,
    task: SuiteTask,
    demos: Dataset,
    expert_dir: Path,
    refs: tuple[float, float],
    steps: int,
    seed: int,
    check_every: int,
) -> dict[str, Any]:
    """imitation 1.0.1 on the same demonstrations, in its own venv."""
    peers = Path(__file__).parent / "peers"
    with tempfile.TemporaryDirectory(prefix="suite-peer-") as tmp:
        npz = export_npz(demos, Path(tmp) / "demos.npz")
        out = Path(tmp) / "peer.json"
        if algo in ("bc", "dagger"):
            cmd = [
                str(python),
                str(peers / "imitation_bc_dagger.py"),
                *("--env", task.env_id, "--demos", str(npz), "--expert", str(expert_dir)),
                *("--n-traj", str(len(demos)), "--seeds", str(seed), "--algos", algo),
                *("--eval-episodes", str(EVAL_EPISODES), "--out", str(out)),
            ]
        else:
            cmd = [
                str(python),
                str(peers / "imitation_adversarial.py"),
                *("--env", task.env_id, "--demos", str(npz), "--n-traj", str(len(demos))),
                *("--algo", algo, "--steps", str(steps), "--seed", str(seed)),
                *("--eval-every", str(check_every), "--check-episodes", str(CHECK_EPISODES)),
                *("--eval-episodes", str(EVAL_EPISODES), "--threshold", str(THRESHOLD)),
                *("--random-return", str(refs[0]), "--expert-return", str(refs[1])),
                *("--out", str(out)),
            ]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        loaded = json.loads(out.read_text())
    record: dict[str, Any] = loaded[-1] if isinstance(loaded, list) else loaded
    record["normalized"] = (record["return"] - refs[0]) / (refs[1] - refs[0])
    record.setdefault("reached", None)
    return record


# -- the grid ----------------------------------------------------------------------------------
def cell_path(out: Path, task: str, lib: str, algo: str, k: int, seed: int) -> Path:
    return out / f"{task}--{lib}--{algo}--k{k}--seed{seed}.json"


def budget(algo: str, task: SuiteTask, args: argparse.Namespace) -> int:
    """Env steps of a cell: ``--steps`` (GAIL, AIRL) or ``--offpolicy-steps``; MuJoCo 1M / 500k."""
    if algo in OFF_POLICY:
        return args.offpolicy_steps * 5 if task.mujoco else args.offpolicy_steps
    return args.steps * 10 // 3 if task.mujoco else args.steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    # --envs, --algos and --trajs: the names benchmarks/adversarial.py (superseded) gave them
    parser.add_argument("--tasks", "--envs", default=",".join(TASKS))
    parser.add_argument("--learners", "--algos", default=",".join(LEARNERS))
    parser.add_argument("--demos", "--trajs", default="1,4,11", help="numbers of expert episodes")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--steps", type=int, default=300_000, help="GAIL/AIRL, classic control")
    parser.add_argument("--offpolicy-steps", type=int, default=100_000)
    parser.add_argument("--check-every", type=int, default=16_384)
    parser.add_argument("--quick", action="store_true", help="the <= 20 min subset")
    parser.add_argument("--no-peer", action="store_true")
    parser.add_argument("--peer-cells", default="", help="TASK:ALGO:K,... (default: every one)")
    parser.add_argument("--peer-python", type=Path, default=DEFAULT_PEER)
    parser.add_argument("--experts", type=Path, default=Path("benchmarks/results/suite_experts"))
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/imitation_suite"))
    parser.add_argument("--report", action="store_true", help="print the table from the records")
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args()
    if args.report:
        report(args.out, args.markdown)
        return
    torch.set_num_threads(1)
    tasks = list(QUICK["tasks"]) if args.quick else args.tasks.split(",")
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        parser.error(f"--tasks: unknown {unknown}; choose from {', '.join(TASKS)}")
    learners = args.learners.split(",")
    if bad := [a for a in learners if a not in LEARNERS]:
        parser.error(f"--learners: unknown {bad}; choose from {', '.join(LEARNERS)}")
    ks = list(QUICK["demos"]) if args.quick else [int(k) for k in args.demos.split(",")]
    seeds = list(QUICK["seeds"]) if args.quick else [int(s) for s in args.seeds.split(",")]
    if args.quick:
        peer_cells = set(QUICK["peer"])
    elif args.peer_cells:
        peer_cells = {
            (t, a, int(k)) for t, a, k in (c.split(":") for c in args.peer_cells.split(","))
        }
    else:
        peer_cells = {(t, a, k) for t in tasks for a in PEER_ALGOS for k in ks}
    peer = not args.no_peer and args.peer_python.is_file()
    if not args.no_peer and not peer:
        print(f"no imitation venv at {args.peer_python}: peer cells skipped", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    for name in tasks:
        task = TASKS[name]
        expert = expert_for(task, args.experts)
        refs = references(task, expert, args.out)
        all_demos = demonstrations(task, expert)
        print(f"{name}: expert {refs[1]:.1f}, random {refs[0]:.1f}", flush=True)
        for k in ks:
            demos = all_demos.take(k)
            for algo in learners:
                for seed in seeds:
                    path = cell_path(args.out, name, "ours", algo, k, seed)
                    if not path.is_file():
                        rec = run_ours(
                            algo,
                            task,
                            demos,
                            expert,
                            refs,
                            budget(algo, task, args),
                            seed,
                            args.check_every,
                        )
                        _write(path, name, "apprentice", algo, k, seed, rec)
                    wanted = (name, algo, k) in peer_cells and task.env_id == name
                    path = cell_path(args.out, name, "imitation", algo, k, seed)
                    if peer and wanted and algo in PEER_ALGOS and not path.is_file():
                        rec = run_peer(
                            args.peer_python,
                            algo,
                            task,
                            demos,
                            args.experts / name / "policy",
                            refs,
                            budget(algo, task, args),
                            seed,
                            args.check_every,
                        )
                        _write(path, name, "imitation", algo, k, seed, rec)
    report(args.out, args.markdown)


def _write(
    path: Path, task: str, lib: str, algo: str, k: int, seed: int, rec: dict[str, Any]
) -> None:
    record = {
        "task": task,
        "lib": lib,
        "algo": algo,
        "demos": k,
        "seed": seed,
        **rec,
        "apprentice": apprentice.__version__,
        "torch": torch.__version__,
        "machine": f"{platform.node()} ({platform.processor() or platform.machine()})",
    }
    tmp = path.with_suffix(".partial")
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    tmp.replace(path)
    reached = rec.get("reached")
    at = (
        "" if not reached else f", 0.9 at {reached['env_steps']} steps / {reached['train_s']:.1f} s"
    )
    print(
        f"{task} {lib} {algo} k={k} seed={seed}: normalized {rec['normalized']:.3f} in "
        f"{rec['train_s']:.1f} s{at}",
        flush=True,
    )


# -- the report --------------------------------------------------------------------------------
def load_records(out: Path) -> list[dict[str, Any]]:
    return [json.loads(p.read_text()) for p in sorted(out.glob("*--*--*--k*--seed*.json"))]


def aggregates(records: list[dict[str, Any]]) -> dict[tuple[str, str], dict[str, float]]:
    """IQM of normalized scores over tasks and seeds, with 95% stratified bootstrap intervals.

    One entry per (library, learner), over the tasks it ran (``tasks`` says how many); the
    score matrix is runs x tasks (seeds and demonstration counts as runs), as rliable expects,
    with as many runs per task as its task with the fewest.
    """
    from rliable import library as rly
    from rliable import metrics

    out: dict[tuple[str, str], dict[str, float]] = {}
    matrices: dict[str, np.ndarray] = {}
    for lib, algo in sorted({(r["lib"], r["algo"]) for r in records}):
        tasks = sorted({r["task"] for r in records if (r["lib"], r["algo"]) == (lib, algo)})
        cols = []
        for t in tasks:
            runs = [
                r["normalized"]
                for r in records
                if (r["lib"], r["algo"], r["task"]) == (lib, algo, t)
            ]
            cols.append(runs)
        n = min(len(c) for c in cols)
        if n == 0:
            continue
        matrices[f"{lib}:{algo}"] = np.array([c[:n] for c in cols], dtype=float).T
    if not matrices:
        return out
    point, interval = rly.get_interval_estimates(
        matrices, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=2000
    )
    for key, value in point.items():
        lib, algo = key.split(":")
        out[(lib, algo)] = {
            "iqm": float(value[0]),
            "low": float(interval[key][0][0]),
            "high": float(interval[key][1][0]),
            "runs": int(matrices[key].shape[0]),
            "tasks": int(matrices[key].shape[1]),
        }
    return out


def profiles(records: list[dict[str, Any]], path: Path) -> None:
    """Performance profiles (fraction of runs above each normalized score), as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import library as rly

    ours = {(r["lib"], r["algo"]) for r in records if r["lib"] == "apprentice"}
    task_sets = [{r["task"] for r in records if (r["lib"], r["algo"]) == key} for key in ours]
    tasks = sorted(set.intersection(*task_sets)) if task_sets else []
    if not tasks:
        return
    records = [r for r in records if r["task"] in tasks]
    scores: dict[str, np.ndarray] = {}
    for lib, algo in sorted({(r["lib"], r["algo"]) for r in records}):
        cols = [
            [r["normalized"] for r in records if (r["lib"], r["algo"], r["task"]) == (lib, algo, t)]
            for t in tasks
        ]
        n = min(len(c) for c in cols)
        if n:
            scores[f"{algo} ({lib})"] = np.array([c[:n] for c in cols], dtype=float).T
    if not scores:
        return
    taus = np.linspace(-0.25, 1.25, 61)
    dist, cis = rly.create_performance_profile(scores, taus, reps=500)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, curve in dist.items():
        ax.plot(taus, curve, label=name, linestyle="--" if "imitation" in name else "-")
        ax.fill_between(taus, cis[name][0], cis[name][1], alpha=0.15)
    ax.set_xlabel("expert-normalized score τ")
    ax.set_ylabel("fraction of runs with score > τ")
    ax.set_title(f"Performance profiles over {len(tasks)} tasks (95% bootstrap bands)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def report(out: Path, markdown: bool) -> None:
    records = load_records(out)
    if not records:
        print(f"no records in {out}")
        return
    rows: dict[tuple[str, str, int], dict[str, list[dict[str, Any]]]] = {}
    for r in records:
        rows.setdefault((r["task"], r["algo"], r["demos"]), {}).setdefault(r["lib"], []).append(r)

    def cell(recs: list[dict[str, Any]] | None) -> tuple[str, str]:
        if not recs:
            return "", ""
        norm = np.mean([r["normalized"] for r in recs])
        if recs[0]["algo"] in ("bc", "dagger"):
            return f"{norm:.2f} ({len(recs)})", "n/a"
        reached = [r["reached"] for r in recs if r.get("reached")]
        at = (
            f"{np.mean([x['env_steps'] for x in reached]) / 1000:.0f}k / "
            f"{np.mean([x['train_s'] for x in reached]):.1f} s [{len(reached)}/{len(recs)}]"
            if reached
            else f"never [0/{len(recs)}]"
        )
        return f"{norm:.2f} ({len(recs)})", at

    header = [
        "task",
        "learner",
        "demos",
        "apprentice (seeds)",
        "to 0.9: steps / s",
        "imitation 1.0.1",
        "to 0.9",
    ]
    lines = []
    for (task, algo, k), libs in sorted(
        rows.items(), key=lambda x: (x[0][0], LEARNERS.index(x[0][1]), x[0][2])
    ):
        ours, theirs = cell(libs.get("apprentice")), cell(libs.get("imitation"))
        lines.append([task, algo, str(k), *ours, *theirs])
    agg = aggregates(records)
    if markdown:
        print("| " + " | ".join(header) + " |")
        print("| " + " | ".join("---" for _ in header) + " |")
        for line in lines:
            print("| " + " | ".join(line) + " |")
        print()
        print("| learner | library | IQM of normalized score [95% CI] | tasks | runs per task |")
        print("| --- | --- | --- | --- | --- |")
        for (lib, algo), a in sorted(agg.items(), key=lambda x: -x[1]["iqm"]):
            print(
                f"| {algo} | {lib} | {a['iqm']:.2f} [{a['low']:.2f}, {a['high']:.2f}] | "
                f"{a['tasks']} | {a['runs']} |"
            )
    else:
        from rich.console import Console
        from rich.table import Table

        table = Table(title=f"imitation suite ({len(records)} cells)")
        for h in header:
            table.add_column(h)
        for line in lines:
            table.add_row(*line)
        console = Console()
        console.print(table)
        for (lib, algo), a in sorted(agg.items(), key=lambda x: -x[1]["iqm"]):
            console.print(
                f"{algo:9s} {lib:11s} IQM {a['iqm']:.2f} [{a['low']:.2f}, {a['high']:.2f}] "
                f"over {a['tasks']} tasks x {a['runs']} runs"
            )
    profiles(records, out / "profiles.png")
    summary = {
        "cells": len(records),
        "aggregates": {f"{lib}:{algo}": a for (lib, algo), a in agg.items()},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"profiles in {out / 'profiles.png'}; summary in {out / 'summary.json'}")


if __name__ == "__main__":
    main()
