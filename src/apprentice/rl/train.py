"""Training an expert into a folder: what ``apprentice expert train`` calls.

The folder ``out`` holds::

    out/policy/      the trained policy (load_policy, or --expert out in demos collect)
    out/checkpoint/  the learner (load_learner), rewritten every checkpoint_every steps
    out/runs/        TensorBoard events
    out/train.json   config, steps, wall time and the final evaluation
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import shutil
import time
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from apprentice.errors import UserError
from apprentice.rl.learner import LEARNERS, Learner, load_learner

DEFAULT_STEPS = 100_000


def learner_class(algo: str) -> type[Learner]:
    """The learner class for an algorithm name."""
    import apprentice.rl  # noqa: F401 - registers every algorithm

    if algo not in LEARNERS:
        raise UserError(f"unknown algorithm {algo!r}; choose one of {', '.join(sorted(LEARNERS))}")
    return LEARNERS[algo]


def parse_overrides(
    config_class: type[Any], items: Sequence[str], prefix: str = ""
) -> dict[str, Any]:
    """``["field=value", ...]`` -> typed keyword arguments for ``config_class``.

    A field that is itself a config is set by a dotted name, ``bc.learning_rate=1e-4``; its
    keyword argument is then a whole config with that field changed (for an optional config
    that defaults to None, such as GAIL's ``bc``, one built from its defaults: setting a field
    switches it on).
    """
    hints = typing.get_type_hints(config_class)
    names = {f.name for f in dataclasses.fields(config_class)}
    out: dict[str, Any] = {}
    nested: dict[str, list[str]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip().replace("-", "_")
        shown = prefix + item
        if not sep:
            raise UserError(f"--set {shown!r}: write FIELD=VALUE, e.g. --set learning_rate=3e-4")
        head, dot, rest = key.partition(".")
        if head not in names or (dot and _config_class(hints[head]) is None):
            raise UserError(
                f"--set {shown!r}: {config_class.__name__} has no field {key!r}; "
                f"fields: {', '.join(sorted(names))}"
            )
        if dot:
            nested.setdefault(head, []).append(f"{rest}={text}")
        else:
            out[key] = _convert(hints[key], text.strip(), shown)
    for head, sub in nested.items():
        sub_class = _config_class(hints[head])
        try:
            out[head] = sub_class(**parse_overrides(sub_class, sub, f"{prefix}{head}."))
        except TypeError as exc:
            raise UserError(f"--set {prefix}{head}.*: {exc}") from exc
    return out


def _config_class(hint: Any) -> Any:
    """The dataclass a field holds (``C`` or ``C | None``), else None."""
    if dataclasses.is_dataclass(hint):
        return hint
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    return args[0] if len(args) == 1 and dataclasses.is_dataclass(args[0]) else None


def _convert(hint: Any, text: str, item: str) -> Any:
    args = typing.get_args(hint)
    if type(None) in args:  # an optional field: "none" for None, else its other type
        if text.lower() in ("none", "null"):
            return None
        rest = [a for a in args if a is not type(None)]
        return _convert(rest[0] if len(rest) == 1 else str, text, item)
    try:
        if hint is bool:
            if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(text)
            return text.lower() in ("true", "1", "yes")
        if hint is int:
            return int(float(text)) if "e" in text.lower() else int(text)
        if hint is float:
            return float(text)
        if typing.get_origin(hint) is tuple:
            kind = args[0] if args and args[0] in (int, float, str) else int
            return tuple(kind(v) for v in text.replace(",", " ").split())
        return text
    except ValueError:
        raise UserError(
            f"--set {item!r}: {text!r} is not a valid {getattr(hint, '__name__', hint)}"
        ) from None


def describe_config(algo: str) -> list[tuple[str, str, str]]:
    """``(field, default, help)`` for each field of an algorithm's config."""
    return describe_fields(learner_class(algo).config_class)


def describe_fields(cls: type[Any], prefix: str = "") -> list[tuple[str, str, str]]:
    """``(field, default, help)`` per field of config class ``cls``; nested configs dotted."""
    import ast
    import inspect

    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        try:
            tree = ast.parse(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, nxt in itertools.pairwise(body):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
            ):
                docs[node.target.id] = " ".join(str(nxt.value.value).split())
    default = cls()
    out: list[tuple[str, str, str]] = []
    for f in dataclasses.fields(cls):
        value = getattr(default, f.name)
        if dataclasses.is_dataclass(value):
            out += describe_fields(type(value), f"{prefix}{f.name}.")
        else:
            out.append((prefix + f.name, repr(value), docs.get(f.name, "")))
    return out


RUN_ENTRIES = {"policy", "checkpoint", "runs", "train.json", "reward.json"}
"""What ``train_expert`` writes into a run folder."""


def train_expert(
    env_id: str,
    out: str | Path,
    *,
    algo: str | None = None,
    steps: int | None = None,
    seed: int | None = None,
    overrides: Sequence[str] = (),
    resume: bool = False,
    overwrite: bool = False,
    checkpoint_every: int = 50_000,
    eval_episodes: int = 20,
    reward: str | Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Train ``algo`` (default PPO) on ``env_id`` for ``steps`` env steps into ``out``.

    With ``reward`` (a learned reward folder, e.g. a gail or airl run's ``reward/``), the
    learner optimises that reward instead of the env's (a feature MaxEnt reward, which reads the
    simulator, by wrapping the training env in its ``FeatureReward``); the final evaluation
    still reports the env's own return. Its path is kept in ``out/reward.json`` so that ``resume`` uses it again.

    Returns the summary also written to ``out/train.json``. With ``overwrite``, the run already
    in ``out`` is removed when training starts. With ``resume``, ``out/checkpoint`` is loaded
    and its interrupted run finished; ``algo``, ``steps``, ``seed`` and ``overrides`` then come
    from the checkpoint (giving different ones is an error).
    """
    from apprentice.envs import make_vec
    from apprentice.eval import evaluate

    folder = Path(out)
    ckpt = folder / "checkpoint"
    if checkpoint_every < 1 or eval_episodes < 1 or (steps is not None and steps < 1):
        raise UserError("--steps, --checkpoint-every and --eval-episodes must be at least 1")
    entries = {p.name for p in folder.iterdir()} if folder.is_dir() else set()
    reward_file = folder / "reward.json"
    if resume:
        saved = json.loads(reward_file.read_text())["reward"] if reward_file.is_file() else None
        if reward is not None and str(Path(reward).resolve()) != saved:
            raise UserError(f"--resume: the run in {folder} was trained with --reward {saved}")
        reward = saved
    reward_fn: Any = None
    wrappers: dict[str, Any] = {}
    if reward is not None:
        from apprentice.rewards import load_reward
        from apprentice.rewards.features import LinearFeatureReward
        from apprentice.rl.common import check_env_id

        reward_fn = load_reward(reward)
        what = f"--reward {reward}: does not fit {env_id}"
        check_env_id(env_id, reward_fn.observation_space, reward_fn.action_space, what)
        if isinstance(reward_fn, LinearFeatureReward):  # it reads the simulator: the env pays it
            wrappers = {"wrappers": [reward_fn.wrapper()], "vectorization_mode": "sync"}
            reward_fn = None
    if resume:
        if overrides:
            raise UserError("--resume continues a run with its saved config; drop --set")
        learner = load_learner(ckpt)
        for name, given, saved in (("--algo", algo, learner.algo), ("--seed", seed, learner.seed)):
            if given is not None and given != saved:
                raise UserError(f"--resume: {ckpt} is a run with {name} {saved}, not {given}")
        if steps is not None:
            raise UserError("--resume finishes the saved run's own --steps; drop --steps")
        if learner.span is None or learner.env_steps >= learner.span[1]:
            raise UserError(
                f"{folder}: the run there is finished ({learner.env_steps} steps), nothing to "
                "resume; pass --overwrite to train it again"
            )
    else:
        if folder.exists() and not folder.is_dir():
            raise UserError(f"{folder}: is a file; give --out a folder")
        if entries and not overwrite:
            raise UserError(
                f"{folder}: already exists; choose another --out, pass --overwrite, "
                "or --resume to finish the run saved there"
            )
        if entries - RUN_ENTRIES:
            raise UserError(f"{folder}: exists and was not written by expert train; not replaced")
        cls = learner_class(algo or "ppo")
        try:
            config = cls.config_class(**parse_overrides(cls.config_class, overrides))
        except TypeError as exc:
            raise UserError(f"--set: {exc}") from exc
        learner = cls(config, seed=0 if seed is None else seed)
        for name in entries:  # --overwrite: never leave a mix of the old run and the new
            path = folder / name
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink()
    n_envs = int(getattr(learner.config, "n_envs", 1))
    env = make_vec(env_id, n_envs, **wrappers)
    eval_env = make_vec(env_id, min(n_envs, eval_episodes))
    folder.mkdir(parents=True, exist_ok=True)
    if reward is not None and not resume:
        reward_file.write_text(json.dumps({"reward": str(Path(reward).resolve())}) + "\n")
    next_save = [learner.env_steps + checkpoint_every]
    total = DEFAULT_STEPS if steps is None else steps

    def save_periodically(lrn: Learner, metrics: dict[str, float]) -> None:
        if lrn.env_steps >= next_save[0]:
            lrn.save(ckpt, overwrite=True)
            next_save[0] = lrn.env_steps + checkpoint_every

    log_dir = folder / "runs" / time.strftime(f"{learner.algo}-%Y%m%d-%H%M%S")
    steps0, start = learner.env_steps, time.perf_counter()
    try:
        if resume:
            learner.resume(
                env,
                reward_fn=reward_fn,
                callback=save_periodically,
                log_dir=log_dir,
                progress=progress,
            )
        else:
            learner.learn(
                env,
                total,
                reward_fn=reward_fn,
                callback=save_periodically,
                log_dir=log_dir,
                progress=progress,
            )
        train_s = time.perf_counter() - start
        learner.save(ckpt, overwrite=True)
        learner.policy.save(folder / "policy", overwrite=True)
        result = evaluate(
            learner.policy,
            eval_env,
            eval_episodes,
            seed=learner.seed + 1,
            deterministic=True,
            progress=progress,
        )
    finally:
        env.close()
        eval_env.close()
    summary = {
        "env_id": env_id,
        "algo": learner.algo,
        "config": dataclasses.asdict(learner.config),
        "seed": learner.seed,
        "env_steps": learner.env_steps,
        "train_s": train_s,
        "steps_per_second": (learner.env_steps - steps0) / max(train_s, 1e-9),
        "eval": {
            "episodes": result.n_episodes,
            "mean_return": result.mean_return,
            "std_return": result.std_return,
            "deterministic": True,
        },
        "policy": str(folder / "policy"),
        "checkpoint": str(ckpt),
        "reward": None if reward is None else str(Path(reward).resolve()),
    }
    (folder / "train.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
