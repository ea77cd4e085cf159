"""What the cell kinds share: scoring a policy, the references, learning curves, peer scripts.

A cell is scored by a metric of :mod:`apprentice.eval.metrics` (``[references] metrics``),
episode ``i`` reset with seed :data:`EVAL_SEED` ``+ i`` (never a seed the demonstrations used),
most likely actions; a normalized score puts the random policy at 0 and the expert (or a
published figure) at 1.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import tempfile
import time
from collections.abc import Mapping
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


def check_tasks(tasks: tuple[Any, ...], where: str) -> None:
    """Each task is an env id that can be made (its extra installed)."""
    from apprentice.envs import check_id

    for task in tasks:
        try:
            check_id(task)
        except UserError as exc:
            raise UserError(f"{where}: task {task!r}: {exc}") from exc


def policy_files(folder: Path) -> dict[str, bytes]:
    """A saved policy's files, to hand to workers that may run on other machines."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


_LOADED: dict[str, Policy] = {}


def load_files(files: Mapping[str, bytes]) -> Policy:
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


def measure(
    policy: Any,
    task: str,
    references: Mapping[str, Any],
    env_kwargs: Mapping[str, Any] | None = None,
) -> dict[str, float]:
    """A policy's figures on ``task``, by the metric the suite's ``[references]`` name.

    The metric is one of :func:`apprentice.eval.metrics`; ``headline`` is the figure
    normalized scores are of (the metric's own unless ``[references] headline`` names another).
    ``env_kwargs`` make the task (a world's layout), ``[references] eval_env_kwargs`` on top.
    """
    from apprentice.eval import metric

    chosen = metric(str(references.get("metrics", "returns")), "[references] metrics")
    episodes = int(references.get("eval_episodes", EVAL_EPISODES))
    measured = chosen.measure(
        policy,
        task,
        episodes,
        n_envs=min(episodes, chosen.most_envs),
        seed=int(references.get("eval_seed", EVAL_SEED)),
        deterministic=True,
        **{**dict(env_kwargs or {}), **dict(references.get("eval_env_kwargs", {}))},
    )
    out = dict(measured.figures)
    named = str(references.get("headline", chosen.headline))
    if named not in out:
        raise UserError(
            f"[references] headline {named!r}: {task} measured only {', '.join(sorted(out))}"
        )
    out["headline"] = out[named]
    return out


def random_policy(env_id: str) -> Any:
    """A seeded uniformly random policy of ``env_id``: the normalized score's 0."""
    from apprentice.envs import make_vec
    from apprentice.nn import RandomPolicy

    env = make_vec(env_id, 1)
    rnd = RandomPolicy(env.single_observation_space, env.single_action_space)
    env.close()
    rnd.seed(0)
    return rnd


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


MEASURING = {
    "eval_episodes": f"episodes of each score (default {EVAL_EPISODES})",
    "eval_seed": f"episode i of a score is reset with seed eval_seed + i (default {EVAL_SEED})",
    "metrics": "what a cell measures: a metric of `apprentice eval --metrics` (returns, "
    "driving, highway, optimal-actions; default returns)",
    "headline": "the measured figure scores are normalized on (default: the metrics' own: "
    "return, mean_return, distance); success_rate for win rates",
    "eval_env_kwargs": "keyword arguments of the task when scored (tracks = 'eval': held-out "
    "lane-following tracks)",
    "expert_score": "the headline figure that scores 1, in place of the expert's measured one "
    "(the exact optimum's win rate, a published figure)",
}
"""What both kinds' ``[references]`` may say about measuring (see :func:`measure`)."""


def cell_learner(
    algorithm: Any,
    config: Any,
    items: list[str],
    spaces: tuple[Any, Any],
    seed: int,
    preset: str | None = None,
) -> Learner | None:
    """The RL learner in the loop of a cell's algorithm, as ``apprentice train`` builds it.

    Built for ``spaces`` (observations, actions) with the ``learner.*`` items set, which a
    suite's check builds too; None if the algorithm drives none.
    """
    from apprentice.runs.imitation import build_learner

    return build_learner(
        algorithm,
        config,
        items,
        seed=seed,
        observation_space=spaces[0],
        action_space=spaces[1],
        preset=preset,
    )


def check_measuring(suite: Suite, where: str) -> None:
    """Mistakes in what a suite's ``[references]`` say about measuring."""
    from apprentice.eval import metric

    refs = suite.references
    metric(str(refs.get("metrics", "returns")), f"{where}: [references] metrics")
    for key in ("eval_episodes", "eval_seed"):
        if key in refs and (not isinstance(refs[key], int) or refs[key] < (key == "eval_episodes")):
            raise UserError(f"{where}: [references] {key} must be a whole number")
    if "expert_score" in refs and not isinstance(refs["expert_score"], int | float):
        raise UserError(f"{where}: [references] expert_score must be a number")
    if not isinstance(refs.get("eval_env_kwargs", {}), Mapping):
        raise UserError(f"{where}: [references] eval_env_kwargs must be a table")


def peer_python(lib: str) -> str | None:
    """The Python of a peer library's own environment (``--peer LIB=PYTHON``), if set."""
    return os.environ.get(PEER_PYTHON.format(lib=lib.upper().replace("-", "_")))


def task_group(cell: Cell) -> str:
    """Cells of one task share its prepared expert and references."""
    return str(cell.params["task"])


def cell_folder(cell: Cell) -> Path | None:
    """The cell's folder for checkpoints a rerun continues from (None: none can be made)."""
    if cell.folder is None:
        return None
    folder = Path(cell.folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:  # a worker on another machine, where the run folder's path is not writable
        return None
    return folder


def run_script(python: str, script: Any, args: list[str], what: str) -> None:
    """Run a peer's script in its own Python; its last line of output names a failure."""
    done = subprocess.run([python, str(script), *args], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"{what} exited with {done.returncode}: {tail[0]}")
