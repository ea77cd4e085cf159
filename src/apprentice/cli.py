"""The ``apprentice`` command: one verb per step of the flow, each a thin call into the library.

Conventions every verb follows: ``--seed N``; ``--out PATH`` for what a verb writes; ``--demos
DATASET`` for what it reads; an expert is a policy folder, ``random`` or ``scripted:NAME``;
``--json PATH`` writes the printed figures as JSON. A user mistake prints one line and exits 2.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import warnings
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

from apprentice import __version__
from apprentice.errors import UserError

try:  # typer >= 0.22 carries its own copy of click
    from typer._click import exceptions as click_exceptions
except ImportError:  # pragma: no cover - older typer uses click itself
    from click import exceptions as click_exceptions  # type: ignore[no-redef]

console = Console(soft_wrap=True, highlight=False)
err_console = Console(stderr=True, soft_wrap=True, highlight=False)

FLOW = ("quickstart", "expert", "play", "demos", "train", "eval", "report")
"""Verbs in the order of the flow (expert -> demonstrations -> learner -> evaluation)."""


class _FlowGroup(typer.core.TyperGroup):
    """Lists verbs in the order of the flow rather than alphabetically."""

    def list_commands(self, ctx: Any) -> list[str]:
        names = super().list_commands(ctx)
        return sorted(names, key=lambda n: (FLOW.index(n) if n in FLOW else len(FLOW), n))


app = typer.Typer(
    name="apprentice",
    cls=_FlowGroup,
    help="Learn policies, and the rewards behind them, from demonstrations.\n\n"
    "The flow: record demonstrations from an expert (demos collect), check and inspect them "
    "(demos check, demos info), learn from them, and evaluate policies (eval). "
    "`apprentice quickstart` runs it all on CartPole-v1.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
demos_app = typer.Typer(
    help="Demonstration datasets: record, check, inspect, filter, import, export.",
    no_args_is_help=True,
)

Seed = Annotated[int, typer.Option(help="Seed of everything random.")]
JsonOut = Annotated[
    Path | None, typer.Option("--json", help="Also write the figures as JSON here.")
]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")]
Overrides = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        help="Override a config field, FIELD=VALUE (repeatable; a nested one as bc.FIELD); "
        "`apprentice expert config ALGO` and `apprentice train config ALGO` list them.",
    ),
]
EnvOptions = Annotated[
    list[str] | None,
    typer.Option(
        "--env-set",
        help="Keyword argument of the environment, KEY=VALUE (repeatable; VALUE read as JSON, "
        "else text), e.g. tracks=eval for LaneFollowing's held-out tracks.",
    ),
]
RunSeed = Annotated[int | None, typer.Option(help="Seed of everything random [default: 0].")]
EvalEpisodes = Annotated[int, typer.Option(min=1, help="Episodes of the final evaluation.")]


def _env_kwargs(items: list[str] | None) -> dict[str, Any]:
    """``--env-set KEY=VALUE`` items as keyword arguments (VALUE as JSON where it parses)."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip().isidentifier():
            raise UserError(f"--env-set {item!r}: give KEY=VALUE, e.g. tracks=eval")
        try:
            out[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            out[key.strip()] = value
    return out


def _version(value: bool) -> None:
    if value:
        console.print(f"apprentice {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version.")
    ] = False,
) -> None:
    pass


def _spaces(env_id: str) -> tuple[Any, Any]:
    from apprentice.envs import make

    env = make(env_id)
    spaces = (env.observation_space, env.action_space)
    env.close()
    return spaces


def _check_json(path: Path | None) -> None:
    """Fail before any work when ``--json`` cannot be written."""
    if path is not None and path.is_dir():
        raise UserError(f"{path}: is a folder; give --json a file path such as {path / 'out.json'}")


def _write_json(data: Any, path: Path | None) -> None:
    if path is not None:
        from apprentice.eval.report import write_json

        write_json(data, path)
        err_console.print(f"wrote {path}")


@app.command("quickstart")
def quickstart(
    out: Annotated[
        Path, typer.Option(help="Folder for the outputs (replaced on each run).")
    ] = Path("quickstart-out"),
    seed: Seed = 0,
    json_out: JsonOut = None,
    quiet: Quiet = False,
) -> None:
    """Run the whole flow on CartPole-v1 and print a table, one row per policy."""
    _check_json(json_out)
    from apprentice.eval.report import table
    from apprentice.quickstart import QuickstartConfig, run_quickstart

    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: is a file; give --out a folder")
    config = QuickstartConfig(out=out, seed=seed)
    console.print(
        f"[bold]apprentice quickstart[/bold]: {config.n_demos} demonstrations of {config.expert} "
        f"on {config.env_id}"
        + (f" (trained for {config.expert_steps} steps)" if config.expert == "ppo" else "")
        + f", each policy evaluated over {config.eval_episodes} episodes"
    )
    summary = run_quickstart(config, progress=not quiet)
    demos = summary["demos"]
    console.print(
        f"demonstrations: {demos['episodes']} episodes, {demos['steps']} steps, mean return "
        f"{demos['mean_return']:.1f}, saved to {demos['path']} ({demos['collect_s']:.2f} s)"
    )
    console.print(
        table(summary["rows"], title=f"quickstart on {config.env_id} (expert: {config.expert})")
    )
    console.print(
        f"results: {out / 'results.json'}   TensorBoard: tensorboard --logdir {out / 'runs'}"
    )
    _write_json(summary, json_out)


@demos_app.command("collect")
def demos_collect(
    env: Annotated[str, typer.Argument(help="Gymnasium environment id, e.g. CartPole-v1.")],
    expert: Annotated[str, typer.Option(help="Policy folder, `random` or `scripted:NAME`.")],
    out: Annotated[str, typer.Option(help="Dataset folder, or a Minari id `name-v0`.")],
    episodes: Annotated[int, typer.Option(min=1, help="Number of episodes to record.")] = 10,
    n_envs: Annotated[
        int, typer.Option("--envs", min=1, help="Environment copies stepped together.")
    ] = 8,
    seed: Seed = 0,
    deterministic: Annotated[
        bool, typer.Option(help="Expert takes its most likely action.")
    ] = False,
    infos: Annotated[bool, typer.Option(help="Keep every step's info dict.")] = False,
    features: Annotated[
        str | None,
        typer.Option(
            help="Record these features of each state reached in the infos, for feature-maxent: "
            "driving (highway-env's) or package.module:function; implies --infos."
        ),
    ] = None,
    env_set: EnvOptions = None,
    overwrite: Annotated[bool, typer.Option(help="Replace a dataset already at --out.")] = False,
    description: Annotated[
        str | None, typer.Option(help="Free text stored in the metadata.")
    ] = None,
    author: Annotated[str | None, typer.Option(help="Who made the dataset.")] = None,
    json_out: JsonOut = None,
    quiet: Quiet = False,
) -> None:
    """Record an expert's episodes as a demonstration dataset (Minari format)."""
    _check_json(json_out)
    from apprentice.data import Dataset, collect, save_dataset
    from apprentice.data.dataset import save_target
    from apprentice.envs import make_vec
    from apprentice.experts import resolve_expert

    folder, _ = save_target(out)
    if folder.exists() and not overwrite:
        raise UserError(f"{folder}: already exists; choose another --out, or pass --overwrite")
    kwargs = _env_kwargs(env_set)
    if features is not None:
        from apprentice.rewards.features import FeatureReward, env_features

        phi = env_features(features)
        kwargs["wrappers"] = [functools.partial(FeatureReward, features=phi)]
        kwargs.setdefault("vectorization_mode", "sync")
        infos = True
    venv = make_vec(env, n_envs, **kwargs)
    try:
        policy = resolve_expert(
            expert, venv.single_observation_space, venv.single_action_space, seed=seed
        )
        trajs = collect(
            policy,
            venv,
            n_episodes=episodes,
            seed=seed,
            deterministic=deterministic,
            record_infos=infos,
            progress=not quiet,
        )
        dataset = Dataset.from_trajectories(
            trajs,
            env=venv,
            env_id=env,
            expert=expert,
            algorithm=f"apprentice demos collect ({expert})",
            description=description,
            author=author,
        )
    finally:
        venv.close()
    path = save_dataset(dataset, out, overwrite=overwrite)
    stats = dataset.return_stats() or {}
    console.print(
        f"saved {len(dataset)} episodes ({dataset.n_steps} steps, mean return "
        f"{stats.get('mean', float('nan')):.2f}) to {path}"
    )
    _write_json(
        {"path": str(path), "episodes": len(dataset), "steps": dataset.n_steps, "returns": stats},
        json_out,
    )


@demos_app.command("check")
def demos_check(
    dataset: Annotated[str, typer.Argument(help="Dataset folder or Minari id.")],
    json_out: JsonOut = None,
) -> None:
    """Report every problem in a dataset; exit 2 if there is any."""
    _check_json(json_out)
    from apprentice.data import check_dataset

    problems = check_dataset(dataset)
    _write_json([vars(p) for p in problems], json_out)
    if not problems:
        console.print(f"{dataset}: ok")
        return
    for problem in problems:
        err_console.print(f"{dataset}: {problem}", highlight=False, markup=False, soft_wrap=True)
    err_console.print(f"{dataset}: {len(problems)} problem(s)")
    raise typer.Exit(2)


@demos_app.command("info")
def demos_info(
    dataset: Annotated[str, typer.Argument(help="Dataset folder or Minari id.")],
    json_out: JsonOut = None,
) -> None:
    """Print a summary table of a dataset."""
    _check_json(json_out)
    from apprentice.data import dataset_path, load_dataset
    from apprentice.eval.report import table

    data = load_dataset(dataset)
    meta = data.metadata
    lengths = [len(t) for t in data] or [0]
    stats = data.return_stats() or {}
    rows: list[dict[str, Any]] = [
        {"key": "path", "value": str(dataset_path(dataset))},
        {"key": "dataset id", "value": meta.dataset_id},
        {"key": "environment", "value": meta.env_id},
        {"key": "expert", "value": meta.expert},
        {"key": "algorithm", "value": meta.algorithm},
        {"key": "description", "value": meta.description},
        {"key": "author", "value": meta.author},
        {"key": "observation space", "value": str(meta.observation_space)},
        {"key": "action space", "value": str(meta.action_space)},
        {"key": "episodes", "value": len(data)},
        {"key": "steps", "value": data.n_steps},
        {
            "key": "episode length (min/mean/max)",
            "value": f"{min(lengths)} / {sum(lengths) / len(lengths):.1f} / {max(lengths)}",
        },
        {
            "key": "terminated / truncated",
            "value": f"{sum(t.terminated for t in data)} / {sum(t.truncated for t in data)}",
        },
    ]
    if stats:
        rows.append(
            {"key": "return (mean ± std)", "value": f"{stats['mean']:.2f} ± {stats['std']:.2f}"}
        )
        rows.append(
            {
                "key": "return (min/median/max)",
                "value": f"{stats['min']:.2f} / {stats['median']:.2f} / {stats['max']:.2f}",
            }
        )
    console.print(table(rows, title=f"dataset {dataset}"))
    _write_json({r["key"]: r["value"] for r in rows}, json_out)


@demos_app.command("import")
def demos_import(
    file: Annotated[
        Path, typer.Argument(help="An ExpertDataset .npz (obs, actions, rewards, ...).")
    ],
    env: Annotated[str, typer.Option(help="Environment id giving the spaces, e.g. CartPole-v1.")],
    out: Annotated[str, typer.Option(help="Dataset folder, or a Minari id `name-v0`.")],
    expert: Annotated[str | None, typer.Option(help="Who demonstrated (free text).")] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace a dataset already at --out.")] = False,
) -> None:
    """Import a stable-baselines ExpertDataset .npz as a Minari dataset."""
    from apprentice.data import import_npz, save_dataset

    _spaces(env)  # an unknown env id fails here, before reading the file
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        dataset = import_npz(file, env=env, expert=expert)
    for w in caught:
        err_console.print(f"note: {w.message}", highlight=False, markup=False, soft_wrap=True)
    path = save_dataset(dataset, out, overwrite=overwrite)
    console.print(f"imported {len(dataset)} episodes ({dataset.n_steps} steps) to {path}")


@demos_app.command("export")
def demos_export(
    dataset: Annotated[str, typer.Argument(help="Dataset folder or Minari id.")],
    out: Annotated[Path, typer.Option(help="The .npz file to write.")],
    overwrite: Annotated[bool, typer.Option(help="Replace a file already at --out.")] = False,
) -> None:
    """Export a dataset in stable-baselines' ExpertDataset .npz layout."""
    from apprentice.data import export_npz, load_dataset

    path = export_npz(load_dataset(dataset), out, overwrite=overwrite)
    console.print(f"wrote {path}")


@demos_app.command("filter")
def demos_filter(
    dataset: Annotated[str, typer.Argument(help="Dataset folder or Minari id.")],
    out: Annotated[str, typer.Option(help="Dataset folder, or a Minari id `name-v0`.")],
    won: Annotated[
        bool, typer.Option(help="Keep episodes whose last step's info says won (games).")
    ] = False,
    min_return: Annotated[
        float | None, typer.Option(help="Keep episodes whose return is at least this.")
    ] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace a dataset already at --out.")] = False,
) -> None:
    """Keep the successful episodes of a dataset (won games, or a minimum return)."""
    from apprentice.data import load_dataset, save_dataset

    if not won and min_return is None:
        raise UserError("demos filter: say what to keep, --won and/or --min-return R")
    data = load_dataset(dataset)
    if won and any(t.infos is None or "won" not in (t.infos[-1] if t.infos else {}) for t in data):
        raise UserError(
            f"{dataset}: some episodes have no `won` in their last info (record games with "
            "`apprentice play` or `demos collect --infos`); use --min-return instead"
        )
    if min_return is not None and any(t.rewards is None for t in data):
        raise UserError(f"{dataset}: some episodes have no rewards; --min-return cannot judge them")

    def keep(t: Any) -> bool:
        if won and not t.infos[-1]["won"]:
            return False
        return min_return is None or float(t.rewards.sum()) >= min_return

    kept = data.filter(keep)
    if not len(kept):
        raise UserError(f"{dataset}: no episode of {len(data)} passes the filter; nothing written")
    path = save_dataset(kept, out, overwrite=overwrite)
    console.print(f"kept {len(kept)} of {len(data)} episodes ({kept.n_steps} steps) in {path}")


app.add_typer(demos_app, name="demos")

expert_app = typer.Typer(
    help="Experts: train an RL expert (PPO, TRPO, A2C, ACKTR, DQN) into a policy folder.",
    no_args_is_help=True,
)


@expert_app.command("train")
def expert_train(
    env: Annotated[str, typer.Argument(help="Gymnasium environment id, e.g. CartPole-v1.")],
    out: Annotated[Path, typer.Option(help="Folder for policy/, checkpoint/, runs/, train.json.")],
    algo: Annotated[
        str | None, typer.Option(help="ppo, trpo, a2c, acktr or dqn [default: ppo].")
    ] = None,
    steps: Annotated[
        int | None, typer.Option(min=1, help="Environment steps to train for [default: 100000].")
    ] = None,
    set_: Overrides = None,
    seed: RunSeed = None,
    resume: Annotated[
        bool, typer.Option(help="Finish the interrupted run whose checkpoint is in --out.")
    ] = False,
    overwrite: Annotated[
        bool, typer.Option(help="Replace a run already in --out (removed when training starts).")
    ] = False,
    checkpoint_every: Annotated[
        int, typer.Option(min=1, help="Save a resumable checkpoint every this many steps.")
    ] = 50_000,
    eval_episodes: EvalEpisodes = 20,
    reward: Annotated[
        Path | None,
        typer.Option(
            help="A learned reward folder (a gail/airl run's reward/) to train on instead of "
            "the env's reward; the evaluation still reports the env's return."
        ),
    ] = None,
    json_out: JsonOut = None,
    quiet: Quiet = False,
) -> None:
    """Train an RL expert on the environment's reward (or a learned one); policy in OUT/policy."""
    _check_json(json_out)
    from apprentice.rl.train import train_expert

    try:
        summary = train_expert(
            env,
            out,
            algo=algo,
            steps=steps,
            seed=seed,
            overrides=set_ or (),
            resume=resume,
            overwrite=overwrite,
            checkpoint_every=checkpoint_every,
            eval_episodes=eval_episodes,
            reward=reward,
            progress=not quiet,
        )
    except KeyboardInterrupt:
        if (out / "checkpoint" / "learner.json").is_file():
            err_console.print(
                f"interrupted; the run continues from its last checkpoint with "
                f"`apprentice expert train {env} --out {out} --resume`"
            )
        raise
    ev = summary["eval"]
    console.print(
        f"{summary['algo']} on {env}: {summary['env_steps']} steps in {summary['train_s']:.1f} s "
        f"({summary['steps_per_second']:.0f} steps/s); mean return {ev['mean_return']:.2f} "
        f"± {ev['std_return']:.2f} over {ev['episodes']} episodes; policy in {summary['policy']}"
    )
    _write_json(summary, json_out)


@expert_app.command("config")
def expert_config(
    algo: Annotated[str, typer.Argument(help="ppo, trpo, a2c, acktr or dqn.")],
) -> None:
    """List an algorithm's config fields with their defaults (set them with --set)."""
    from apprentice.rl.train import describe_config

    _print_fields(f"{algo} config", describe_config(algo))


app.add_typer(expert_app, name="expert")


train_app = typer.Typer(
    help="Learn a policy from demonstrations: bc, dagger (data aggregation), smile (policy "
    "aggregation), gail and airl (adversarial, with a learned reward); or the reward behind "
    "them (IRL): maxent, deep-maxent, feature-maxent, gcl, apprenticeship, neat-irl. "
    "`apprentice train config "
    "ALGO` lists an algorithm's settings.",
    no_args_is_help=True,
)

_TRAIN_HELP = {
    "bc": "Behaviour cloning: supervised learning of the demonstrated actions.",
    "dagger": "DAgger: the learner drives, the expert labels the states it visits, all data is "
    "aggregated and the policy retrained each round.",
    "smile": "Policy aggregation (SMILe): each round's policy is trained on that round's labels "
    "and blended into a mixture with the previous ones.",
    "gail": "GAIL: an RL learner (PPO by default) trained on a discriminator's judgement of its "
    "transitions against the demonstrations; the reward lands in OUT/reward.",
    "airl": "AIRL: adversarial inverse RL; its reward g(s) lands in OUT/reward, ready for "
    "`apprentice expert train ENV --reward OUT/reward`.",
    "maxent": "MaxEnt IRL (Ziebart 2008) on a world with known dynamics (apprentice/GridWorld-v0, "
    "apprentice/ObjectWorld-v0): a reward linear in the state features; EVD, reward and value "
    "maps in OUT.",
    "deep-maxent": "Deep MaxEnt IRL (Wulfmeier 2015): MaxEnt IRL with an MLP reward over the "
    "state's features, coordinates or index (--set inputs=coords).",
    "apprenticeship": "Apprenticeship learning (Abbeel & Ng 2004): match the demonstrations' "
    "feature expectations (projection or --set method=max-margin); exact on grid worlds, with "
    "an RL learner elsewhere (the features are the observation, as apprentice/SensorCar-v0's).",
    "neat-irl": "NEAT-IRL (Budhraja & Oates 2016): evolve (neat-python) a network from state "
    "features to state values whose greedy policy agrees with the demonstrations; its reward "
    "is the Bellman inversion of those values.",
    "feature-maxent": "Feature-based MaxEnt IRL with an RL learner (PPO) in the loop: a reward "
    "linear in features the simulator reports (--set features=driving: highway-env's speed, "
    "lane, headway, crashed); record the demonstrations with `demos collect --features driving`. "
    "The reward lands in OUT/reward, ready for `apprentice expert train ENV --reward OUT/reward`.",
    "gcl": "Guided cost learning (Finn 2016): sample-based MaxEnt IRL with an RL learner (PPO) "
    "in the loop, for tasks with unknown dynamics such as CartPole-v1.",
}


def _train_command(algo: str) -> Any:
    def command(
        out: Annotated[
            Path, typer.Option(help="Folder for policy/, runs/, train.json (and rounds/).")
        ],
        env: Annotated[
            str | None, typer.Argument(help="Gymnasium environment id, e.g. CartPole-v1.")
        ] = None,
        demos: Annotated[
            str | None, typer.Option(help="Dataset folder or Minari id of the demonstrations.")
        ] = None,
        expert: Annotated[
            str | None,
            typer.Option(
                help="Policy folder, scripted:NAME or human: labels the rounds of dagger/smile "
                "(default: the expert the dataset names) and sets the normalized score."
            ),
        ] = None,
        set_: Overrides = None,
        preset: Annotated[
            str | None,
            typer.Option(
                help="Settings made for a task, applied before --set: lane-following "
                "(bc, dagger, gail on camera images)."
            ),
        ] = None,
        seed: RunSeed = None,
        resume: Annotated[
            bool, typer.Option(help="Continue the interrupted dagger/smile run in --out.")
        ] = False,
        overwrite: Annotated[bool, typer.Option(help="Replace a run already in --out.")] = False,
        eval_episodes: Annotated[
            int | None,
            typer.Option(
                min=1,
                help="Episodes of the final evaluation [default: 20; on --resume, the run's].",
            ),
        ] = None,
        steps: Annotated[
            int | None,
            typer.Option(
                min=1,
                help="gail/airl/gcl: generator env steps [default: 300000]; set its learner "
                "with --set learner.FIELD=V.",
            ),
        ] = None,
        json_out: JsonOut = None,
        quiet: Quiet = False,
    ) -> None:
        _check_json(json_out)
        from apprentice.il.train import train_imitation

        summary = train_imitation(
            algo,
            env,
            out,
            demos=demos,
            expert=expert,
            overrides=set_ or (),
            seed=seed,
            resume=resume,
            overwrite=overwrite,
            eval_episodes=eval_episodes,
            steps=steps,
            preset=preset,
            progress=not quiet,
        )
        ev = summary["eval"]
        norm = "" if ev["normalized"] is None else f", normalized {ev['normalized']:.3f}"
        rounds = summary.get("rounds")
        if rounds:
            what = f"{len(rounds) - 1} rounds, {summary['env_steps']} env steps"
        elif "bc" in summary:
            what = f"{summary['bc']['epochs']} epochs"
        elif "evd" in summary:
            share = summary["evd"] / summary["optimal_value"] if summary["optimal_value"] else 0
            what = (
                f"{summary['iterations']} iterations, EVD {summary['evd']:.3f} "
                f"({share:.1%} of the optimal value), reward in {summary['reward']}"
            )
        elif "best_fitness" in summary:
            agree = summary.get("expert_agreement")
            what = (
                f"{summary['iterations']} generations, fitness {summary['fitness']:.3f}"
                + ("" if agree is None else f", agrees with the expert on {agree:.0%} of states")
                + f", reward in {summary['reward']}"
            )
        elif "margins" in summary:
            what = (
                f"{summary['iterations']} iterations, margin {summary['margins'][-1]:.4f}, "
                f"||mu - mu_E|| {summary['mixture_distance']:.4f}, reward in {summary['reward']}"
            )
        else:
            what = f"{summary['env_steps']} env steps, reward in {summary['reward']}"
        console.print(
            f"{algo} on {summary['env_id']}: {summary['demos']['steps']} demonstrated steps, "
            f"{what}, {summary['train_s']:.1f} s; mean return {ev['mean_return']:.2f} "
            f"± {ev['std_return']:.2f} over {ev['episodes']} episodes{norm}; "
            f"policy in {summary['policy']}"
        )
        _write_json(summary, json_out)

    command.__doc__ = _TRAIN_HELP[algo]
    return command


for _algo in (
    "bc",
    "dagger",
    "smile",
    "gail",
    "airl",
    "gcl",
    "maxent",
    "deep-maxent",
    "feature-maxent",
    "apprenticeship",
    "neat-irl",
):
    train_app.command(_algo)(_train_command(_algo))


@train_app.command("config")
def train_config(
    algo: Annotated[
        str,
        typer.Argument(
            help="bc, dagger, smile, gail, airl, gcl, maxent, deep-maxent, feature-maxent, "
            "apprenticeship or neat-irl."
        ),
    ],
) -> None:
    """List an algorithm's config fields with their defaults (set them with --set)."""
    from apprentice.il.train import config_class
    from apprentice.rl.train import describe_fields

    _print_fields(f"{algo} config", describe_fields(config_class(algo)))


def _print_fields(title: str, rows: list[tuple[str, str, str]]) -> None:
    from rich.table import Table

    table = Table(title=title)
    for column in ("field", "default", "meaning"):
        table.add_column(column)
    for name, default, doc in rows:
        table.add_row(name, default, doc)
    console.print(table)


app.add_typer(train_app, name="train")


@app.command("eval")
def eval_cmd(
    policy: Annotated[str, typer.Argument(help="Policy folder, `random` or `scripted:NAME`.")],
    env: Annotated[str, typer.Argument(help="Gymnasium environment id.")],
    episodes: Annotated[int, typer.Option(min=1, help="Number of evaluation episodes.")] = 100,
    n_envs: Annotated[
        int, typer.Option("--envs", min=1, help="Environment copies stepped together.")
    ] = 8,
    seed: Seed = 0,
    deterministic: Annotated[bool, typer.Option(help="Take the most likely action.")] = False,
    expert: Annotated[
        str | None,
        typer.Option(help="Measure random and this expert's returns to normalize the score."),
    ] = None,
    random_return: Annotated[
        float | None, typer.Option(help="Reference return of a random policy.")
    ] = None,
    expert_return: Annotated[
        float | None, typer.Option(help="Reference return of the expert.")
    ] = None,
    metrics: Annotated[
        str,
        typer.Option(
            help="returns (returns, lengths, success, normalized score), driving (seed 004's "
            "survival time, distance, lateral deviation and time off road, medians; CarRacing) "
            "or highway (collision rate, mean speed, merge success; highway-env)."
        ),
    ] = "returns",
    plot: Annotated[
        Path | None, typer.Option(help="--metrics driving: draw the driven paths (PNG) here.")
    ] = None,
    render: Annotated[
        Path | None, typer.Option(help="Also write one episode as an animated GIF here.")
    ] = None,
    env_set: EnvOptions = None,
    json_out: JsonOut = None,
    quiet: Quiet = False,
) -> None:
    """Evaluate a policy: returns, lengths, success rate, expert-normalized score."""
    _check_json(json_out)
    if metrics not in ("returns", "driving", "highway"):
        raise UserError(f"--metrics: {metrics!r} is not one of returns, driving, highway")
    if plot is not None and metrics != "driving":
        raise UserError("--plot draws driven paths: give it with --metrics driving")
    if render is not None and render.suffix.lower() != ".gif":
        raise UserError(f"--render {render}: the episode is written as a GIF; end the path in .gif")
    kwargs = _env_kwargs(env_set)
    if metrics == "highway":
        _eval_highway(policy, env, episodes, n_envs, seed, deterministic, kwargs, json_out, quiet)
        if render is not None:
            _render(policy, env, render, seed, deterministic, kwargs)
        return
    if metrics == "driving":
        _eval_driving(
            policy, env, episodes, n_envs, seed, deterministic, plot, kwargs, json_out, quiet
        )
        if render is not None:
            _render(policy, env, render, seed, deterministic, kwargs)
        return
    from apprentice.envs import make_vec
    from apprentice.eval import References, evaluate
    from apprentice.eval.report import table
    from apprentice.experts import resolve_expert
    from apprentice.nn import RandomPolicy

    if (random_return is None) != (expert_return is None):
        raise UserError("give both --random-return and --expert-return, or neither")
    if expert is not None and random_return is not None:
        raise UserError("give --expert or the two reference returns, not both")
    venv = make_vec(env, n_envs, **kwargs)
    try:
        obs_space, act_space = venv.single_observation_space, venv.single_action_space
        target = resolve_expert(policy, obs_space, act_space, seed=seed)
        refs = None
        if random_return is not None and expert_return is not None:
            refs = References(random=random_return, expert=expert_return)
        elif expert is not None:
            expert_policy = resolve_expert(expert, obs_space, act_space, seed=seed)
            r = evaluate(RandomPolicy(obs_space, act_space, seed=seed), venv, episodes, seed=seed)
            e = evaluate(expert_policy, venv, episodes, seed=seed, deterministic=deterministic)
            refs = References(random=r.mean_return, expert=e.mean_return)
        result = evaluate(
            target,
            venv,
            episodes,
            seed=seed,
            deterministic=deterministic,
            references=refs,
            progress=not quiet,
        )
    finally:
        venv.close()
    row: dict[str, Any] = {
        "policy": policy,
        "env": env,
        "episodes": result.n_episodes,
        "mean_return": result.mean_return,
        "std_return": result.std_return,
        "median_return": result.median_return,
        "mean_length": result.mean_length,
        "success_rate": result.success_rate,
        "normalized": result.normalized,
    }
    console.print(table([{"metric": k, "value": v} for k, v in row.items()], title="evaluation"))
    data = {
        **result.to_dict(),
        "policy": policy,
        "env": env,
        "references": None if refs is None else vars(refs),
    }
    _write_json(data, json_out)
    if render is not None:
        _render(policy, env, render, seed, deterministic, kwargs)


def _policy_for(policy: str, env: str, seed: int, kwargs: dict[str, Any]) -> Any:
    """The policy ``policy`` names, checked against the spaces of ``env`` made with ``kwargs``."""
    from apprentice.envs import make
    from apprentice.experts import resolve_expert

    with make(env, **kwargs) as probe:
        obs_space, act_space = probe.observation_space, probe.action_space
    return resolve_expert(policy, obs_space, act_space, seed=seed)


def _eval_driving(
    policy: str,
    env: str,
    episodes: int,
    n_envs: int,
    seed: int,
    deterministic: bool,
    plot: Path | None,
    kwargs: dict[str, Any],
    json_out: Path | None,
    quiet: bool,
) -> None:
    """``apprentice eval --metrics driving``: seed 004's four metrics per episode and medians."""
    from apprentice.eval.driving import drive, summarize_driving
    from apprentice.eval.report import table

    target = _policy_for(policy, env, seed, kwargs)
    driven = drive(
        target,
        env,
        episodes,
        n_envs=n_envs,
        seed=seed,
        deterministic=deterministic,
        progress=not quiet,
        **kwargs,
    )
    rows = [
        {"episode": i, "track": e.track_seed, **e.metrics.to_dict()} for i, e in enumerate(driven)
    ]
    median = summarize_driving([e.metrics for e in driven]).to_dict()
    console.print(table([*rows, {"episode": "median", "track": "", **median}], title="driving"))
    if plot is not None:
        from apprentice.eval.plots import driven_paths

        console.print(f"paths drawn in {driven_paths(driven, plot, title=policy)}")
    _write_json({"policy": policy, "env": env, "median": median, "episodes": rows}, json_out)


def _eval_highway(
    policy: str,
    env: str,
    episodes: int,
    n_envs: int,
    seed: int,
    deterministic: bool,
    kwargs: dict[str, Any],
    json_out: Path | None,
    quiet: bool,
) -> None:
    """``apprentice eval --metrics highway``: collisions, speed and merge success over episodes."""
    from apprentice.eval.highway import drive_highway, summarize_highway
    from apprentice.eval.report import table

    target = _policy_for(policy, env, seed, kwargs)
    episodes_ = drive_highway(
        target,
        env,
        episodes,
        n_envs=n_envs,
        seed=seed,
        deterministic=deterministic,
        progress=not quiet,
        **kwargs,
    )
    summary = summarize_highway(episodes_).to_dict()
    console.print(table([{"metric": k, "value": v} for k, v in summary.items()], title="highway"))
    _write_json(
        {
            "policy": policy,
            "env": env,
            "summary": summary,
            "episodes": [e.to_dict() for e in episodes_],
        },
        json_out,
    )


def _render(
    policy: str, env: str, path: Path, seed: int, deterministic: bool, kwargs: dict[str, Any]
) -> None:
    """``--render``: one episode of the policy as a GIF."""
    from apprentice.eval.driving import render_episode

    target = _policy_for(policy, env, seed, kwargs)
    render_episode(target, env, path, seed=seed, deterministic=deterministic, **kwargs)
    console.print(f"episode rendered to {path}")


@app.command("play")
def play_cmd(
    env: Annotated[str, typer.Argument(help="Environment id, e.g. apprentice/PursuitEvasion-v0.")],
    record: Annotated[
        str | None,
        typer.Option(help="Dataset to append each finished episode to (continued if it exists)."),
    ] = None,
    episodes: Annotated[
        int | None, typer.Option(min=1, help="Stop after this many episodes (default: until Esc).")
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Seed of the first episode.")] = None,
) -> None:
    """Play ENV at the keyboard (arrow keys); every finished episode is saved as it ends.

    Esc, q, closing the window or Ctrl-C stops; only the episode in progress is lost.
    """
    from apprentice.experts.play import KEYMAPS, play

    keymap = KEYMAPS.get(env)
    if keymap is not None:
        console.print(f"{env}: {keymap.help}; Esc or q stops")

    def ended(index: int, trajectory: Any) -> None:
        info = trajectory.infos[-1] if trajectory.infos else {}
        won = info.get("won")
        outcome = "ended" if won is None else ("won" if won else "lost")
        where = f", saved to {record}" if record is not None else ""
        console.print(
            f"episode {index + 1}: {outcome}, return {float(trajectory.rewards.sum()):.2f}, "
            f"{len(trajectory)} steps{where}"
        )

    done = play(env, record=record, episodes=episodes, seed=seed, on_episode=ended)
    if record is not None:
        console.print(f"{len(done)} episodes recorded this session into {record}")


_EXITS = tuple(e for e in (getattr(click_exceptions, "Exit", None), typer.Exit) if e is not None)


def _fail(message: str) -> None:
    err_console.print(
        f"apprentice: error: {message}", highlight=False, markup=False, soft_wrap=True
    )
    sys.exit(2)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``apprentice`` console script."""
    # One torch thread unless the user says otherwise: the networks here are small, one thread
    # runs them fastest, and two threads per process slow to a crawl when another process keeps
    # a core busy (60x on the quickstart's evaluations, measured on this project's 2-core
    # machine). Learners with a ``threads`` field still set their own count.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    command = typer.main.get_command(app)
    try:
        code = command.main(args=argv, prog_name="apprentice", standalone_mode=False)
    except _EXITS as exc:
        sys.exit(exc.exit_code)
    except click_exceptions.UsageError as exc:
        if type(exc).__name__ == "NoArgsIsHelpError" and exc.ctx is not None:
            text = exc.ctx.get_help()  # typer's rich help prints itself and returns ""
            if text:
                console.print(text)
            sys.exit(0)
        ctx = exc.ctx
        where = ctx.command_path if ctx is not None else "apprentice"
        _fail(f"{exc.format_message()} (see `{where} --help`)")
    except (typer.Abort, KeyboardInterrupt):
        err_console.print("aborted")
        sys.exit(130)
    except UserError as exc:
        _fail(str(exc))
    except OSError as exc:  # a path the user gave: missing folder, a file where a folder goes...
        where = f"{exc.filename}: " if exc.filename else ""
        _fail(f"{where}{exc.strerror or exc}; check the path")
    sys.exit(code if isinstance(code, int) else 0)
