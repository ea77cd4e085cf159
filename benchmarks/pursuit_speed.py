"""How fast the pursuit game steps: ``PursuitVectorEnv`` against a SyncVectorEnv of the single env.

Env steps per second of ``PursuitVectorEnv`` with 1,024 games (random human actions, Team
Computer playing ``chase``), against what a user gets from the single Gymnasium env: a
``gymnasium.vector.SyncVectorEnv`` of 1,024 ``PursuitEvasionEnv``. Same process, one core each.
The game's tables (the thesis's Table 4.1, both teams) are the suites ``pursuit`` and ``teams``
(``apprentice bench run pursuit --out DIR``).

    python benchmarks/pursuit_speed.py [--steps 300]

Prints a table and writes benchmarks/results/pursuit_speed.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from rich.console import Console
from rich.table import Table

import apprentice  # noqa: F401  (registers the envs)
from apprentice.envs.pursuit import PursuitEvasionEnv, PursuitVectorEnv

GAMES = 1024


def speed(steps: int, peer_steps: int) -> dict[str, float]:
    """Env steps/s of the batched env and of SyncVectorEnv over the single env, 1,024 games."""
    rng = np.random.default_rng(0)
    ours = PursuitVectorEnv(GAMES)
    ours.reset(seed=0)
    actions = rng.integers(0, 4, size=(steps, GAMES, 1))
    start = time.perf_counter()
    for t in range(steps):
        ours.step(actions[t])
    ours_rate = steps * GAMES / (time.perf_counter() - start)
    peer = gym.vector.SyncVectorEnv([PursuitEvasionEnv for _ in range(GAMES)])
    peer.reset(seed=0)
    start = time.perf_counter()
    for t in range(peer_steps):
        peer.step(actions[t])
    peer_rate = peer_steps * GAMES / (time.perf_counter() - start)
    return {"ours": ours_rate, "sync_vector_env": peer_rate, "ratio": ours_rate / peer_rate}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=300, help="steps of the batched env")
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "pursuit_speed.json"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    got = speed(args.steps, max(args.steps // 15, 5))
    table = Table(title=f"pursuit game, {GAMES:,} games, env steps/s (one core)")
    for col in ("apprentice PursuitVectorEnv", "SyncVectorEnv of PursuitEvasionEnv", "ratio"):
        table.add_column(col)
    table.add_row(f"{got['ours']:,.0f}", f"{got['sync_vector_env']:,.0f}", f"{got['ratio']:.1f}x")
    Console().print(table)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"machine": platform.machine(), "torch": torch.__version__, "steps": args.steps}
    args.out.write_text(json.dumps({"meta": meta, "speed": got}, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
