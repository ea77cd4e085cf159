"""Training an imitation learner into a folder: what ``apprentice train ALGO`` calls.

The folder ``out`` holds::

    out/policy/      the learned policy (load_policy; a mixture for smile)
    out/reward/      gail, airl and IRL: the learned reward (load_reward; expert train --reward)
    out/reward.png   grid worlds: true and learned reward, value map with the policy's arrows
    out/curve.png    IRL: EVD (MaxEnt), margin (apprenticeship), fitness (NEAT) or feature gap
                     (feature MaxEnt) per iteration
    out/rounds/      dagger and smile: every round's labeled data and policy (for --resume)
    out/runs/        TensorBoard events (BC losses per epoch, figures per round)
    out/args.json    the command's arguments, so that --resume needs only --out
    out/train.json   config, data, wall time, per-round figures and the final evaluation
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from apprentice._fs import write_atomic
from apprentice.errors import DataError, UserError

RUN_ENTRIES = {
    "policy",
    "reward",
    "rounds",
    "runs",
    "args.json",
    "train.json",
    "reward.png",
    "curve.png",
}
"""What ``train_imitation`` writes into a run folder."""


ADVERSARIAL = ("gail", "airl", "gcl")
"""Algorithms with an RL learner in the loop (``--steps``, ``--set learner.FIELD=V``)."""
ADVERSARIAL_STEPS = 300_000

_IMAGE_BC = ("learning_rate=1e-3", "batch_size=64", "epochs=15", "patience=3")
PRESETS: dict[str, dict[str, tuple[str, ...]]] = {
    "lane-following": {
        "bc": _IMAGE_BC,
        "dagger": (
            "rounds=3",
            "steps_per_round=4000",
            "n_envs=4",
            *(f"bc.{item}" for item in _IMAGE_BC),
        ),
        "gail": (
            *(f"bc.{item}" for item in _IMAGE_BC),
            "replay_size=8192",
            "disc_batch_size=128",
            "normalize_obs=false",
            "learner.n_envs=4",
            "learner.n_steps=256",
            "learner.learning_rate=1e-4",
            "learner.ent_coef=0",
        ),
    },
}
"""``--preset`` settings, per algorithm, applied before the run's own ``--set`` items.

``lane-following`` is ``benchmarks/lane_following.py``'s: BC on ~10k camera frames (seed 004's
recipe with a larger step: 1e-3, batch 64, 15 epochs, patience 3), DAgger's rounds, and GAIL
warm-started by that BC with a replay buffer and a gentle PPO generator on 4 CarRacing copies.
It leaves the network to ``auto`` (the Nature CNN), which drove RGB images best there; seed
004's ``small-cnn`` drove the thresholded ones as well (``--set network=small-cnn``).
"""
"""Generator env steps of a gail, airl or gcl run when ``--steps`` is not given."""


def config_class(algo: str) -> type[Any]:
    """The config class of an imitation algorithm."""
    from apprentice.il import AIRLConfig, BCConfig, DAggerConfig, GAILConfig, SMILeConfig
    from apprentice.irl import (
        ApprenticeshipConfig,
        DeepMaxEntConfig,
        FeatureMaxEntConfig,
        GCLConfig,
        MaxEntConfig,
    )
    from apprentice.irl.neat_irl import NEATIRLConfig

    classes: dict[str, type[Any]] = {
        "bc": BCConfig,
        "dagger": DAggerConfig,
        "smile": SMILeConfig,
        "gail": GAILConfig,
        "airl": AIRLConfig,
        "gcl": GCLConfig,
        "maxent": MaxEntConfig,
        "deep-maxent": DeepMaxEntConfig,
        "apprenticeship": ApprenticeshipConfig,
        "neat-irl": NEATIRLConfig,
        "feature-maxent": FeatureMaxEntConfig,
    }
    if algo not in classes:
        raise UserError(f"unknown imitation algorithm {algo!r}; choose one of {', '.join(classes)}")
    return classes[algo]


def train_imitation(
    algo: str,
    env_id: str | None,
    out: str | Path,
    *,
    demos: str | None = None,
    expert: str | None = None,
    overrides: Sequence[str] = (),
    seed: int | None = None,
    resume: bool = False,
    overwrite: bool = False,
    eval_episodes: int | None = None,
    steps: int | None = None,
    preset: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Train ``algo`` on ``demos`` in ``env_id`` into ``out``; return what ``train.json`` holds.

    ``expert`` labels DAgger's and SMILe's rounds (default: the expert the dataset names) and
    sets the normalized score's reference; BC runs without one, and GAIL and AIRL use it only
    for that reference. ``steps`` is GAIL's and AIRL's generator env steps (default
    :data:`ADVERSARIAL_STEPS`); ``overrides`` ``learner.FIELD=V`` set their generator's config. With ``resume``, an interrupted
    dagger or smile run in ``out`` continues after its last finished round, with the arguments
    saved in ``out/args.json`` (arguments given again must be the same). ``eval_episodes``
    defaults to 20 (on resume, to the run's own). ``preset`` names :data:`PRESETS` settings,
    which ``overrides`` can change. Every check runs before anything in ``out``
    is written or removed, so a mistake never costs a saved run.
    """
    from apprentice.data import load_dataset
    from apprentice.experts import resolve_expert
    from apprentice.rl.train import parse_overrides

    cls = config_class(algo)
    folder = Path(out)
    if eval_episodes is not None and eval_episodes < 1:
        raise UserError("--eval-episodes must be at least 1")
    adversarial = algo in ADVERSARIAL
    if steps is not None and (not adversarial or steps < 1):
        raise UserError("--steps is the env steps of gail, airl and gcl runs, at least 1")
    if resume and overwrite:
        raise UserError("give --resume (continue the run in --out) or --overwrite (replace it)")
    given = {
        "algo": algo,
        "env": env_id,
        "demos": _absolute(demos),
        "expert": expert,
        "set": list(overrides),
        "preset": preset,
        "seed": seed,
        "eval_episodes": eval_episodes,
        "steps": steps,
    }
    args = _arguments(folder, given, resume=resume, overwrite=overwrite)
    if args["demos"] is None:
        raise UserError("--demos is required: the dataset of demonstrations to learn from")
    if args["env"] is None:
        raise UserError(
            "give the environment id, e.g. `apprentice train bc CartPole-v1 --demos ...`"
        )
    items = list(args["set"])  # the preset's settings first, so that --set changes them
    if args.get("preset") is not None:
        chosen = PRESETS.get(args["preset"])
        if chosen is None or algo not in chosen:
            known = [f"{name} ({', '.join(v)})" for name, v in PRESETS.items()]
            raise UserError(
                f"--preset {args['preset']!r}: none for {algo}; presets: {'; '.join(known)}"
            )
        items = [*chosen[algo], *items]
    own = [i for i in items if not i.strip().startswith("learner.")]
    try:
        config = cls(**parse_overrides(cls, own))
    except TypeError as exc:
        raise UserError(f"--set: {exc}") from exc
    if not adversarial and len(own) < len(items):
        raise UserError(f"--set learner.*: {algo} has no RL learner; it is for gail, airl and gcl")
    dataset = load_dataset(args["demos"])
    if algo == "feature-maxent":
        from apprentice.rewards.features import feature_counts

        feature_counts(dataset, 1.0)  # the demonstrations must carry their features
    learner = None
    if adversarial:
        obs_space = dataset.metadata.observation_space
        learner = _generator(config, items, int(args["seed"]), obs_space)
    expert_spec = args["expert"] or (dataset.metadata.expert if algo != "bc" else None)
    if algo in ("dagger", "smile") and not expert_spec:
        raise UserError(
            f"{algo} asks an expert to label the states the learner visits: give --expert "
            "(a policy folder, scripted:NAME or human); the dataset names none"
        )
    if expert_spec == "human":
        if getattr(config, "n_envs", 1) != 1:
            config = dataclasses.replace(config, n_envs=1)  # a person labels one game at a time
        progress = False  # a live progress bar would overwrite the questions at the terminal
    _check(args["env"], dataset, config if algo == "bc" else getattr(config, "bc", None))
    from apprentice.irl.run import TABULAR

    if algo in TABULAR:
        from apprentice.envs import make
        from apprentice.envs.tabular import tabular_mdp

        with make(args["env"]) as env:
            tabular_mdp(env)
    if expert_spec == "human" and adversarial:
        expert_spec = None  # a person's demonstrations; no expert to score against
    meta = dataset.metadata
    labeler = None
    if expert_spec is not None:
        labeler = resolve_expert(
            expert_spec, meta.observation_space, meta.action_space, seed=int(args["seed"])
        )
    if expert_spec == "human" and algo != "bc":
        sys.stderr.write(
            f"{algo}: you will be asked for the action in {config.steps_per_round} states in "
            f"each of {config.rounds} rounds (--set steps_per_round=N to change); q stops, "
            "and --resume continues after the last finished round\n"
        )
    if args["eval_episodes"] is None:
        args["eval_episodes"] = 20
    if not resume:  # every mistake above is found before the folder is touched
        _clear(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(folder / "args.json", json.dumps(args, indent=2) + "\n")
    summary = _run(
        algo, config, args, dataset, labeler, learner, folder, int(args["eval_episodes"]), progress
    )
    summary["expert"] = expert_spec
    write_atomic(folder / "train.json", json.dumps(summary, indent=2, default=str) + "\n")
    return summary


def _absolute(demos: str | None) -> str | None:
    """A dataset folder as an absolute path (so --resume works from anywhere); ids unchanged."""
    if demos is not None and Path(demos).exists():
        return str(Path(demos).resolve())
    return demos


def _generator(config: Any, overrides: Sequence[str], seed: int, obs_space: Any) -> Any:
    """GAIL's or AIRL's generator, its config changed by the ``learner.FIELD=V`` overrides."""
    from apprentice.il.adversarial import build_generator
    from apprentice.rl.train import parse_overrides

    learner = build_generator(config, seed, obs_space)
    items = [i.strip()[len("learner.") :] for i in overrides if i.strip().startswith("learner.")]
    if items:
        cls = type(learner.config)
        try:
            fields = parse_overrides(cls, items, "learner.")
            learner.config = dataclasses.replace(learner.config, **fields)
        except TypeError as exc:
            raise UserError(f"--set learner.*: {exc}") from exc
    return learner


def _check(env_id: str, dataset: Any, bc_config: Any) -> None:
    """Errors the run would hit later: the env, the dataset and the BC settings disagree."""
    from apprentice.il.bc import resolve_loss
    from apprentice.nn.networks import named_architecture
    from apprentice.rl.common import check_env_id

    meta = dataset.metadata
    what = f"{env_id} does not match the demonstrations"
    check_env_id(env_id, meta.observation_space, meta.action_space, what)
    if bc_config is not None:
        resolve_loss(bc_config.loss, meta.action_space)
        named_architecture(meta.observation_space, bc_config.network)


def _arguments(
    folder: Path, given: dict[str, Any], *, resume: bool, overwrite: bool
) -> dict[str, Any]:
    """The run's arguments: ``given``, or with ``resume`` those saved in ``folder``."""
    entries = {p.name for p in folder.iterdir()} if folder.is_dir() else set()
    if folder.exists() and not folder.is_dir():
        raise UserError(f"{folder}: is a file; give --out a folder")
    if resume:
        if given["algo"] not in ("dagger", "smile"):
            raise UserError(
                f"--resume continues dagger and smile runs; a {given['algo']} run has no rounds"
            )
        file = folder / "args.json"
        if not file.is_file():
            raise UserError(f"{folder}: no interrupted run to resume (no args.json)")
        if (folder / "train.json").is_file():
            raise UserError(
                f"{folder}: the run there is finished, nothing to resume; pass --overwrite to "
                "train it again"
            )
        try:
            saved: dict[str, Any] = json.loads(file.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DataError(
                f"{file}: unreadable ({exc}); start a new run with --overwrite"
            ) from exc
        for key, value in given.items():
            if value not in (None, []) and value != saved.get(key):
                raise UserError(
                    f"--resume: the run in {folder} was started with {key} {saved.get(key)!r}, "
                    f"not {value!r}; drop the option or start a new run"
                )
        return saved
    if entries and not overwrite:
        raise UserError(
            f"{folder}: already exists; choose another --out, pass --overwrite"
            + (", or --resume to continue the run saved there" if "rounds" in entries else "")
        )
    if entries - RUN_ENTRIES:
        raise UserError(f"{folder}: exists and was not written by apprentice train; not replaced")
    return {**given, "seed": 0 if given["seed"] is None else given["seed"]}


def _clear(folder: Path) -> None:
    """Remove a previous run's entries (``--overwrite``): never leave a mix of two runs."""
    for path in folder.iterdir() if folder.is_dir() else ():
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()


def _run(
    algo: str,
    config: Any,
    args: dict[str, Any],
    dataset: Any,
    expert: Any,
    learner: Any,
    folder: Path,
    eval_episodes: int,
    progress: bool,
) -> dict[str, Any]:
    from apprentice.envs import make_vec
    from apprentice.eval import References, evaluate, normalized_score
    from apprentice.experts.human import KeyboardExpert
    from apprentice.il import BC, airl, dagger, gail, smile
    from apprentice.il.interactive import fingerprint
    from apprentice.irl import gcl
    from apprentice.irl.run import IRL, fit
    from apprentice.nn import RandomPolicy
    from apprentice.runlog import RunLog

    env_id, seed = args["env"], int(args["seed"])
    meta = dataset.metadata
    eval_env = make_vec(env_id, min(8, eval_episodes))
    record: dict[str, Any] = {}
    log_dir = folder / "runs" / time.strftime(f"{algo}-%Y%m%d-%H%M%S")
    start = time.perf_counter()
    try:
        with RunLog(log_dir) as log:
            if algo == "bc":
                bc = BC(meta.observation_space, meta.action_space, config, seed=seed)
                report = bc.fit(dataset, log=log, progress=progress)
                policy: Any = bc.policy
                record["bc"] = report.to_dict()
                env_steps = 0
            elif algo in ADVERSARIAL:
                env = make_vec(env_id, int(getattr(learner.config, "n_envs", 1)))
                try:
                    adv = {"gail": gail, "airl": airl, "gcl": gcl}[algo](
                        env,
                        dataset,
                        int(args.get("steps") or ADVERSARIAL_STEPS),
                        config,
                        learner=learner,
                        seed=seed,
                        log_dir=str(log_dir),
                        progress=progress,
                    )
                finally:
                    env.close()
                policy = adv.policy
                adv.reward.save(folder / "reward", overwrite=(folder / "reward").exists())
                record["learner"] = {"algo": learner.algo, **dataclasses.asdict(learner.config)}
                record["reward"] = str(folder / "reward")
                env_steps = adv.env_steps
            elif algo in IRL:
                run_ = fit(
                    algo, config, env_id, dataset, seed=seed, folder=folder, progress=progress
                )
                policy = run_.policy
                run_.reward.save(folder / "reward", overwrite=(folder / "reward").exists())
                record.update(run_.record)
                record["reward"] = str(folder / "reward")
                env_steps = int(run_.record.get("env_steps", 0))
            else:
                assert expert is not None
                env = make_vec(env_id, config.n_envs)
                try:
                    run = dagger if algo == "dagger" else smile
                    result = run(
                        env,
                        dataset,
                        expert,
                        config,
                        seed=seed,
                        folder=folder / "rounds",
                        log=log,
                        progress=progress,
                    )
                finally:
                    env.close()
                policy = result.policy
                record["rounds"] = list(result.rounds)
                env_steps = result.env_steps
        train_s = time.perf_counter() - start
        policy.save(folder / "policy", overwrite=(folder / "policy").exists())
        learned = evaluate(
            policy, eval_env, eval_episodes, seed=seed + 1, deterministic=True, progress=progress
        )
        refs = None
        if expert is not None and not isinstance(expert, KeyboardExpert):
            space = (eval_env.single_observation_space, eval_env.single_action_space)
            rnd = evaluate(RandomPolicy(*space, seed=seed), eval_env, eval_episodes, seed=seed + 1)
            exp = evaluate(expert, eval_env, eval_episodes, seed=seed + 1, deterministic=True)
            if exp.mean_return != rnd.mean_return:
                refs = References(random=rnd.mean_return, expert=exp.mean_return)
    finally:
        eval_env.close()
    return {
        "algo": algo,
        "env_id": env_id,
        "demos": {"path": str(args["demos"]), **fingerprint(dataset)},
        "seed": seed,
        "config": dataclasses.asdict(config),
        "train_s": train_s,
        "env_steps": env_steps,
        **record,
        "eval": {
            "episodes": learned.n_episodes,
            "mean_return": learned.mean_return,
            "std_return": learned.std_return,
            "normalized": None if refs is None else normalized_score(learned.mean_return, refs),
            "references": None if refs is None else dataclasses.asdict(refs),
            "deterministic": True,
        },
        "policy": str(folder / "policy"),
        "log_dir": str(log_dir),
    }
