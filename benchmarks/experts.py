"""Experts on every preset task: apprentice against stable-baselines3 with rl-zoo's settings.

For each task with a preset (``apprentice expert presets``), apprentice trains exactly what
``apprentice expert train ENV`` trains (the task's default learner, its preset and budget, the
vectorization it picks), and stable-baselines3 (sb3-contrib for TRPO) trains the same
algorithm with rl-zoo's own hyperparameters for that task (rl_zoo3 2.9.2,
``hyperparams/<algo>.yml``; ``ZOO`` below is that file's entry, translated to
stable-baselines3's arguments), for the same env steps, in the same run, on the same machine,
each library with its own thread defaults. Every tenth of the budget the clock stops and the
policy plays ``EVAL_EPISODES`` deterministic episodes; "time to reference" is the training
time (evaluations taken out) until that mean reaches the task's reference score. The final
score is the mean over 20 deterministic episodes after training.

Reference scores are rl-zoo's published ones: ``benchmark.md`` in DLR-RM/rl-baselines3-zoo
(commit 0088472b8cb6, one run per row, on the env ids of its time: LunarLander-v2, MuJoCo -v3).
The pursuit game's is 62% of 1,000 new games won (90% of the exact optimum, 68.8%), scored as
the ``pursuit`` suite scores it (``apprentice bench run pursuit --out DIR``); the sensor car's is its scripted expert's return (1,000
steps without a crash). Neither has an rl-zoo entry, so they run apprentice alone.

Env steps/s is training steps over training time. The simulator's limit is the cores times one
env's raw steps/s under random actions (measured in the same cell): a run at 100% would keep
every core stepping the simulator and nothing else.

Each (task, library, seed) cell writes one JSON record under ``--out`` as it finishes, so an
interrupted run continues where it stopped (delete a record to rerun its cell).

    pip install -e ".[bench]" && python benchmarks/experts.py --quick     # about 13 minutes
    python benchmarks/experts.py --seeds 0,1,2                          # every task: many hours
    python benchmarks/experts.py --envs LunarLander-v3 --libs ours       # one task, one library

Prints the table (with ratios) and writes ``--out``/summary.json.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from apprentice.envs import make_vec
from apprentice.envs.vector import (
    cores,
    fastest_vectorization,
    limit_fraction,
    make_vector,
    raw_steps_per_second,
)
from apprentice.eval import evaluate
from apprentice.rl.presets import presets_for, tasks
from apprentice.runs.expert import new_learner

PURSUIT = "apprentice/PursuitEvasion-v0"
QUICK = ("CartPole-v1", "Pendulum-v1", "MountainCar-v0")
EVAL_EPISODES = 10
FINAL_EPISODES = 20
REFERENCE = {
    # rl-zoo benchmark.md (commit 0088472b8cb6): mean_reward of the row for the task's default
    # learner; LunarLander-v3 and MuJoCo -v5 are compared with its -v2 and -v3 rows
    "CartPole-v1": 500.0,
    "Acrobot-v1": -73.506,
    "MountainCar-v0": -100.849,
    "MountainCarContinuous-v0": 93.483,
    "Pendulum-v1": -156.995,
    "LunarLander-v3": 242.119,
    "Hopper-v5": 3606.390,
    "HalfCheetah-v5": 9655.666,
    "Walker2d-v5": 4717.823,
    "Ant-v5": 5813.274,
    PURSUIT: 0.62,
    "apprentice/SensorCar-v0": 309.5,
}
"""The score each task's run should reach (see the module docstring)."""
MUJOCO_SHARE = 0.9
"""MuJoCo rows: the target is this share of the reference within the 300k-step preset budget."""


def _lin(value: float) -> Any:
    return lambda progress_remaining: progress_remaining * value


ZOO: dict[str, tuple[str, dict[str, Any]]] = {
    # (algorithm, stable-baselines3 arguments) from rl_zoo3 2.9.2 hyperparams/<algo>.yml; "n_envs"
    # and "normalize" are rl-zoo's own keys (VecNormalize with its defaults)
    "CartPole-v1": (
        "ppo",
        {
            "n_envs": 8,
            "n_steps": 32,
            "batch_size": 256,
            "gae_lambda": 0.8,
            "gamma": 0.98,
            "n_epochs": 20,
            "ent_coef": 0.0,
            "learning_rate": _lin(1e-3),
            "clip_range": _lin(0.2),
        },
    ),
    "Acrobot-v1": (
        "ppo",
        {
            "normalize": True,
            "n_envs": 16,
            "n_steps": 256,
            "gae_lambda": 0.94,
            "gamma": 0.99,
            "n_epochs": 4,
            "ent_coef": 0.0,
        },
    ),
    "MountainCar-v0": (
        "dqn",
        {
            "learning_rate": 4e-3,
            "batch_size": 128,
            "buffer_size": 10000,
            "learning_starts": 1000,
            "gamma": 0.98,
            "target_update_interval": 600,
            "train_freq": 16,
            "gradient_steps": 8,
            "exploration_fraction": 0.2,
            "exploration_final_eps": 0.07,
            "policy_kwargs": {"net_arch": [256, 256]},
        },
    ),
    "MountainCarContinuous-v0": (
        "td3",
        {
            "noise": ("ornstein-uhlenbeck", 0.5),
            "gradient_steps": 1,
            "train_freq": 1,
            "learning_rate": 1e-3,
            "batch_size": 256,
            "policy_kwargs": {"net_arch": [400, 300]},
        },
    ),
    "Pendulum-v1": ("sac", {"learning_rate": 1e-3}),
    "LunarLander-v3": (
        "ppo",
        {
            "n_envs": 16,
            "n_steps": 1024,
            "batch_size": 64,
            "gae_lambda": 0.98,
            "gamma": 0.999,
            "n_epochs": 4,
            "ent_coef": 0.01,
        },
    ),
    **{
        env_id: (
            "td3",
            {
                "learning_starts": 10000,
                "noise": ("normal", 0.1),
                "train_freq": 1,
                "gradient_steps": 1,
                "learning_rate": 1e-3,
                "batch_size": 256,
                "policy_kwargs": {"net_arch": [400, 300]},
            },
        )
        for env_id in ("Hopper-v5", "HalfCheetah-v5", "Walker2d-v5", "Ant-v5")
    },
}


class Clock:
    """Training time with evaluations taken out; the first time the score reaches a target."""

    def __init__(self, every: int, score: Any, target: float | None) -> None:
        self.every, self.score, self.target = every, score, target
        self.next = every
        self.start = time.perf_counter()
        self.paused = 0.0
        self.time_to_target: float | None = None
        self.steps_to_target: int | None = None
        self.curve: list[tuple[int, float, float]] = []

    def elapsed(self) -> float:
        return time.perf_counter() - self.start - self.paused

    def tick(self, steps: int) -> None:
        if steps < self.next:
            return
        self.next = steps + self.every
        now, t0 = self.elapsed(), time.perf_counter()
        value = self.score(EVAL_EPISODES)
        self.paused += time.perf_counter() - t0
        self.curve.append((steps, now, value))
        if self.target is not None and value >= self.target and self.time_to_target is None:
            self.time_to_target, self.steps_to_target = now, steps


def score_policy(env_id: str, act: Any, episodes: int, seed: int) -> float:
    """Mean return over ``episodes`` deterministic episodes (pursuit: share of 1,000 games won)."""
    if env_id == PURSUIT:  # the pursuit suites' figure: game i reset with seed 1,000,000 + i
        from apprentice.envs.pursuit import PursuitConfig
        from apprentice.envs.pursuit.envs import play_games

        return float(play_games(PursuitConfig(), act, "chase", 1000).mean())

    class Actor:
        def __init__(self) -> None:
            probe = make_vec(env_id, 1)
            self.observation_space = probe.single_observation_space
            self.action_space = probe.single_action_space
            probe.close()

        def act(self, obs: np.ndarray, *, deterministic: bool = True) -> np.ndarray:
            return np.asarray(act(obs))

    env = make_vec(env_id, min(episodes, 10))
    try:
        policy: Any = Actor()
        return evaluate(
            policy, env, episodes, seed=seed, deterministic=True, progress=False
        ).mean_return
    finally:
        env.close()


def run_ours(env_id: str, seed: int, steps: int | None) -> dict[str, Any]:
    learner, preset = new_learner(env_id, None, "auto", (), seed)
    budget = steps or preset.steps
    n_envs = int(getattr(learner.config, "n_envs", 1))
    vector = fastest_vectorization(env_id, n_envs)
    env = make_vector(env_id, n_envs, vector.mode)
    target = REFERENCE.get(env_id)
    if target is not None and env_id.endswith("-v5"):
        target *= MUJOCO_SHARE

    def act(obs: np.ndarray) -> np.ndarray:
        return learner.policy.act(obs, deterministic=True)

    try:
        learner.setup(env)  # networks and optimizers outside the clock, as for the peer
        clock = Clock(
            max(1, budget // 10), lambda n: score_policy(env_id, act, n, seed + 1000), target
        )
        learner.learn(
            env, budget, callback=lambda lrn, m: clock.tick(lrn.env_steps), progress=False
        )
        train_s = clock.elapsed()
    finally:
        env.close()
    return {
        "algo": learner.algo,
        "preset": preset.name,
        "vectorization": vector.mode,
        "threads": learner.threads(),
        "steps": learner.env_steps,
        "train_s": train_s,
        "steps_per_s": learner.env_steps / train_s,
        "time_to_target_s": clock.time_to_target,
        "steps_to_target": clock.steps_to_target,
        "target": target,
        "final": score_policy(env_id, act, FINAL_EPISODES, seed + 2000),
        "curve": clock.curve,
    }


def sb3_model(env_id: str, seed: int) -> tuple[Any, Any]:
    """stable-baselines3's learner with rl-zoo's settings for ``env_id``, and its training env."""
    from stable_baselines3 import DQN, PPO, SAC, TD3
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
    from stable_baselines3.common.vec_env import VecNormalize

    algo, zoo = ZOO[env_id]
    kwargs = dict(zoo)
    n_envs = kwargs.pop("n_envs", 1)
    normalize = kwargs.pop("normalize", False)
    env = make_vec_env(env_id, n_envs=n_envs, seed=seed)
    if normalize:
        env = VecNormalize(env, gamma=kwargs.get("gamma", 0.99))
    if "noise" in kwargs:
        kind, std = kwargs.pop("noise")
        dim = env.action_space.shape[0]
        cls = NormalActionNoise if kind == "normal" else OrnsteinUhlenbeckActionNoise
        kwargs["action_noise"] = cls(np.zeros(dim), std * np.ones(dim))
    model_class = {"ppo": PPO, "dqn": DQN, "sac": SAC, "td3": TD3}[algo]
    return model_class("MlpPolicy", env, seed=seed, device="cpu", **kwargs), env


def run_sb3(env_id: str, seed: int, steps: int | None) -> dict[str, Any]:
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    algo = ZOO[env_id][0]
    budget = steps or presets_for(env_id)[algo].steps
    model, env = sb3_model(env_id, seed)
    target = REFERENCE.get(env_id)
    if target is not None and env_id.endswith("-v5"):
        target *= MUJOCO_SHARE

    def act(obs: np.ndarray) -> np.ndarray:
        if isinstance(env, VecNormalize):
            obs = env.normalize_obs(obs)
        return model.predict(obs, deterministic=True)[0]

    clock = Clock(max(1, budget // 10), lambda n: score_policy(env_id, act, n, seed + 1000), target)

    class Hook(BaseCallback):
        def _on_step(self) -> bool:
            if algo in ("dqn", "sac", "td3"):
                clock.tick(self.num_timesteps)
            return True

        def _on_rollout_end(self) -> None:
            clock.tick(self.num_timesteps)

    clock.start = time.perf_counter()
    model.learn(budget, callback=Hook())
    train_s = clock.elapsed()
    out = {
        "algo": algo,
        "steps": int(model.num_timesteps),
        "train_s": train_s,
        "steps_per_s": model.num_timesteps / train_s,
        "threads": torch.get_num_threads(),
        "time_to_target_s": clock.time_to_target,
        "steps_to_target": clock.steps_to_target,
        "target": target,
        "final": score_policy(env_id, act, FINAL_EPISODES, seed + 2000),
        "curve": clock.curve,
    }
    env.close()
    return out


def slug(env_id: str) -> str:
    return env_id.replace("/", "_")


def run_cell(
    lib: str, env_id: str, seed: int, steps: int | None, out: Path, console: Console
) -> dict[str, Any]:
    file = out / f"{slug(env_id)}--{lib}--seed{seed}.json"
    if file.is_file():
        return json.loads(file.read_text())
    raw = raw_steps_per_second(env_id, 1.0) if env_id != PURSUIT else None
    record = (run_ours if lib == "ours" else run_sb3)(env_id, seed, steps)
    record.update(env=env_id, lib=lib, seed=seed, raw_steps_per_s=raw, cores=cores())
    if raw is not None:
        record["limit_fraction"] = limit_fraction(record["steps_per_s"], raw)
    out.mkdir(parents=True, exist_ok=True)
    tmp = file.with_suffix(".partial")
    tmp.write_text(json.dumps(record, indent=2))
    tmp.replace(file)
    took = record["time_to_target_s"]
    console.print(
        f"{env_id} {lib} seed {seed}: final {record['final']:.1f}, {record['steps_per_s']:,.0f} "
        f"steps/s, {record['train_s']:.0f} s"
        + ("" if took is None else f", reference reached at {took:.0f} s")
    )
    return record


def mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def fmt(x: float | None, spec: str = ".1f") -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def summarise(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    for env_id in dict.fromkeys(r["env"] for r in records):
        row: dict[str, Any] = {"env": env_id, "reference": REFERENCE.get(env_id)}
        for lib in ("ours", "sb3"):
            cells = [r for r in records if r["env"] == env_id and r["lib"] == lib]
            if not cells:
                continue
            reached = [c["time_to_target_s"] for c in cells if c["time_to_target_s"] is not None]
            row[lib] = {
                "algo": cells[0]["algo"],
                "seeds": len(cells),
                "final": mean([c["final"] for c in cells]),
                "finals": [c["final"] for c in cells],
                "reached": f"{len(reached)}/{len(cells)}",
                "time_to_target_s": mean(reached),
                "steps_per_s": mean([c["steps_per_s"] for c in cells]),
                "limit_fraction": mean(
                    [c["limit_fraction"] for c in cells if "limit_fraction" in c]
                ),
                "train_s": mean([c["train_s"] for c in cells]),
            }
        ours, peer = row.get("ours"), row.get("sb3")
        if ours and peer:
            if ours["time_to_target_s"] and peer["time_to_target_s"]:
                row["time_ratio"] = ours["time_to_target_s"] / peer["time_to_target_s"]
            row["speed_ratio"] = ours["steps_per_s"] / peer["steps_per_s"]
        rows.append(row)
    return rows


def report(rows: list[dict[str, Any]], console: Console) -> None:
    table = Table(title="experts: apprentice (presets) vs stable-baselines3 (rl-zoo settings)")
    for col in (
        "task",
        "algo",
        "reference",
        "ours final",
        "sb3 final",
        "ours s to ref",
        "sb3 s to ref",
        "time ratio",
        "ours steps/s",
        "sb3 steps/s",
        "speed ratio",
        "ours % of sim limit",
    ):
        table.add_column(col, justify="right" if col != "task" else "left")
    for row in rows:
        o, p = row.get("ours", {}), row.get("sb3", {})
        table.add_row(
            row["env"],
            o.get("algo", p.get("algo", "")),
            fmt(row["reference"], ".3g"),
            f"{fmt(o.get('final'))} ({o.get('seeds', 0)})" if o else "—",
            f"{fmt(p.get('final'))} ({p.get('seeds', 0)})" if p else "—",
            f"{fmt(o.get('time_to_target_s'), '.0f')} [{o.get('reached', '-')}]" if o else "—",
            f"{fmt(p.get('time_to_target_s'), '.0f')} [{p.get('reached', '-')}]" if p else "—",
            fmt(row.get("time_ratio"), ".2f"),
            fmt(o.get("steps_per_s"), ",.0f"),
            fmt(p.get("steps_per_s"), ",.0f"),
            fmt(row.get("speed_ratio"), ".2f"),
            fmt(None if o.get("limit_fraction") is None else 100 * o["limit_fraction"], ".0f"),
        )
    console.print(table)


def markdown(rows: list[dict[str, Any]]) -> str:
    """The table as Markdown (what the README shows)."""
    head = (
        "| task | learner | reference | apprentice final (seeds) | sb3 final (seeds) | s to "
        "reference apprentice | sb3 | env steps/s apprentice | sb3 | ratio | % of simulator "
        "limit apprentice | sb3 |"
    )
    lines = [head, "|" + " --- |" * 12]
    for row in rows:
        o, p = row.get("ours", {}), row.get("sb3", {})

        spec = ".3f" if row["env"] == PURSUIT else ".1f"

        def finals(d: dict[str, Any], spec: str = spec) -> str:
            if not d:
                return "—"
            each = " / ".join(fmt(v, spec) for v in d["finals"])
            return f"{fmt(d['final'], spec)} ({each})" if d["seeds"] > 1 else fmt(d["final"], spec)

        def to_ref(d: dict[str, Any]) -> str:
            return "—" if not d else f"{fmt(d['time_to_target_s'], '.0f')} [{d['reached']}]"

        def pct(d: dict[str, Any]) -> str:
            v = d.get("limit_fraction") if d else None
            return fmt(None if v is None else 100 * v, ".1f")

        lines.append(
            f"| {row['env']} | {o.get('algo', p.get('algo', ''))} | {fmt(row['reference'], '.4g')} "
            f"| {finals(o)} | {finals(p)} | {to_ref(o)} | {to_ref(p)} | "
            f"{fmt(o.get('steps_per_s'), ',.0f')} | {fmt(p.get('steps_per_s'), ',.0f')} | "
            f"{fmt(row.get('speed_ratio'), '.2f')} | {pct(o)} | {pct(p)} |"
        )
    return "\n".join(lines)


def gradient_steps(console: Console) -> dict[str, float]:
    """Milliseconds per gradient step, (256, 256) networks, 256-row minibatches, on Pendulum-v1.

    SAC and CrossQ, apprentice's against stable-baselines3's SAC and sb3-contrib's CrossQ
    (its critics set to (256, 256) as well), on one torch thread and on two, after 1,000
    warm-up steps (env step included; every step of the second 1,000 takes a gradient step).
    The figures behind SAC's thread choice and the gradient-step target of the README.
    """
    from sb3_contrib import CrossQ as SB3CrossQ
    from stable_baselines3 import SAC as SB3SAC

    from apprentice.rl import SAC, CrossQ, CrossQConfig, SACConfig

    ours_of = {"sac": (SAC, SACConfig), "crossq": (CrossQ, CrossQConfig)}
    peers = {
        "sac": lambda: SB3SAC(
            "MlpPolicy", "Pendulum-v1", learning_starts=500, seed=0, device="cpu"
        ),
        "crossq": lambda: SB3CrossQ(
            "MlpPolicy",
            "Pendulum-v1",
            learning_starts=500,
            seed=0,
            device="cpu",
            policy_kwargs={"net_arch": {"pi": [256, 256], "qf": [256, 256]}},
        ),
    }
    out: dict[str, float] = {}
    before = torch.get_num_threads()
    for algo, (cls, config) in ours_of.items():
        for threads in (1, 2):
            torch.set_num_threads(threads)
            ours = cls(config(learning_starts=500, threads=threads), seed=0)
            ours.learn("Pendulum-v1", 1000, progress=False)
            start, steps0 = time.perf_counter(), ours.gradient_steps
            ours.learn("Pendulum-v1", 1000, progress=False)
            out[f"{algo}_apprentice_{threads}"] = (time.perf_counter() - start) / (
                ours.gradient_steps - steps0
            )
            peer = peers[algo]()
            peer.learn(1000)
            start = time.perf_counter()
            peer.learn(1000, reset_num_timesteps=False)
            out[f"{algo}_sb3_{threads}"] = (time.perf_counter() - start) / 1000
    for threads in (1, 2):  # the machine's own limit: a 256x256x256 matrix product's rate
        torch.set_num_threads(threads)
        a, b = torch.randn(256, 256), torch.randn(256, 256)
        for _ in range(50):
            torch.mm(a, b)
        start = time.perf_counter()
        for _ in range(1000):
            torch.mm(a, b)
        out[f"gflops_{threads}"] = 2 * 256**3 * 1000 / (time.perf_counter() - start) / 1e9
    torch.set_num_threads(before)
    # a SAC step's matrix products (obs 3, action 1, (256, 256), 256 rows): each critic member
    # runs 6 forward-equivalents (target 1, online forward and backward 3, the actor's frozen
    # pass 2), the actor 4 (next actions 1, forward and backward 3)
    critic = 2 * 256 * (4 * 256 + 256 * 256 + 256)
    actor = 2 * 256 * (3 * 256 + 256 * 256 + 256 * 2)
    flops = 2 * 6 * critic + 4 * actor
    out["sac_step_gflop"] = flops / 1e9
    for threads in (1, 2):
        out[f"sac_floor_{threads}"] = flops / (out[f"gflops_{threads}"] * 1e9)
    console.print(
        f"machine: {out['gflops_1']:.1f} GFLOP/s on 1 thread, {out['gflops_2']:.1f} on 2 (256x256 "
        f"float32 products); a SAC step's products are {flops / 1e9:.3f} GFLOP, so no step runs "
        f"under {1000 * out['sac_floor_1']:.1f} ms on 1 thread or {1000 * out['sac_floor_2']:.1f} "
        "ms on 2 here"
    )
    table = Table(title="ms per gradient step (env step included), Pendulum-v1, (256, 256)")
    for col in ("learner", "threads", "apprentice", "stable-baselines3", "ratio"):
        table.add_column(col, justify="right")
    for algo in ours_of:
        for threads in (1, 2):
            a, b = out[f"{algo}_apprentice_{threads}"], out[f"{algo}_sb3_{threads}"]
            table.add_row(algo, str(threads), f"{1000 * a:.2f}", f"{1000 * b:.2f}", f"{b / a:.2f}x")
    console.print(table)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}, seed 0")
    parser.add_argument(
        "--envs", default="", help="comma-separated env ids (default: every preset task)"
    )
    parser.add_argument("--libs", default="ours,sb3")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--steps", type=int, default=0, help="override every budget (smoke runs)")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "experts")
    parser.add_argument(
        "--report", action="store_true", help="run nothing: the table of every record in --out"
    )
    parser.add_argument(
        "--gradient-steps",
        action="store_true",
        help="only time SAC and CrossQ gradient steps (1 and 2 threads)",
    )
    args = parser.parse_args()
    console = Console(width=200)
    if args.gradient_steps:
        times = gradient_steps(console)
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "gradient_steps.json").write_text(json.dumps(times, indent=2))
        return
    if args.report:
        files = sorted(f for f in args.out.glob("*--*--seed*.json"))
        rows = summarise([json.loads(f.read_text()) for f in files])
        report(rows, console)
        console.print(markdown(rows))
        return
    envs = args.envs.split(",") if args.envs else (list(QUICK) if args.quick else list(tasks()))
    seeds = [0] if args.quick and args.seeds == "0,1,2" else [int(s) for s in args.seeds.split(",")]
    libs = args.libs.split(",")
    records = []
    for env_id in envs:
        for seed in seeds:
            for lib in libs:
                if lib == "sb3" and env_id not in ZOO:
                    continue
                records.append(run_cell(lib, env_id, seed, args.steps or None, args.out, console))
    rows = summarise(records)
    report(rows, console)
    summary = {
        "machine": {
            "cores": cores(),
            "python": platform.python_version(),
            "torch": torch.__version__,
        },
        "rows": rows,
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    console.print(f"wrote {args.out / 'summary.json'}")


if __name__ == "__main__":
    main()
