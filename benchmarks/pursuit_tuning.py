"""One PPO tuning run on the default pursuit game: the share of 1,000 new games won, four times.

The pursuit game's preset (``apprentice expert presets``) came from runs of this script; each
prints ``(env steps, training seconds, share won)`` at every quarter of the budget, scored as
``benchmarks/pursuit.py`` scores its rows, and a JSON line at the end.

    python benchmarks/pursuit_tuning.py 18e6 hidden_sizes=128,128 n_epochs=4
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import torch

from apprentice.config import parse_overrides
from apprentice.envs.pursuit import PursuitConfig, PursuitVectorEnv
from apprentice.rl.ppo import PPO, PPOConfig

sys.path.insert(0, str(Path(__file__).parent))
from pursuit import win_rate

BASE = {
    "normalize_obs": True,
    "n_envs": 64,
    "n_steps": 64,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "ent_coef": 0.01,
}
"""The Table 4.1 PPO row's settings (``benchmarks/pursuit.py``), which the FIELD=VALUE items change."""


def main() -> None:
    torch.set_num_threads(1)
    steps, items = int(float(sys.argv[1])), sys.argv[2:]
    config = PPOConfig(**{**BASE, **parse_overrides(PPOConfig, items)})
    game = PursuitConfig()
    learner = PPO(config, seed=0)
    env = PursuitVectorEnv(config.n_envs, game)
    start, marks = time.perf_counter(), []

    def mark(lrn: PPO, metrics: dict[str, float]) -> None:
        if lrn.env_steps >= (len(marks) + 1) * steps // 4:
            policy = lrn.policy
            rate = win_rate(lambda o: policy.act(o, deterministic=True), game)
            marks.append((lrn.env_steps, round(time.perf_counter() - start), rate))
            print(marks[-1], flush=True)

    learner.learn(env, steps, progress=False, callback=mark)  # type: ignore[arg-type]
    print(json.dumps({"sets": items, "steps": steps, "marks": marks}))


if __name__ == "__main__":
    main()
