"""The pursuit game: how fast the batched env steps, and the pursuit-game thesis's Table 4.1 on its default game.

Speed: env steps per second of ``PursuitVectorEnv`` with 1,024 games (random human actions,
Team Computer playing ``chase``), against what a user gets from the single Gymnasium env: a
``gymnasium.vector.SyncVectorEnv`` of 1,024 ``PursuitEvasionEnv``. Same process, one core each.

Table 4.1 analog on the default game (8x8, one human against two computers playing the pursuit-game thesis's
chase): PPO, TRPO, A2C and ACKTR trained on the game's reward for ``--rl-steps`` env steps, DQN
(on the joint ``Discrete(4)`` action) for ``--dqn-steps``; BC and GAIL (PPO generator with the
PPO row's settings, BC warm start, ``GAIL_CONFIG``) trained on the successful games among
``--expert-games`` games of the PPO row's policy (``--gail-steps`` env steps). Every row is scored by its win rate over 1,000 new games (game ``i``
reset with seed 1,000,000 + i, most likely actions), with its training time. Reference rows:
random play, the scripted evader, and the exact optimum: the best any policy can do, Team
Human's exact best response to ``chase`` over the default game's 50.3M states (``optimum``;
about 3 GB of memory and 2 minutes; ``--no-optimum`` skips it). The pursuit-game thesis's own rows are printed beside.

    python benchmarks/pursuit.py [--speed-only] [--rl-steps 4000000] [--seed 0]

Prints the tables and writes benchmarks/results/pursuit.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from rich.console import Console
from rich.table import Table

import apprentice  # noqa: F401  (registers the envs)
from apprentice.data import Dataset, collect
from apprentice.envs.pursuit import (
    PursuitConfig,
    PursuitEvasionEnv,
    PursuitVectorEnv,
    best_response,
    evader,
)
from apprentice.envs.pursuit.game import PursuitGame
from apprentice.il.bc import BC, BCConfig
from apprentice.il.gail import GAIL, GAILConfig
from apprentice.rl.a2c import A2C, A2CConfig
from apprentice.rl.acktr import ACKTR, ACKTRConfig
from apprentice.rl.dqn import DQN, DQNConfig
from apprentice.rl.ppo import PPO, PPOConfig
from apprentice.rl.trpo import TRPO, TRPOConfig

GAIL_CONFIG = GAILConfig(bc=BCConfig(), disc_updates=32)
"""GAIL's defaults but 32 discriminator steps per rollout: PPO's rollouts here are 4,096
transitions (4x CartPole's, where 2 steps are the default), and with 2 the discriminator stays
at chance (loss 1.386 = 2 ln 2) and GAIL drifts from its BC start (13% won after 200k steps
from 34%, on the scripted evader's won games; 42% after 1M steps with 32)."""
EVAL_GAMES = 1000
EVAL_SEED = 1_000_000
SEED_003 = {  # Table 4.1: % of 1,000 new games won, training hours
    "TRPO": (74.0, 20.76),
    "PPO": (76.0, 2.05),
    "ACKTR": (70.9, 27.44),
    "DQN": (56.6, 5.61),
    "BC": (67.2, 1.88),
    "GAIL": (70.4, 1.99),
}
ON_POLICY = {
    "PPO": lambda seed: PPO(
        PPOConfig(
            normalize_obs=True, n_envs=64, n_steps=64, gamma=0.99, gae_lambda=0.95, ent_coef=0.01
        ),
        seed=seed,
    ),
    "TRPO": lambda seed: TRPO(
        TRPOConfig(normalize_obs=True, n_envs=64, n_steps=64, gamma=0.99), seed=seed
    ),
    "A2C": lambda seed: A2C(
        A2CConfig(normalize_obs=True, n_envs=64, n_steps=8, ent_coef=0.01), seed=seed
    ),
    # ACKTR without observation standardisation: with it, its first natural-gradient steps
    # collapse the policy to one action (entropy 0 within 25k steps, 0% won; seen here).
    "ACKTR": lambda seed: ACKTR(ACKTRConfig(normalize_obs=False), seed=seed),
}


def win_rate(act: Any, config: PursuitConfig) -> float:
    """Share of 1,000 new games won: each of 1,000 batched games plays its first game."""
    env = PursuitVectorEnv(EVAL_GAMES, config)
    obs, _ = env.reset(seed=EVAL_SEED)
    result = np.full(EVAL_GAMES, -1)
    for _ in range(config.max_steps):
        obs, _, term, trunc, info = env.step(act(obs))
        new = (term | trunc) & (result < 0)
        result[new] = info["won"][new]
    assert (result >= 0).all()
    return float(result.mean())


def speed(steps: int, peer_steps: int) -> dict[str, float]:
    """Env steps/s of the batched env and of SyncVectorEnv over the single env, 1,024 games."""
    n = 1024
    rng = np.random.default_rng(0)
    ours = PursuitVectorEnv(n)
    ours.reset(seed=0)
    actions = rng.integers(0, 4, size=(steps, n, 1))
    start = time.perf_counter()
    for t in range(steps):
        ours.step(actions[t])
    ours_rate = steps * n / (time.perf_counter() - start)
    peer = gym.vector.SyncVectorEnv([PursuitEvasionEnv for _ in range(n)])
    peer.reset(seed=0)
    start = time.perf_counter()
    for t in range(peer_steps):
        peer.step(actions[t])
    peer_rate = peer_steps * n / (time.perf_counter() - start)
    return {"ours": ours_rate, "sync_vector_env": peer_rate, "ratio": ours_rate / peer_rate}


def optimum(config: PursuitConfig) -> float:
    """The best win rate any policy reaches on 100,000 random starts: Team Human's exact best
    response to ``chase`` (:func:`apprentice.envs.pursuit.best_response`)."""
    n = 100_000
    game = PursuitGame(config, n)
    game.reset(np.arange(n), [np.random.default_rng(EVAL_SEED + i) for i in range(n)])
    return best_response(config, "chase").win_rate(game.observe())


def successful_games(policy: Any, config: PursuitConfig, games: int, seed: int) -> Dataset:
    """The won games among ``games`` games of ``policy`` (most likely actions)."""
    env = PursuitVectorEnv(64, config)
    trajs = collect(policy, env, n_episodes=games, seed=seed, deterministic=True, record_infos=True)
    won = [t for t in trajs if t.infos[-1]["won"]]
    return Dataset.from_trajectories(won, env=env, env_id="apprentice/PursuitEvasion-v0")


def timed(fn: Any) -> tuple[Any, float]:
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--speed-only", action="store_true")
    parser.add_argument("--speed-steps", type=int, default=300)
    parser.add_argument("--rl-steps", type=int, default=4_000_000)
    parser.add_argument("--dqn-steps", type=int, default=500_000)
    parser.add_argument("--gail-steps", type=int, default=4_000_000)
    parser.add_argument("--expert-games", type=int, default=4000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-optimum", action="store_true")
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "pursuit.json"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    console = Console()
    out: dict[str, Any] = {
        "meta": {"machine": platform.machine(), "torch": torch.__version__, **vars(args)}
    }
    out["meta"]["out"] = str(args.out)
    out["speed"] = speed(args.speed_steps, max(args.speed_steps // 15, 5))
    table = Table(title="pursuit game, 1,024 games, env steps/s (one core)")
    for col in ("apprentice PursuitVectorEnv", "SyncVectorEnv of PursuitEvasionEnv", "ratio"):
        table.add_column(col)
    s = out["speed"]
    table.add_row(f"{s['ours']:,.0f}", f"{s['sync_vector_env']:,.0f}", f"{s['ratio']:.1f}x")
    console.print(table)
    if not args.speed_only:
        out["rows"] = rows(args, console)
        report(out["rows"], console)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2))
    console.print(f"wrote {args.out}")


def rows(args: argparse.Namespace, console: Console) -> list[dict[str, Any]]:
    cfg = PursuitConfig()
    joint = cfg.replace(joint_action=True)
    rng = np.random.default_rng(args.seed)
    found: list[dict[str, Any]] = []

    def add(name: str, kind: str, rate: float, seconds: float | None, **extra: Any) -> None:
        found.append({"algorithm": name, "type": kind, "won": rate, "train_s": seconds, **extra})
        took = "" if seconds is None else f" in {seconds:.0f} s"
        console.print(f"{name}: {100 * rate:.1f}% won{took}")

    add("random", "-", win_rate(lambda o: rng.integers(0, 4, (len(o), 1)), cfg), None)
    add("scripted evader", "-", win_rate(evader(cfg), cfg), None)
    if not args.no_optimum:
        rate, seconds = timed(lambda: optimum(cfg))
        add("optimum (exact DP)", "-", rate, None, solve_s=seconds)
    policies = {}
    for name, make in ON_POLICY.items():
        learner = make(args.seed)
        env = PursuitVectorEnv(learner.config.n_envs, cfg)
        policy, seconds = timed(
            lambda learner=learner, env=env: learner.learn(env, args.rl_steps, progress=False)
        )
        policies[name] = policy
        act = lambda o, p=policy: p.act(o, deterministic=True)  # noqa: E731
        add(name, "RL", win_rate(act, cfg), seconds, env_steps=args.rl_steps)
    dqn = DQN(DQNConfig(n_envs=16), seed=args.seed)
    env = PursuitVectorEnv(16, joint)
    policy, seconds = timed(lambda: dqn.learn(env, args.dqn_steps, progress=False))
    add(
        "DQN",
        "RL",
        win_rate(lambda o: policy.act(o, deterministic=True)[:, None], cfg),
        seconds,
        env_steps=args.dqn_steps,
    )
    expert = policies["PPO"]
    demos, collect_s = timed(
        lambda: successful_games(expert, cfg, args.expert_games, seed=args.seed + 1)
    )
    console.print(
        f"PPO expert: {len(demos)} won of {args.expert_games} games, {demos.n_steps} steps "
        f"({collect_s:.0f} s)"
    )
    space = (expert.observation_space, expert.action_space)

    def fit_bc() -> Any:
        bc = BC(*space, BCConfig(), seed=args.seed)
        bc.fit(demos, progress=False)
        return bc.policy

    policy, seconds = timed(fit_bc)
    act = lambda o: policy.act(o, deterministic=True)  # noqa: E731
    add("BC on PPO's won games", "IL", win_rate(act, cfg), seconds, expert_games=len(demos))
    generator = ON_POLICY["PPO"](args.seed)
    env = PursuitVectorEnv(generator.config.n_envs, cfg)
    result, seconds = timed(
        lambda: GAIL.train(
            env,
            demos,
            args.gail_steps,
            GAIL_CONFIG,
            learner=generator,
            seed=args.seed,
            progress=False,
        )
    )
    gail_policy = result.policy
    act = lambda o: gail_policy.act(o, deterministic=True)  # noqa: E731
    add(
        "GAIL on PPO's won games",
        "IL",
        win_rate(act, cfg),
        seconds,
        env_steps=args.gail_steps,
        expert_games=len(demos),
    )
    return found


def report(found: list[dict[str, Any]], console: Console) -> None:
    table = Table(
        title="Table 4.1 of the pursuit-game thesis, on the default game: % of 1,000 new games won"
    )
    for col in ("algorithm", "type", "won %", "train s", "thesis won %", "thesis hours"):
        table.add_column(col)
    for row in found:
        key = row["algorithm"].split()[0]
        ref = SEED_003.get(key)
        table.add_row(
            row["algorithm"],
            row["type"],
            f"{100 * row['won']:.1f}",
            "-" if row["train_s"] is None else f"{row['train_s']:.0f}",
            "-" if ref is None else f"{ref[0]:.1f}",
            "-" if ref is None else f"{ref[1]:.2f}",
        )
    console.print(table)


if __name__ == "__main__":
    main()
