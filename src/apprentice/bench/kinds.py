"""Cell kinds: what one cell of a suite runs, what it measures, what its suite may set.

A kind says which grid axes its cells have (``task``, ``learner``, ``demos``, ``seed``), which
settings and references a suite may give it, how to check a suite before anything runs, what
the cells of one group share (``prepare``: a task's expert, its demonstrations and its random
and expert returns, computed once and handed to every cell of the task), and how to run a cell.
A cell returns a JSON-able dict holding at least the kind's ``metric``.

- ``imitation``: an imitation or reward learner of :mod:`apprentice.registry` (what
  ``apprentice train ALGO`` runs) from the first ``demos`` episodes of the task's expert,
  scored by the expert-normalized return; a peer library's cells run its own script in its own
  Python (the GAIL paper's protocol, :data:`EVAL_SEED`).
- ``expert``: an RL expert trained on the task's reward (what ``apprentice expert train``
  runs), scored against the random policy and the preset's published reference.
- ``noop``: a cell that sleeps ``sleep`` seconds, keeps a core busy for ``spin`` CPU seconds
  (and fails, with ``fail = true``): it times the executor's own cost per cell, and tests it.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from apprentice.errors import UserError

if TYPE_CHECKING:
    from apprentice.bench.suite import Cell, Suite
    from apprentice.nn.policy import Policy
    from apprentice.rl.learner import Learner

EVAL_SEED = 1000
"""Evaluation episode i is reset with seed EVAL_SEED + i (never a seed demonstrations used)."""
EVAL_EPISODES = 50
CHECK_EPISODES = 10
"""Episodes of each learning-curve point."""
THRESHOLD = 0.9
"""The normalized score whose first crossing a learning curve records (env steps, seconds)."""
PEER_PYTHON = "APPRENTICE_PEER_{lib}"
"""The environment variable naming a peer library's Python (``--peer LIB=PYTHON`` sets it)."""


@dataclass(frozen=True)
class CellKind:
    """One kind of cell (see the module docstring)."""

    name: str
    summary: str
    axes: Mapping[str, type]
    """Grid axes and the type of their values."""
    required: tuple[str, ...]
    settings: Mapping[str, str]
    """Fields of ``[settings.LEARNER]`` and what each sets."""
    references: Mapping[str, str]
    """Fields of ``[references]`` and what each sets."""
    metric: str
    """The figure the report aggregates (higher is better)."""
    check: Callable[[Suite, str], None]
    run: Callable[[Suite, Cell, Any], dict[str, Any]]
    group: Callable[[Cell], str | None] = field(default=lambda cell: None)
    """Cells with the same group share one ``prepare`` (None: nothing to share)."""
    prepare: Callable[[Suite, Cell, Mapping[str, Any] | None], dict[str, Any]] | None = None
    """``prepare(suite, first_cell, cached) -> shared``: ``cached`` is what an earlier run
    saved of it (:data:`SAVED` keys), so a rerun does not train the expert again."""
    cpus: float = 1.0


SAVED = ("files", "random", "expert", "expert_source")
"""Keys of a prepared group the run folder keeps (the expert's files, the references)."""
_KINDS: dict[str, CellKind] = {}


def register_kind(kind: CellKind) -> CellKind:
    """Add (or replace) a cell kind."""
    _KINDS[kind.name] = kind
    return kind


def get(name: str, where: str = "suite") -> CellKind:
    """The kind called ``name``; an error naming the file lists the kinds."""
    if name not in _KINDS:
        raise UserError(f"{where}: unknown kind {name!r}; kinds: {', '.join(sorted(_KINDS))}")
    return _KINDS[name]


def kinds() -> dict[str, CellKind]:
    """Every registered kind by name."""
    return dict(_KINDS)


# -- what kinds share -------------------------------------------------------------------------
def _check_tasks(tasks: tuple[Any, ...], where: str) -> None:
    from apprentice.envs import check_id

    for task in tasks:
        try:
            check_id(task)
        except UserError as exc:
            raise UserError(f"{where}: task {task!r}: {exc}") from exc


def _policy_files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


_LOADED: dict[str, Policy] = {}


def _load_files(files: Mapping[str, bytes]) -> Policy:
    """The policy whose saved files are ``files`` (loaded once per worker process)."""
    from apprentice.nn import load_policy

    digest = hashlib.sha1(b"".join(files[k] for k in sorted(files))).hexdigest()
    if digest not in _LOADED:
        with tempfile.TemporaryDirectory(prefix="apprentice-bench-") as tmp:
            for name, data in files.items():
                (Path(tmp) / name).write_bytes(data)
            _LOADED[digest] = load_policy(tmp)
    return _LOADED[digest]


def played(
    policy: Any, env_id: str, episodes: int, *, seed: int = EVAL_SEED, **env_kwargs: Any
) -> Any:
    """``episodes`` episodes (episode i reset with seed ``seed + i``, most likely actions)."""
    from apprentice.envs import make_vec
    from apprentice.eval import evaluate

    env = make_vec(env_id, min(episodes, 25), **env_kwargs)
    try:
        return evaluate(policy, env, episodes, seed=seed, deterministic=True)
    finally:
        env.close()


def mean_return(policy: Any, env_id: str, episodes: int, **env_kwargs: Any) -> float:
    """Mean return over :func:`played` episodes."""
    return float(played(policy, env_id, episodes, **env_kwargs).mean_return)


METRICS = {
    "returns": "return",
    "highway": "mean_return",
    "driving": "distance",
}
"""What a cell measures (``[references] metrics``) -> the figure its normalized score is of:
returns (the mean return), highway (highway-env's collision and merge rates, speed and return,
:mod:`apprentice.eval.highway`), driving (the Duckietown thesis's survival time, distance,
lateral deviation and infractions, medians, :mod:`apprentice.eval.driving`; normalized by the
distance)."""


def measure(policy: Any, task: str, references: Mapping[str, Any]) -> dict[str, float]:
    """A policy's figures on ``task`` as the suite's ``[references]`` ask (:data:`METRICS`).

    ``headline`` is the figure normalized scores are of.
    """
    metrics = str(references.get("metrics", "returns"))
    episodes = int(references.get("eval_episodes", EVAL_EPISODES))
    seed = int(references.get("eval_seed", EVAL_SEED))
    kwargs = dict(references.get("eval_env_kwargs", {}))
    if metrics == "returns":
        result = played(policy, task, episodes, seed=seed, **kwargs)
        out = {"return": float(result.mean_return)}
        if result.success_rate is not None:  # the pursuit game's wins, a goal reached
            out["success_rate"] = float(result.success_rate)
    elif metrics == "highway":
        from apprentice.eval.highway import drive_highway, summarize_highway

        driven = drive_highway(policy, task, episodes, n_envs=min(episodes, 5), seed=seed, **kwargs)
        out = {k: float(v) for k, v in summarize_highway(driven).to_dict().items()}
    else:
        from apprentice.eval.driving import drive, summarize_driving

        episodes_driven = drive(
            policy, task, episodes, n_envs=min(episodes, 5), seed=seed, **kwargs
        )
        summary = summarize_driving([e.metrics for e in episodes_driven])
        out = {k: float(v) for k, v in summary.to_dict().items()}
    chosen = str(references.get("headline", METRICS[metrics]))
    if chosen not in out:
        raise UserError(
            f"[references] headline {chosen!r}: {task} measured only {', '.join(sorted(out))}"
        )
    out["headline"] = out[chosen]
    return out


def _random_policy(env_id: str) -> Any:
    from apprentice.envs import make_vec
    from apprentice.nn import RandomPolicy

    env = make_vec(env_id, 1)
    rnd = RandomPolicy(env.single_observation_space, env.single_action_space)
    env.close()
    rnd.seed(0)
    return rnd


def _random_return(env_id: str, episodes: int) -> float:
    return mean_return(_random_policy(env_id), env_id, episodes)


def normalized(ret: float, shared: Mapping[str, Any]) -> float:
    """``(R - R_random) / (R_expert - R_random)``."""
    gap = float(shared["expert"]) - float(shared["random"])
    if gap == 0:
        raise UserError("the expert's return equals the random policy's: no normalized score")
    return (ret - float(shared["random"])) / gap


class Curve:
    """A learning curve: every ``every`` env steps, 10 seeded episodes, untimed.

    With ``state``, a JSON file, the curve is kept across processes: every point writes the
    points so far and the training clock at each, and a curve made again on the same file
    continues from them, keeping only the points up to the env steps its learner resumes at
    (a checkpoint taken at the same steps as the last point kept). The training seconds then
    add up over the runs, without the work a stopped run did after its last kept point.
    """

    def __init__(
        self, env_id: str, shared: Mapping[str, Any], every: int, state: Path | None = None
    ) -> None:
        self.env_id, self.shared, self.every, self.state = env_id, shared, every, state
        self.points: list[tuple[int, float]] = []
        self.clocks: list[float] = []
        """Training seconds (evaluations out) at each point."""
        self.reached: dict[str, float] | None = None
        self.eval_s, self.last, self.before = 0.0, 0, 0.0
        self._saved: dict[str, Any] | None = None
        if state is not None and state.is_file():
            self._saved = json.loads(state.read_text())
        self.start = time.perf_counter()

    def clock(self, now: float | None = None) -> float:
        """Training seconds so far, evaluations taken out, over every run of the curve."""
        now = time.perf_counter() if now is None else now
        return self.before + now - self.start - self.eval_s

    def _continue(self, env_steps: int) -> None:
        """Take up the saved points up to ``env_steps`` (where the learner resumed)."""
        saved, self._saved = self._saved, None
        if not saved or env_steps == 0:
            return
        kept = [i for i, p in enumerate(saved["points"]) if p[0] <= env_steps]
        self.points = [(int(saved["points"][i][0]), float(saved["points"][i][1])) for i in kept]
        self.clocks = [float(saved["clocks"][i]) for i in kept]
        if self.points:
            self.last, self.before = self.points[-1][0], self.clocks[-1]
        for (steps, score), clock in zip(self.points, self.clocks, strict=True):
            if score >= THRESHOLD:
                self.reached = {"env_steps": steps, "train_s": clock}
                break
        self.start = time.perf_counter()

    def settle(self, env_steps: int) -> None:
        """Take up saved points that no callback read: the run resumed at its own end.

        That is a run whose last checkpoint was its end: it finished, and its record was not
        written.
        """
        if self._saved is not None:
            self._continue(env_steps)

    def __call__(self, learner: Learner, _: Mapping[str, float]) -> None:
        """Score the learner's policy if ``every`` env steps have passed since the last point."""
        if self._saved is not None:
            self._continue(learner.env_steps)
        if learner.env_steps - self.last < self.every:
            return
        t = time.perf_counter()
        self.last = learner.env_steps
        score = normalized(mean_return(learner.policy, self.env_id, CHECK_EPISODES), self.shared)
        self.points.append((learner.env_steps, score))
        self.clocks.append(self.clock(t))
        if self.reached is None and score >= THRESHOLD:
            self.reached = {"env_steps": learner.env_steps, "train_s": self.clocks[-1]}
        self.eval_s += time.perf_counter() - t
        if self.state is not None:
            from apprentice._fs import write_atomic

            body = {"points": self.points, "clocks": self.clocks}
            write_atomic(self.state, json.dumps(body) + "\n")


# -- imitation --------------------------------------------------------------------------------
MEASURING = {
    "eval_episodes": f"episodes of each score (default {EVAL_EPISODES})",
    "eval_seed": f"episode i of a score is reset with seed eval_seed + i (default {EVAL_SEED})",
    "metrics": f"what a cell measures: {', '.join(METRICS)} (default returns)",
    "headline": "the measured figure scores are normalized on (default: the metrics' own: "
    "return, mean_return, distance); success_rate for win rates",
    "eval_env_kwargs": "keyword arguments of the task when scored (tracks = 'eval': held-out "
    "lane-following tracks)",
    "expert_score": "the headline figure that scores 1, in place of the expert's measured one "
    "(the exact optimum's win rate, a published figure)",
}
"""What both kinds' ``[references]`` may say about measuring (see :func:`measure`)."""
IMITATION_SETTINGS = {
    "algo": "the registered algorithm this grid learner runs (default: its name); a variant "
    "such as bc-cnn is algo = 'bc' with its own set",
    "steps": "env steps of the RL learner in the loop (default: the learner's)",
    "set": "FIELD=VALUE settings, as `apprentice train ALGO --set` takes them",
    "preset": "a preset of the learner (`apprentice train ALGO --preset`)",
    "check_every": "a learning-curve point every this many env steps (learners in the loop)",
}
IMITATION_REFERENCES = {
    "expert": "preset (each task's preset expert, `apprentice expert train TASK`) or scripted:NAME",
    "demo_episodes": "expert episodes recorded per task (default: the most the grid asks)",
    "features": "record these features in the demonstrations (driving, or module:function), "
    "as `apprentice demos collect --features` (feature MaxEnt IRL reads them)",
    **MEASURING,
}


def _expert_task(task: str) -> str:
    """The task whose expert demonstrates ``task``: a fixed-horizon variant's base task."""
    prefix = "apprentice/FixedHorizon"
    return task[len(prefix) :] if task.startswith(prefix) else task


def _check_imitation(suite: Suite, where: str) -> None:
    from apprentice import registry
    from apprentice.envs import make
    from apprentice.runs import imitation

    _check_tasks(suite.grid["task"] + suite.quick.get("task", ()), where)
    learners = suite.grid["learner"] + suite.quick.get("learner", ())
    for name in learners:
        given = suite.settings_for(name)
        try:
            algorithm = registry.get(str(given.get("algo", name)), "imitation", "reward")
        except UserError as exc:
            raise UserError(f"{where}: learner {name!r}: {exc}") from exc
        items = given.get("set", [])
        if not isinstance(items, list) or not all(isinstance(i, str) for i in items):
            raise UserError(f"{where}: [settings.{name}] set is a list of 'FIELD=VALUE'")
        try:
            config = imitation.settings(algorithm, items, given.get("preset"))
            if algorithm.learner is not None:  # learner.* items name the learner's fields
                with make(suite.grid["task"][0]) as env:
                    spaces = env.observation_space, env.action_space
                imitation.build_learner(
                    algorithm,
                    config,
                    items,
                    seed=0,
                    observation_space=spaces[0],
                    action_space=spaces[1],
                    preset=given.get("preset"),
                )
        except UserError as exc:
            raise UserError(f"{where}: [settings.{name}]: {exc}") from exc
        for key in ("steps", "check_every"):
            if key in given and (not isinstance(given[key], int) or given[key] < 1):
                raise UserError(f"{where}: [settings.{name}] {key} must be a positive integer")
            if key in given and algorithm.learner is None:
                raise UserError(
                    f"{where}: [settings.{name}] {key}: {name} has no RL learner in the loop"
                )
    expert = suite.references.get("expert", "preset")
    if expert != "preset" and not str(expert).startswith("scripted:"):
        raise UserError(f"{where}: [references] expert is 'preset' or 'scripted:NAME'")
    _check_measuring(suite, where)
    if "features" in suite.references:
        from apprentice.rewards.features import env_features

        try:
            env_features(str(suite.references["features"]))
        except UserError as exc:
            raise UserError(f"{where}: [references] features: {exc}") from exc
    demos = suite.grid["demos"] + suite.quick.get("demos", ())
    if any(k < 1 for k in demos):
        raise UserError(f"{where}: [grid] demos are numbers of episodes, at least 1")
    most = suite.references.get("demo_episodes", max(demos))
    if most < max(demos):
        raise UserError(f"{where}: [references] demo_episodes {most} < the grid's {max(demos)}")
    for peer in suite.peers:
        if peer.lib not in PEER_SCRIPTS:
            raise UserError(
                f"{where}: [[peers]] lib {peer.lib!r}: apprentice runs {', '.join(PEER_SCRIPTS)}"
            )
        for entry in peer.learners:
            ours, _, theirs = entry.partition("=")
            if ours not in learners:
                raise UserError(
                    f"{where}: [[peers]] {peer.lib} learner {ours!r} is not in the grid's learners"
                )
            if (theirs or ours) not in PEER_SCRIPTS[peer.lib]:
                raise UserError(
                    f"{where}: [[peers]] {peer.lib} has no {theirs or ours!r} here; it runs "
                    f"{', '.join(PEER_SCRIPTS[peer.lib])}"
                )


def _prepare_imitation(
    suite: Suite, cell: Cell, cached: Mapping[str, Any] | None
) -> dict[str, Any]:
    """The task's expert (trained once), its demonstrations and the two reference returns."""
    from apprentice.data import Dataset, collect
    from apprentice.envs import make_vec
    from apprentice.experts import resolve_expert
    from apprentice.runs.expert import ExpertArgs, train_expert

    task = str(cell.params["task"])
    refs = suite.references
    source = str(refs.get("expert", "preset"))
    if cached is not None:
        shared = dict(cached)
        expert = _load_files(shared["files"]) if shared.get("files") else None
    else:
        shared = {"expert_source": source}
        expert = None
    if expert is None:
        if source == "preset":
            with tempfile.TemporaryDirectory(prefix="apprentice-bench-expert-") as tmp:
                base = _expert_task(task)
                train_expert(ExpertArgs(env=base, seed=0), Path(tmp) / "run", progress=False)
                shared["files"] = _policy_files(Path(tmp) / "run" / "policy")
            expert = _load_files(shared["files"])
        else:
            env = make_vec(task, 1)
            expert = resolve_expert(
                source, env.single_observation_space, env.single_action_space, env=env
            )
            env.close()
            shared["files"] = {}
    if "random" not in shared:
        shared["random"] = measure(_random_policy(task), task, refs)["headline"]
        shared["expert"] = refs.get("expert_score", measure(expert, task, refs)["headline"])
    grid_demos = max(suite.grid["demos"] + suite.quick.get("demos", ()))
    n = int(refs.get("demo_episodes", grid_demos))
    kwargs: dict[str, Any] = {}
    if "features" in refs:
        import functools

        from apprentice.rewards.features import FeatureReward, env_features

        phi = env_features(str(refs["features"]))
        kwargs = {"wrappers": [functools.partial(FeatureReward, features=phi)]}
        kwargs["vectorization_mode"] = "sync"
    env = make_vec(task, 1, **kwargs)
    try:
        trajs = collect(
            expert, env, n_episodes=n, seed=0, deterministic=True, record_infos=bool(kwargs)
        )
        shared["demos"] = Dataset.from_trajectories(trajs, env=env, env_id=task, expert=source)
    finally:
        env.close()
    return shared


def _cell_folder(cell: Cell) -> Path | None:
    """The cell's folder for checkpoints a rerun continues from (None: none can be made)."""
    if cell.folder is None:
        return None
    folder = Path(cell.folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:  # a worker on another machine, where the run folder's path is not writable
        return None
    return folder


def _run_imitation(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    """Train the cell's learner as ``apprentice train`` does; score it."""
    lib = str(cell.params.get("lib", "apprentice"))
    if lib != "apprentice":
        return _run_peer(suite, cell, shared)
    from apprentice import registry
    from apprentice.registry import Task
    from apprentice.runs.imitation import build_learner, fit, settings

    task, given = str(cell.params["task"]), cell.settings
    algorithm = registry.get(str(given.get("algo", cell.params["learner"])), "imitation", "reward")
    items = list(given.get("set", []))
    config = settings(algorithm, items, given.get("preset"))
    demos = shared["demos"].take(int(cell.params["demos"]))
    seed = int(cell.params["seed"])
    meta = demos.metadata
    learner = build_learner(
        algorithm,
        config,
        items,
        seed=seed,
        observation_space=meta.observation_space,
        action_space=meta.action_space,
        preset=given.get("preset"),
    )
    curve, folder = None, None
    if "check_every" in given:
        every = int(given["check_every"])
        # a learner that checkpoints every N env steps: at the curve's points, so a resumed
        # cell keeps its curve and its clock
        if algorithm.resumable and hasattr(config, "checkpoint_every"):
            folder = _cell_folder(cell)
            config = replace(config, checkpoint_every=every)
        curve = Curve(task, shared, every, None if folder is None else folder / "curve.json")
    expert = _load_files(shared["files"]) if shared.get("files") else None
    if expert is None:
        from apprentice.experts import resolve_expert

        expert = resolve_expert(
            str(shared["expert_source"]), meta.observation_space, meta.action_space, seed=seed
        )
    trained, train_s = fit(
        algorithm,
        config,
        Task(
            env_id=task,
            demos=demos,
            seed=seed,
            expert=expert,
            learner=learner,
            steps=given.get("steps") or algorithm.learner_steps,
            progress=False,
            callback=curve,
            folder=folder,
        ),
    )
    if curve is not None:  # evaluations out; the runs before a resumed one's in
        curve.settle(trained.env_steps)
        train_s += curve.before - curve.eval_s
    figures = measure(trained.policy, task, suite.references)
    out: dict[str, Any] = {
        **figures,
        "normalized": normalized(figures["headline"], shared),
        "random": shared["random"],
        "expert": shared["expert"],
        "env_steps": trained.env_steps,
        "train_s": train_s,
    }
    if trained.start_policy is not None:  # a BC warm start, scored as the run scores it
        start = measure(trained.start_policy, task, suite.references)["headline"]
        out["start_normalized"] = normalized(start, shared)
    if curve is not None:
        out["curve"] = curve.points
        out["reached"] = curve.reached
    return out


PEER_SCRIPTS: dict[str, dict[str, str]] = {
    "imitation": {
        "bc": "imitation_bc_dagger.py",
        "dagger": "imitation_bc_dagger.py",
        "gail": "imitation_adversarial.py",
        "airl": "imitation_adversarial.py",
        "sqil": "imitation_adversarial.py",
    }
}
"""Peer libraries apprentice can run cells of: lib -> learner -> its script (package data)."""


def peer_python(lib: str) -> str | None:
    """The Python of a peer library's own environment (``--peer LIB=PYTHON``), if set."""
    return os.environ.get(PEER_PYTHON.format(lib=lib.upper().replace("-", "_")))


def _run_peer(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    """A peer library's cell: its script, in its Python, on the same demonstrations."""
    from importlib import resources

    from apprentice.data import export_npz

    lib, name = str(cell.params["lib"]), str(cell.params["learner"])
    python = peer_python(lib)
    if python is None or not Path(python).is_file():
        raise UserError(
            f"{lib} cells need its Python: give --peer {lib}=PATH/TO/VENV/bin/python "
            "(benchmarks/peers/README.md sets one up)"
        )
    task, k, seed = str(cell.params["task"]), int(cell.params["demos"]), int(cell.params["seed"])
    episodes = int(suite.references.get("eval_episodes", EVAL_EPISODES))
    script = resources.files("apprentice.bench").joinpath("peers", PEER_SCRIPTS[lib][name])
    demos = shared["demos"].take(k)
    with tempfile.TemporaryDirectory(prefix="apprentice-bench-peer-") as tmp:
        npz = export_npz(demos, Path(tmp) / "demos.npz")
        out = Path(tmp) / "peer.json"
        expert_dir = Path(tmp) / "expert"
        expert_dir.mkdir()
        for fname, data in shared["files"].items():
            (expert_dir / fname).write_bytes(data)
        if PEER_SCRIPTS[lib][name] == "imitation_bc_dagger.py":
            args = [
                *("--env", task, "--demos", str(npz), "--expert", str(expert_dir)),
                *("--n-traj", str(k), "--seeds", str(seed), "--algos", name),
            ]
        else:
            steps = cell.settings.get("steps", 300_000)
            every = cell.settings.get("check_every", steps)
            args = [
                *("--env", task, "--demos", str(npz), "--n-traj", str(k), "--algo", name),
                *("--steps", str(steps), "--seed", str(seed), "--eval-every", str(every)),
                *("--check-episodes", str(CHECK_EPISODES), "--threshold", str(THRESHOLD)),
                *("--random-return", str(shared["random"])),
                *("--expert-return", str(shared["expert"])),
            ]
        args += ["--eval-episodes", str(episodes), "--out", str(out)]
        done = subprocess.run(
            [python, str(script), *args], capture_output=True, text=True, check=False
        )
        if done.returncode != 0:
            tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
            raise RuntimeError(f"{lib} {name} exited with {done.returncode}: {tail[0]}")
        loaded = json.loads(out.read_text())
    record: dict[str, Any] = loaded[-1] if isinstance(loaded, list) else loaded
    ret = float(record["return"])
    return {
        "return": ret,
        "normalized": normalized(ret, shared),
        "random": shared["random"],
        "expert": shared["expert"],
        "train_s": float(record.get("train_s", 0.0)),
        "reached": record.get("reached"),
        "curve": record.get("curve"),
        "peer_version": record.get("version", ""),
        "peer_env": record.get("env_run", task),
        "peer_settings": record.get("settings", ""),
    }


def _task_group(cell: Cell) -> str:
    return str(cell.params["task"])


register_kind(
    CellKind(
        name="imitation",
        summary="an imitation or reward learner from a task expert's demonstrations, scored "
        "by the expert-normalized return",
        axes={"task": str, "learner": str, "demos": int, "seed": int},
        required=("task", "learner", "demos", "seed"),
        settings=IMITATION_SETTINGS,
        references=IMITATION_REFERENCES,
        metric="normalized",
        check=_check_imitation,
        run=_run_imitation,
        group=_task_group,
        prepare=_prepare_imitation,
    )
)


# -- expert -----------------------------------------------------------------------------------
EXPERT_SETTINGS = {
    "steps": "env steps (default: the preset's budget)",
    "set": "FIELD=VALUE settings of the learner, as `apprentice expert train --set`",
    "time": "stop training at this wall time (`--time`: 90s, 30m, 1h)",
    "target_fraction": "stop training once an evaluation (every eval_every steps) reaches this "
    "fraction of the preset's published reference (`--target`): wall time to that score",
    "eval_every": "env steps between those evaluations (default 10000)",
}


def _check_measuring(suite: Suite, where: str) -> None:
    refs = suite.references
    if refs.get("metrics", "returns") not in METRICS:
        raise UserError(f"{where}: [references] metrics is one of {', '.join(METRICS)}")
    for key in ("eval_episodes", "eval_seed"):
        if key in refs and (not isinstance(refs[key], int) or refs[key] < (key == "eval_episodes")):
            raise UserError(f"{where}: [references] {key} must be a whole number")
    if "expert_score" in refs and not isinstance(refs["expert_score"], int | float):
        raise UserError(f"{where}: [references] expert_score must be a number")
    if not isinstance(refs.get("eval_env_kwargs", {}), Mapping):
        raise UserError(f"{where}: [references] eval_env_kwargs must be a table")


def _check_expert(suite: Suite, where: str) -> None:
    import apprentice.runs  # noqa: F401  (registers every algorithm)
    from apprentice import registry

    _check_measuring(suite, where)
    _check_tasks(suite.grid["task"] + suite.quick.get("task", ()), where)
    for name in suite.grid.get("learner", ()) + suite.quick.get("learner", ()):
        if name != "auto":
            try:
                registry.get(name, "learner")
            except UserError as exc:
                raise UserError(f"{where}: learner {name!r}: {exc}") from exc
    for name in suite.settings:
        try:
            _expert_budget(suite.settings_for(name))
        except UserError as exc:
            raise UserError(f"{where}: [settings.{name}]: {exc}") from exc
    refs = suite.references
    if suite.peers and (
        str(refs.get("metrics", "returns")) != "returns" or "eval_env_kwargs" in refs
    ):
        raise UserError(
            f"{where}: [[peers]] a peer's expert cells measure returns on the task as made, only "
            "(no metrics or eval_env_kwargs in [references])"
        )
    for peer in suite.peers:
        runs = EXPERT_PEERS.get(peer.lib)
        if runs is None:
            raise UserError(
                f"{where}: [[peers]] lib {peer.lib!r}: expert cells run {', '.join(EXPERT_PEERS)}"
            )
        for entry in peer.learners:
            theirs = entry.partition("=")[2] or entry.partition("=")[0]
            if theirs not in runs:
                raise UserError(
                    f"{where}: [[peers]] {peer.lib} has no {theirs!r} here; it runs "
                    f"{', '.join(runs)}"
                )


EXPERT_PEERS: dict[str, tuple[str, ...]] = {"stable-baselines3": ("td3", "sac", "crossq")}
"""Peer libraries of expert cells and the learners their script runs (``sb3_expert.py``:
stable-baselines3's TD3 and SAC, sb3-contrib's CrossQ, with rl-zoo's settings)."""


def _run_expert_peer(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    """A peer library's expert cell: its script in its Python, the same budget and scoring."""
    from importlib import resources

    lib = str(cell.params["lib"])
    python = peer_python(lib)
    if python is None or not Path(python).is_file():
        raise UserError(
            f"{lib} cells need its Python: give --peer {lib}=PATH/TO/bin/python (apprentice's "
            "[bench] extra installs stable-baselines3 and sb3-contrib, so its own Python will do)"
        )
    budget = _expert_budget(cell.settings, shared.get("expert"))
    task = str(cell.params["task"])
    episodes = int(suite.references.get("eval_episodes", EVAL_EPISODES))
    script = resources.files("apprentice.bench").joinpath("peers", "sb3_expert.py")
    with tempfile.TemporaryDirectory(prefix="apprentice-bench-peer-") as tmp:
        out = Path(tmp) / "peer.json"
        args = [
            *("--env", task, "--algo", str(cell.params["learner"])),
            *("--seed", str(cell.params["seed"]), "--eval-every", str(budget.eval_every)),
            *("--check-episodes", str(budget.eval_episodes), "--eval-episodes", str(episodes)),
            *("--eval-seed", str(suite.references.get("eval_seed", EVAL_SEED)), "--out", str(out)),
        ]
        if cell.settings.get("steps") is not None:
            args += ["--steps", str(cell.settings["steps"])]
        if budget.time_s is not None:
            args += ["--time-s", str(budget.time_s)]
        if budget.target is not None:
            args += ["--target", str(budget.target)]
        done = subprocess.run(
            [python, str(script), *args], capture_output=True, text=True, check=False
        )
        if done.returncode != 0:
            tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
            raise RuntimeError(
                f"{lib} {cell.params['learner']} exited with {done.returncode}: {tail[0]}"
            )
        record = json.loads(out.read_text())
    out_record: dict[str, Any] = {
        "return": float(record["return"]),
        "headline": float(record["return"]),
        "algo": record["algo"],
        "env_steps": int(record["env_steps"]),
        "train_s": float(record["train_s"]),
        "steps_per_second": record.get("steps_per_second"),
        "stopped": record["stopped"],
        "random": shared["random"],
        "expert": shared["expert"],
        "peer_version": record.get("version", ""),
        "peer_settings": record.get("settings", ""),
    }
    if record.get("target") is not None:
        out_record["target"] = record["target"]
        out_record["target_evaluations"] = record["target_evaluations"]
    if shared.get("expert") is not None:
        out_record["normalized"] = normalized(out_record["return"], shared)
    return out_record


def _expert_budget(given: Mapping[str, Any], reference: float | None = None) -> Any:
    """The :class:`~apprentice.runs.budget.Budget` of an expert cell's settings."""
    from apprentice.runs.budget import Budget, parse_duration

    fraction = given.get("target_fraction")
    if fraction is not None and not (isinstance(fraction, int | float) and fraction > 0):
        raise UserError("target_fraction is a positive number (0.9: 90% of the reference)")
    every = given.get("eval_every", 10_000)
    if not isinstance(every, int) or every < 1:
        raise UserError("eval_every is a positive number of env steps")
    limit = given.get("time")
    return Budget(
        time_s=None if limit is None else parse_duration(str(limit), "time"),
        target=None if fraction is None or reference is None else float(fraction) * reference,
        eval_every=every,
        estimate=False,
    )


def _prepare_expert(suite: Suite, cell: Cell, cached: Mapping[str, Any] | None) -> dict[str, Any]:
    """The random policy's return and the preset's reference score of the task."""
    if cached is not None:
        return dict(cached)
    from apprentice.rl.presets import presets_for
    from apprentice.runs.expert import choose_preset

    task = str(cell.params["task"])
    learner = cell.params.get("learner")
    preset = choose_preset(task, None if learner in (None, "auto") else str(learner), "auto")
    published = [p.reference for p in presets_for(task).values() if p.reference is not None]
    # a learner with no preset of the task is held to the best published score of the task
    default = preset.reference if preset.reference is not None else max(published, default=None)
    reference = suite.references.get("expert_score", default)
    return {
        "random": measure(_random_policy(task), task, suite.references)["headline"],
        "expert": reference,
        "expert_source": getattr(preset, "source", ""),
    }


def _run_expert(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    from apprentice.nn import load_policy
    from apprentice.runs.expert import ExpertArgs, train_expert

    if str(cell.params.get("lib", "apprentice")) != "apprentice":
        return _run_expert_peer(suite, cell, shared)
    task, learner = str(cell.params["task"]), cell.params.get("learner", "auto")
    with tempfile.TemporaryDirectory(prefix="apprentice-bench-expert-") as tmp:
        result = train_expert(
            ExpertArgs(
                env=task,
                algo=None if learner == "auto" else str(learner),
                steps=cell.settings.get("steps"),
                seed=int(cell.params["seed"]),
                overrides=tuple(cell.settings.get("set", ())),
            ),
            Path(tmp) / "run",
            progress=False,
            budget=_expert_budget(cell.settings, shared.get("expert")),
        )
        figures = measure(load_policy(Path(tmp) / "run" / "policy"), task, suite.references)
    out: dict[str, Any] = {
        **figures,
        "algo": result.algo,
        "env_steps": result.env_steps,
        "train_s": result.train_s,
        "steps_per_second": result.figures.get("steps_per_second"),
        "stopped": result.figures.get("stopped"),
        "random": shared["random"],
        "expert": shared["expert"],
    }
    if "target" in result.figures:
        out["target"] = result.figures["target"]
        out["target_evaluations"] = result.figures["target_evaluations"]
    if shared.get("expert") is not None:
        out["normalized"] = normalized(figures["headline"], shared)
    return out


register_kind(
    CellKind(
        name="expert",
        summary="an RL expert trained on the task's reward, scored against the random policy "
        "and the preset's published reference",
        axes={"task": str, "learner": str, "seed": int},
        required=("task", "seed"),
        settings=EXPERT_SETTINGS,
        references=MEASURING,
        metric="normalized",
        check=_check_expert,
        run=_run_expert,
        group=_task_group,
        prepare=_prepare_expert,
    )
)


# -- noop -------------------------------------------------------------------------------------
def _check_noop(suite: Suite, where: str) -> None:
    for learner, given in suite.settings.items():
        for key in ("sleep", "spin"):
            value = given.get(key, 0.0)
            if not isinstance(value, int | float) or value < 0:
                raise UserError(f"{where}: [settings.{learner}] {key} must be seconds >= 0")


def _run_noop(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    time.sleep(float(cell.settings.get("sleep", 0.0)))
    end = time.process_time() + float(cell.settings.get("spin", 0.0))
    while time.process_time() < end:  # a core kept busy, as a real cell keeps it
        pass
    if cell.settings.get("fail"):
        raise RuntimeError("this cell fails on purpose (its suite sets fail = true)")
    digest = hashlib.sha1(cell.key.encode()).digest()
    return {"score": digest[0] / 255.0, "pid": os.getpid(), "python": sys.version.split()[0]}


register_kind(
    CellKind(
        name="noop",
        summary="a cell that only sleeps (or fails): the executor's own cost, and its tests",
        axes={"task": str, "learner": str, "seed": int, "demos": int},
        required=("seed",),
        settings={
            "sleep": "seconds to sleep",
            "spin": "CPU seconds to keep a core busy",
            "fail": "raise an error instead of a score",
        },
        references={},
        metric="score",
        check=_check_noop,
        run=_run_noop,
    )
)


# -- evd: inverse RL on a tabular world -------------------------------------------------------
def _check_evd(suite: Suite, where: str) -> None:
    import apprentice.runs  # noqa: F401  (registers every algorithm)
    from apprentice import registry
    from apprentice.config import build_config

    _check_tasks(suite.grid["task"] + suite.quick.get("task", ()), where)
    for name in suite.grid["learner"] + suite.quick.get("learner", ()):
        given = suite.settings_for(name)
        algo = str(given.get("algo", name))
        if algo not in EVD_LEARNERS:
            raise UserError(f"{where}: learner {name!r}: evd cells run {', '.join(EVD_LEARNERS)}")
        build_config(registry.get(algo, "reward").config, list(given.get("set", [])))
    for peer in suite.peers:
        theirs = {peer.theirs(name) for name in suite.grid["learner"]} - {None}
        if peer.lib != "imitation" or theirs - {"mce"}:
            raise UserError(
                f"{where}: [[peers]] evd cells run imitation's mce only (learners = ['maxent=mce'])"
            )
    if not isinstance(suite.references.get("env_kwargs", {}), Mapping):
        raise UserError(f"{where}: [references] env_kwargs must be a table")


EVD_LEARNERS = ("maxent", "deep-maxent")


def _evd_world(suite: Suite, cell: Cell) -> tuple[Any, Any]:
    import gymnasium as gym

    from apprentice.envs import check_id

    task = str(cell.params["task"])
    check_id(task)
    kwargs = dict(suite.references.get("env_kwargs", {}))
    if suite.references.get("layout_from_seed", True):
        kwargs["layout_seed"] = int(cell.params["seed"])
    env = gym.make(task, **kwargs)
    return env, env.unwrapped.mdp  # type: ignore[attr-defined]


def _prepare_evd(suite: Suite, cell: Cell, cached: Mapping[str, Any] | None) -> dict[str, Any]:
    """The world of the cell's seed, its optimal value and its optimal policy's demonstrations."""
    from apprentice.data import collect
    from apprentice.irl.maxent import optimal_value
    from apprentice.rl.planning import Dynamics, optimal_policy

    env, mdp = _evd_world(suite, cell)
    dyn = Dynamics(mdp.transitions)
    most = max(suite.grid["demos"] + suite.quick.get("demos", ()))
    expert = optimal_policy(mdp, dynamics=dyn)
    seed = int(cell.params["seed"])
    pool = collect(expert, env, n_episodes=most, seed=seed, deterministic=True)
    env.close()
    return {"optimal_value": float(optimal_value(mdp, dynamics=dyn)), "demos": pool}


def _run_evd(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    """The learner's reward on the world; EVD of the policy optimal under it."""
    from apprentice import registry
    from apprentice.config import build_config
    from apprentice.irl.maxent import expected_value_difference, maxent_irl
    from apprentice.rl.planning import Dynamics

    env, mdp = _evd_world(suite, cell)
    env.close()
    dyn = Dynamics(mdp.transitions)
    demos = shared["demos"][: int(cell.params["demos"])]
    seed = int(cell.params["seed"])
    if cell.params.get("lib", "apprentice") == "apprentice":
        algo = str(cell.settings.get("algo", cell.params["learner"]))
        config = build_config(
            registry.get(algo, "reward").config, list(cell.settings.get("set", []))
        )
        result = maxent_irl(mdp, demos, config, seed=seed, progress=False)
        table, train_s = result.reward.table, result.train_s
    else:
        table, train_s = _peer_mce(mdp, demos, seed)
    evd = float(expected_value_difference(mdp, table, dynamics=dyn))
    share = evd / shared["optimal_value"]
    return {
        "evd": evd,
        "evd_share": share,
        "score": 1.0 - share,
        "optimal_value": shared["optimal_value"],
        "train_s": train_s,
    }


def _peer_mce(mdp: Any, demos: Any, seed: int) -> tuple[Any, float]:
    """Imitation's MCE IRL (a linear reward net, 200 iterations) on the same MDP and demos."""
    from importlib import resources

    import numpy as np

    python = peer_python("imitation")
    if python is None or not Path(python).is_file():
        raise UserError("imitation cells need its Python: give --peer imitation=PYTHON")
    script = resources.files("apprentice.bench").joinpath("peers", "imitation_mce_irl.py")
    with tempfile.TemporaryDirectory() as tmp:
        npz, out = Path(tmp) / "mdp.npz", Path(tmp) / "out.json"
        np.savez(
            npz,
            transitions=mdp.transitions,
            features=mdp.features,
            start=mdp.start,
            horizon=len(demos[0].actions),
            discount=mdp.discount,
            demo_obs=np.stack([t.obs for t in demos]).astype(np.int64),
            demo_acts=np.stack([t.actions for t in demos]).astype(np.int64),
        )
        cmd = [python, str(script), "--mdp", str(npz), "--out", str(out), "--seed", str(seed)]
        cmd += ["--linear", "--iterations", "200"]
        done = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
            raise RuntimeError(f"imitation mce exited with {done.returncode}: {tail[0]}")
        result = json.loads(out.read_text())
    return np.asarray(result["reward"]), float(result["train_s"])


def _task_seed_group(cell: Cell) -> str:
    return f"{cell.params['task']}-layout{cell.params['seed']}"


register_kind(
    CellKind(
        name="evd",
        summary="maximum-entropy IRL on a tabular world with known dynamics, scored by 1 - "
        "EVD / the optimal value (expected value difference of the policy optimal under the "
        "learned reward)",
        axes={"task": str, "learner": str, "demos": int, "seed": int},
        required=("task", "learner", "demos", "seed"),
        settings={
            "algo": "the registered algorithm this grid learner runs (default: its name)",
            "set": "FIELD=VALUE settings, as `apprentice train ALGO --set`",
        },
        references={
            "env_kwargs": "keyword arguments of the world (its size, slip, features)",
            "layout_from_seed": "each seed draws its own world (layout_seed = seed; default true)",
        },
        metric="score",
        check=_check_evd,
        run=_run_evd,
        group=_task_seed_group,
        prepare=_prepare_evd,
    )
)
