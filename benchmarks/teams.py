"""Both teams learn in the pursuit game: scripted, single-team RL, the iterative rounds, team GAIL.

Two games: the default game of the pursuit-game thesis's Table 4.1 (8x8, one human against two
computers) and a larger one with 2 humans against 3 computers (10x10, computer speeds 2, 3, 4).
Every figure is a share of 1,000 new games (game ``i`` reset with seed 1,000,000 + i, most
likely actions of every policy). Rows:

- scripted: the evader against ``chase`` and ``collaborative``;
- single-team RL: PPO (the game's preset settings) for Team Human against ``chase`` (the learned
  human team of Table 4.1) and for Team Computer against the evader;
- the iterative framework (``apprentice train teams``): ``--rounds`` rounds, Team Human first
  and last, each round PPO against the other team's latest policy (each team's learner carrying
  on from its previous round), its win-rate matrix; and 3 rounds of fictitious play (each round
  against all of the other team's policies so far, one drawn per game);
- team imitation: Team Computer from recorded games of ``collaborative`` against the evader, by
  BC and by GAIL (one discriminator over the team's joint transitions, BC warm start);
- on the 2-against-3 game, Team Human by PPO as one joint policy and as a decentralised
  shared-parameter policy, at the same budget of game steps.

Exploitability (the exact best response's win rate, :func:`apprentice.envs.pursuit.best_response`)
is solved on the default game for every computer team (about 2 minutes each); the learned human
teams are reported as a fraction of it. Runs are kept under ``--out`` and reused by a rerun.

    python benchmarks/teams.py [--steps 2000000] [--rounds 7] [--games 1000]

Prints the tables and writes ``--out``/teams.json (default benchmarks/results/teams).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

import apprentice  # noqa: F401  (registers the envs)
from apprentice.data import Dataset, collect, save_dataset
from apprentice.envs.pursuit import PursuitConfig, PursuitVectorEnv, best_response, collaborative
from apprentice.envs.pursuit.envs import EVAL_SEED, play_games
from apprentice.nn.policy import FunctionPolicy
from apprentice.runs.teams import TeamsArgs, train_teams

LARGER = {"n_humans": 2, "n_computers": 3, "width": 10, "height": 10, "computer_speeds": [2, 3, 4]}
"""The 2-against-3 game."""
GAIL_SET = ("disc_updates=32", "bc.epochs=200", "learner.normalize_obs=true")
GAIL_SET += tuple(
    f"learner.{k}" for k in ("n_envs=64", "n_steps=64", "gae_lambda=0.95", "ent_coef=0.01")
)
"""The Table 4.1 benchmark's GAIL settings (``benchmarks/pursuit.py``): 32 discriminator steps
per rollout and its PPO generator."""


def run(name: str, args: TeamsArgs, out: Path, console: Console) -> dict[str, Any]:
    """A ``train teams`` run in ``out/name``, resumed (or reused when finished)."""
    folder = out / name
    state = folder / "teams.json"
    resume = state.is_file()
    start = time.perf_counter()
    data = train_teams(args, folder, resume=resume, overwrite=not resume, progress=False)
    console.print(f"{name}: {time.perf_counter() - start:.0f} s")
    return data


def recorded_games(config: PursuitConfig, games: int, path: Path) -> Path:
    """``games`` recorded games of ``collaborative`` against the evader (Team Computer's view)."""
    if path.exists():
        return path
    cfg = config.replace(team="computer")
    env = PursuitVectorEnv(64, cfg)
    scripted = FunctionPolicy(
        collaborative(cfg), env.single_observation_space, env.single_action_space
    )
    trajs = collect(scripted, env, n_episodes=games, seed=7, record_infos=True)
    data = Dataset.from_trajectories(
        trajs, env=env, env_id="apprentice/PursuitEvasion-v0", expert="collaborative"
    )
    save_dataset(data, path)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=2_000_000, help="game steps per training")
    parser.add_argument("--rounds", type=int, default=7, help="odd: Team Human plays last")
    parser.add_argument("--games", type=int, default=1000)
    parser.add_argument("--recorded", type=int, default=4000, help="recorded collaborative games")
    parser.add_argument("--no-exact", action="store_true")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "teams")
    args = parser.parse_args()
    torch.set_num_threads(1)
    console = Console()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    config = PursuitConfig()
    common: dict[str, Any] = {"steps": args.steps, "eval_games": args.games}
    report: dict[str, Any] = {
        "meta": {"machine": platform.machine(), "torch": torch.__version__, **vars(args)}
    }
    report["meta"]["out"] = str(out)

    # ------------------------------------------------------------ the default game
    iterative = run(
        f"iterative{args.rounds}",
        TeamsArgs(rounds=args.rounds, exact=not args.no_exact, **common),
        out,
        console,
    )
    fictitious = run("fictitious", TeamsArgs(rounds=3, opponent="mixture", **common), out, console)
    humans = {p["name"]: p["path"] for p in iterative["players"]["human"]}
    computers = {p["name"]: p["path"] for p in iterative["players"]["computer"]}
    learned_human = iterative["players"]["human"][1]["path"]  # round 1: PPO against chase
    vs_evader = run(
        "computer-vs-evader", TeamsArgs(rounds=1, first="computer", **common), out, console
    )
    computers["PPO vs evader"] = vs_evader["players"]["computer"][1]["path"]
    computers["PPO vs evader + H1 (fictitious play, round 2)"] = fictitious["players"]["computer"][
        1
    ]["path"]
    demos = recorded_games(config, args.recorded, out / "collaborative-games")
    for learner, extra in (("bc", ()), ("gail", GAIL_SET)):
        imitated = run(
            f"computer-{learner}",
            TeamsArgs(
                rounds=1,
                first="computer",
                computer_learner=learner,
                computer_demos=str(demos),
                computer_set=extra,
                **common,
            ),
            out,
            console,
        )
        computers[f"{learner.upper()} of collaborative"] = imitated["players"]["computer"][1][
            "path"
        ]
    computers.setdefault("collaborative", "collaborative")
    starts, _ = PursuitVectorEnv(args.games, config).reset(seed=EVAL_SEED)
    table: list[dict[str, Any]] = []
    cache_file = out / "exact.json"
    exact: dict[str, float] = json.loads(cache_file.read_text()) if cache_file.is_file() else {}
    for j, player in enumerate(iterative["players"]["computer"]):  # solved in the run already
        if str(j) in iterative["best_response"]:
            exact.setdefault(player["name"], iterative["best_response"][str(j)])
    for name, path in computers.items():
        row: dict[str, Any] = {"computer": name, "path": path}
        row["vs evader"] = 1 - float(play_games(config, "evader", path, args.games).mean())
        row["vs PPO human"] = 1 - float(play_games(config, learned_human, path, args.games).mean())
        if not args.no_exact:
            if name not in exact:
                start = time.perf_counter()
                exact[name] = best_response(config, path).win_rate(starts)
                console.print(f"exact best response to {name}: {time.perf_counter() - start:.0f} s")
                cache_file.write_text(json.dumps(exact, indent=2))
            row["exploitability"] = exact[name]
        table.append(row)
    report["computers"] = table
    human_rows = []
    final_computer = iterative["players"]["computer"][-1]["path"]
    final_name = iterative["players"]["computer"][-1]["name"]
    for name, path in humans.items():
        row = {
            "human": name,
            "vs chase": float(play_games(config, path, "chase", args.games).mean()),
        }
        row["vs final computer"] = float(
            play_games(config, path, final_computer, args.games).mean()
        )
        if final_name in exact:
            row["fraction of best response"] = row["vs final computer"] / exact[final_name]
        if "chase" in exact:
            row["fraction vs chase"] = row["vs chase"] / exact["chase"]
        human_rows.append(row)
    report["humans"] = human_rows
    report["iterative"] = iterative

    # ------------------------------------------------------------ 2 humans against 3 computers
    larger: list[dict[str, Any]] = []
    big = PursuitConfig().replace(**LARGER)
    larger.append(
        {
            "human team": "scripted evader",
            "won": float(play_games(big, "evader", "chase", args.games).mean()),
        }
    )
    for players in ("joint", "shared"):
        data = run(
            f"larger-{players}",
            TeamsArgs(rounds=1, human_players=players, env_kwargs=dict(LARGER), **common),
            out,
            console,
        )
        policy = data["players"]["human"][1]["path"]
        larger.append(
            {
                "human team": f"PPO, {players}",
                "won": float(play_games(big, policy, "chase", args.games).mean()),
                "game steps": args.steps,
                "train s": data["rounds"][0]["train_s"],
            }
        )
    report["larger"] = larger
    print_tables(report, console)
    (out / "teams.json").write_text(json.dumps(report, indent=2, default=str))
    console.print(f"wrote {out / 'teams.json'}")


def print_tables(report: dict[str, Any], console: Console) -> None:
    t = Table(title="Team Computer on the default game: % of 1,000 new games it wins")
    for col in (
        "computer team",
        "vs scripted evader",
        "vs PPO human (Table 4.1)",
        "exploitability",
    ):
        t.add_column(col)
    for row in report["computers"]:
        t.add_row(
            row["computer"],
            f"{100 * row['vs evader']:.1f}",
            f"{100 * row['vs PPO human']:.1f}",
            "-" if "exploitability" not in row else f"{100 * row['exploitability']:.1f}",
        )
    console.print(t)
    t = Table(title="Team Human on the default game: % won, and as a fraction of the best response")
    for col in ("human team", "vs chase", "/ best", "vs final computer", "/ best"):
        t.add_column(col)
    for row in report["humans"]:
        t.add_row(
            row["human"],
            f"{100 * row['vs chase']:.1f}",
            f"{row.get('fraction vs chase', float('nan')):.2f}",
            f"{100 * row['vs final computer']:.1f}",
            f"{row.get('fraction of best response', float('nan')):.2f}",
        )
    console.print(t)
    t = Table(title="2 humans against 3 chasing computers (10x10): % of 1,000 new games won")
    for col in ("human team", "% won", "game steps", "train s"):
        t.add_column(col)
    for row in report["larger"]:
        t.add_row(
            row["human team"],
            f"{100 * row['won']:.1f}",
            str(row.get("game steps", "-")),
            "-" if "train s" not in row else f"{row['train s']:.0f}",
        )
    console.print(t)
    matrix = np.full(
        (
            len(report["iterative"]["players"]["human"]),
            len(report["iterative"]["players"]["computer"]),
        ),
        np.nan,
    )
    for key, value in report["iterative"]["won"].items():
        i, j = map(int, key.split(","))
        matrix[i, j] = value
    console.print("iterative framework's win-rate matrix (Team Human's %):")
    console.print(np.array2string(100 * matrix, precision=1))


if __name__ == "__main__":
    main()
