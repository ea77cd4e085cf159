"""Milliseconds per gradient step of SAC and CrossQ, apprentice's against stable-baselines3's.

A micro-benchmark (the timing of one operation, not a table of a suite): (256, 256) networks,
256-row minibatches, on Pendulum-v1; apprentice's SAC and CrossQ against stable-baselines3's SAC
and sb3-contrib's CrossQ (its critics set to (256, 256) as well), on one torch thread and on two,
after 1,000 warm-up steps (env step included; every step of the second 1,000 takes a gradient
step). It prints the machine's own limit too: the rate of a 256x256x256 float32 matrix product,
and the floor that puts under a SAC step. The figures behind SAC's thread choice and the
gradient-step table of docs/benchmarks/continuous-control.md.

    pip install -e ".[bench]" && python benchmarks/gradient_steps.py   # a few minutes on 2 cores

Prints the table and writes ``--out`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
from rich.console import Console
from rich.table import Table


def gradient_steps(console: Console) -> dict[str, float]:
    """Seconds per gradient step (env step included) of each learner and library, per thread count."""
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
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "gradient_steps.json"
    )
    args = parser.parse_args()
    times = gradient_steps(Console(width=200))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(times, indent=2) + "\n")
    Console().print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
