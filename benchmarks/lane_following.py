"""The Duckietown thesis's Table 1 on CarRacing-v3: lane following from camera images, on held-out tracks.

Rows: the pure-pursuit expert; BC and DAgger with and without road thresholding (the Duckietown thesis's
small CNN), and on RGB with the Nature CNN (``network="auto"``); GAIL warm-started by BC, its
BC pretraining alone, and GAIL from scratch (its policy is the Nature CNN). Every
policy is driven for ``--episodes`` (5, as the Duckietown thesis) episodes on held-out tracks
(``tracks="eval"``: track seeds never used for demonstrations or training) in the standard
colours; the columns are the medians of survival time, distance travelled along the centre line,
lateral deviation and time off the road (``apprentice.eval.driving``), and the training time.

Data: ``--demos`` expert episodes on training tracks, RGB ones with CarRacing's domain
randomisation (random road, grass and background colours), thresholded ones without (a fixed
threshold cannot find a road of random colour). DAgger: ``--rounds`` rounds of
``--round-steps`` env steps, the learner driving and the expert labelling. GAIL: PPO generator
on RGB images (its policy is the default CNN, which the BC warm start trains), CNN
discriminator, replay buffer, ``--gail-steps`` env steps.

Targets (issue 8): DAgger >= 95% of the expert's distance with zero infractions and full
survival; BC-pretrained GAIL at least as good as its BC pretraining.

    python benchmarks/lane_following.py [--quick] [--rows expert,bc,bc-thr,...]

Prints the table and writes benchmarks/results/lane_following.json (and a PNG of the DAgger
and expert paths, the Duckietown thesis's Figure 28). No peer library runs this task (imitation has no
CarRacing recipe); wall times are ours only. Run it with nothing else on the machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from rich.console import Console
from rich.table import Table

import apprentice  # noqa: F401  (registers the envs)
from apprentice.data import Dataset, collect
from apprentice.envs import make_vec
from apprentice.eval.driving import DrivenEpisode, drive, summarize_driving
from apprentice.eval.plots import driven_paths
from apprentice.experts import resolve_expert
from apprentice.il import BC, BCConfig, DAggerConfig, dagger
from apprentice.il.adversarial import build_generator
from apprentice.il.gail import GAIL, GAILConfig
from apprentice.nn import Policy

HERE = Path(__file__).resolve().parent
RGB, BINARY = "apprentice/LaneFollowing-v0", "apprentice/LaneFollowingBinary-v0"
ROWS = (
    "expert",
    "bc",
    "bc-thr",
    "dagger",
    "dagger-thr",
    "bc-cnn",
    "dagger-cnn",
    "gail-bc",
    "gail-pretrained",
    "gail",
)
LABELS = {
    "expert": "expert (pure pursuit)",
    "bc": "BC w/o thr.",
    "bc-thr": "BC w/ thr.",
    "dagger": "DAgger w/o thr.",
    "dagger-thr": "DAgger w/ thr.",
    "bc-cnn": "BC w/o thr., Nature CNN",
    "dagger-cnn": "DAgger w/o thr., Nature CNN",
    "gail-bc": "GAIL's BC pretraining",
    "gail-pretrained": "pretrained GAIL",
    "gail": "GAIL",
}
SEED_004 = {  # Table 1 (Duckietown, metres and seconds; lateral deviation as printed there)
    "bc-thr": (15, 5.45, 0.51, 0),
    "bc": (15, 5.44, 0.75, 0.63),
    "dagger-thr": (15, 5.73, 0.67, 0),
    "dagger": (15, 5.67, 0.63, 0),
    "gail-pretrained": (15, 5.34, 0.68, 0),
    "gail": (13.55, 4.78, 0.71, 1.27),
}


def bc_config(epochs: int, network: str = "small-cnn") -> BCConfig:
    """The Duckietown thesis's small CNN (or ``network``), with a step size and batch for ~10k frames here."""
    return BCConfig(network=network, learning_rate=1e-3, batch_size=64, epochs=epochs, patience=3)


def demonstrations(env_id: str, expert: Policy, episodes: int, seed: int) -> Dataset:
    venv = make_vec(env_id, min(episodes, 4))
    try:
        trajs = collect(expert, venv, n_episodes=episodes, seed=seed, deterministic=True)
        return Dataset.from_trajectories(trajs, env=venv, env_id=env_id, expert="pure-pursuit")
    finally:
        venv.close()


def measure(policy: Policy, env_id: str, episodes: int, seed: int) -> list[DrivenEpisode]:
    return drive(policy, env_id, episodes, n_envs=episodes, seed=seed, tracks="eval")


def run_row(row: str, args: argparse.Namespace, data: dict[str, Dataset]) -> tuple[Policy, float]:
    """Train the row's policy; return it and the training seconds."""
    env_id = BINARY if row.endswith("-thr") else RGB
    demos = data[env_id]
    meta = demos.metadata
    network = "auto" if row.endswith("-cnn") else "small-cnn"  # auto: the Nature CNN at 42 px
    start = time.perf_counter()
    if row.startswith("bc"):
        config = bc_config(args.epochs, network)
        bc = BC(meta.observation_space, meta.action_space, config, seed=args.seed)
        bc.fit(demos, progress=False)
        return bc.policy, time.perf_counter() - start
    if row.startswith("dagger"):
        expert = resolve_expert("scripted:pure-pursuit", meta.observation_space, meta.action_space)
        cfg = DAggerConfig(
            rounds=args.rounds,
            steps_per_round=args.round_steps,
            n_envs=4,
            bc=bc_config(args.epochs, network),
        )
        result = dagger(env_id, demos, expert, cfg, seed=args.seed, progress=False)
        return result.policy, time.perf_counter() - start
    raise ValueError(row)


def gail_rows(
    args: argparse.Namespace, demos: Dataset, pretrained: bool
) -> list[tuple[str, Policy, float]]:
    """GAIL from a BC warm start (with the warm start's own row) or from scratch."""
    meta = demos.metadata
    cfg = GAILConfig(replay_size=8192, disc_batch_size=128, normalize_obs=False)
    learner = build_generator(cfg, args.seed, meta.observation_space)
    learner.config = dataclasses.replace(
        learner.config, n_envs=4, n_steps=256, learning_rate=1e-4, ent_coef=0.0
    )
    venv = make_vec(RGB, 4)
    out = []
    start = time.perf_counter()
    learner.setup(venv)
    if pretrained:  # GAIL's own warm start (AdversarialConfig.bc), done here to score it alone
        policy = learner.policy
        copy = policy.copy()  # type: ignore[attr-defined]
        warm = dataclasses.replace(bc_config(args.epochs), network="auto")
        BC(meta.observation_space, meta.action_space, warm, seed=args.seed, policy=copy).fit(
            demos, progress=False
        )
        policy.module.load_state_dict(copy.module.state_dict())  # type: ignore[attr-defined]
        out.append(("gail-bc", policy.copy(), time.perf_counter() - start))  # type: ignore[attr-defined]
    result = GAIL.train(
        venv, demos, args.gail_steps, cfg, learner=learner, seed=args.seed, progress=False
    )
    venv.close()
    out.append(("gail-pretrained" if pretrained else "gail", result.policy, result.train_s))
    return out


def table(rows: list[dict[str, Any]], expert_distance: float | None) -> Table:
    t = Table(title="Lane following on CarRacing-v3, held-out tracks (medians over episodes)")
    for col in (
        "algorithm",
        "survival [s]",
        "distance",
        "% expert",
        "lateral dev.",
        "off road [s]",
        "train [s]",
        "thesis (surv, dist m, lat, infr)",
    ):
        t.add_column(col, justify="left" if col == "algorithm" else "right")
    for r in rows:
        m = r["median"]
        share = "" if not expert_distance else f"{m['distance'] / expert_distance:.1%}"
        seed = SEED_004.get(r["row"])
        t.add_row(
            LABELS[r["row"]],
            f"{m['survival_time']:.1f}",
            f"{m['distance']:.0f}",
            share,
            f"{m['lateral_deviation']:.2f}",
            f"{m['infractions']:.2f}",
            "" if r["train_s"] is None else f"{r['train_s']:.0f}",
            "" if seed is None else ", ".join(f"{v:g}" for v in seed),
        )
    return t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rows", default=",".join(ROWS))
    parser.add_argument("--demos", type=int, default=12, help="expert episodes per dataset")
    parser.add_argument("--epochs", type=int, default=15)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--round-steps", type=int, default=4000)
    parser.add_argument("--gail-steps", type=int, default=40_000)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="tiny sizes: checks the script runs")
    parser.add_argument("--out", default=str(HERE / "results" / "lane_following.json"))
    args = parser.parse_args()
    if args.quick:
        args.demos, args.epochs, args.rounds, args.round_steps = 2, 2, 1, 500
        args.gail_steps, args.episodes = 1024, 2
    rows = [r.strip() for r in args.rows.split(",") if r.strip()]
    unknown = sorted(set(rows) - set(ROWS))
    if unknown:
        parser.error(f"--rows: unknown {unknown}; known: {', '.join(ROWS)}")
    torch.set_num_threads(max(1, torch.get_num_threads()))
    console = Console(width=170)
    probe = gym.make(RGB)
    expert = resolve_expert("scripted:pure-pursuit", probe.observation_space, probe.action_space)
    probe.close()

    data: dict[str, Dataset] = {}
    start = time.perf_counter()
    if any(not r.endswith("-thr") and r != "expert" for r in rows):
        data[RGB] = demonstrations(RGB, expert, args.demos, args.seed)
    if any(r.endswith("-thr") for r in rows):
        data[BINARY] = demonstrations(BINARY, expert, args.demos, args.seed)
    console.print(
        f"demonstrations: {', '.join(f'{k}: {d.n_steps} steps' for k, d in data.items())} "
        f"({time.perf_counter() - start:.0f} s)"
    )

    results: list[dict[str, Any]] = []
    paths: dict[str, list[DrivenEpisode]] = {}

    def record(row: str, policy: Policy, train_s: float | None) -> None:
        env_id = BINARY if row.endswith("-thr") else RGB
        episodes = measure(policy, env_id, args.episodes, seed=10_000 + args.seed)
        paths[row] = episodes
        metrics = [e.metrics for e in episodes]
        results.append(
            {
                "row": row,
                "train_s": train_s,
                "median": summarize_driving(metrics).to_dict(),
                "episodes": [m.to_dict() for m in metrics],
                "tracks": [e.track_seed for e in episodes],
            }
        )
        console.print(f"{LABELS[row]}: {results[-1]['median']}")

    for row in rows:
        if row == "expert":
            record(row, expert, None)
        elif row in ("gail-bc", "gail-pretrained"):
            if not any(r["row"] == "gail-pretrained" for r in results):
                for name, policy, secs in gail_rows(args, data[RGB], pretrained=True):
                    if name in rows:
                        record(name, policy, secs)
        elif row == "gail":
            for name, policy, secs in gail_rows(args, data[RGB], pretrained=False):
                record(name, policy, secs)
        else:
            policy, secs = run_row(row, args, data)
            record(row, policy, secs)

    by_row = {r["row"]: r["median"] for r in results}
    expert_distance = by_row.get("expert", {}).get("distance")
    console.print(table(results, expert_distance))
    checks: dict[str, bool] = {}
    if expert_distance:
        for row in ("dagger", "dagger-thr", "dagger-cnn"):
            if row in by_row:
                m = by_row[row]
                checks[f"{row}: >= 95% of expert distance, 0 infractions, full survival"] = (
                    m["distance"] >= 0.95 * expert_distance
                    and m["infractions"] == 0
                    and m["survival_time"] >= by_row["expert"]["survival_time"]
                )
    if "gail-bc" in by_row and "gail-pretrained" in by_row:
        checks["pretrained GAIL distance >= its BC pretraining's"] = (
            by_row["gail-pretrained"]["distance"] >= by_row["gail-bc"]["distance"]
        )
    for name, ok in checks.items():
        console.print(f"{'PASS' if ok else 'FAIL'}  {name}")
    shown = [r for r in ("expert", "dagger-thr", "dagger") if r in paths]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for row in shown:
        driven_paths(paths[row], out.with_name(f"lane_following_{row}.png"), title=LABELS[row])
    record_json = {
        "args": vars(args),
        "machine": {
            "python": platform.python_version(),
            "torch": torch.__version__,
            "threads": torch.get_num_threads(),
            "cpu": platform.processor(),
        },
        "demos": {k: d.n_steps for k, d in data.items()},
        "rows": results,
        "checks": checks,
    }
    out.write_text(json.dumps(record_json, indent=2, default=float) + "\n")
    console.print(f"wrote {out}")


if __name__ == "__main__":
    main()
