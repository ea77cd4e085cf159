"""The ``evd`` kind: maximum-entropy IRL on a tabular world, scored by expected value difference.

A cell runs the registered algorithm (what ``apprentice train maxent`` runs) on a world drawn
from its seed, from the optimal policy's demonstrations, and scores ``1 - EVD / V*``: the value
the policy optimal under the learned reward loses, as a share of the optimal value. imitation's
MCE IRL runs the same world and demonstrations in its own Python.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from apprentice.bench.kinds.common import check_tasks, peer_python, run_script
from apprentice.bench.suite import CellKind, register_kind
from apprentice.errors import UserError

if TYPE_CHECKING:
    from apprentice.bench.suite import Cell, Suite


def _check_evd(suite: Suite, where: str) -> None:
    import apprentice.runs  # noqa: F401  (registers every algorithm)
    from apprentice import registry
    from apprentice.config import build_config

    check_tasks(suite.grid["task"] + suite.quick.get("task", ()), where)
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


def _world_kwargs(suite: Suite, cell: Cell) -> dict[str, Any]:
    """The world's keyword arguments: the suite's, and the layout the cell's seed draws."""
    kwargs = dict(suite.references.get("env_kwargs", {}))
    if suite.references.get("layout_from_seed", True):
        kwargs["layout_seed"] = int(cell.params["seed"])
    return kwargs


def _evd_world(suite: Suite, cell: Cell) -> tuple[Any, Any]:
    import gymnasium as gym

    from apprentice.envs import check_id

    task = str(cell.params["task"])
    check_id(task)
    env = gym.make(task, **_world_kwargs(suite, cell))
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
    """The learner's reward on the world, as ``apprentice train`` learns it; its EVD."""
    from apprentice import registry
    from apprentice.config import build_config
    from apprentice.data import Dataset
    from apprentice.irl.maxent import expected_value_difference
    from apprentice.registry import Task
    from apprentice.rl.planning import Dynamics
    from apprentice.runs.imitation import fit

    env, mdp = _evd_world(suite, cell)
    demos = shared["demos"][: int(cell.params["demos"])]
    seed = int(cell.params["seed"])
    try:
        if cell.params.get("lib", "apprentice") == "apprentice":
            algorithm = registry.get(
                str(cell.settings.get("algo", cell.params["learner"])), "reward"
            )
            config = build_config(algorithm.config, list(cell.settings.get("set", [])))
            task = Task(
                env_id=str(cell.params["task"]),
                env_kwargs=_world_kwargs(suite, cell),
                demos=Dataset.from_trajectories(demos, env=env),
                seed=seed,
                progress=False,
            )
            trained, _ = fit(algorithm, config, task)
            if trained.reward_map is None:
                raise UserError(f"{algorithm.name} learned no per-state reward to score")
            # its own training time, as imitation's MCE IRL reports its (not the run's reports)
            table, train_s = trained.reward_map, float(trained.figures["train_s"])
        else:
            table, train_s = _peer_mce(mdp, demos, seed)
    finally:
        env.close()
    evd = float(expected_value_difference(mdp, table, dynamics=Dynamics(mdp.transitions)))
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
        cmd = ["--mdp", str(npz), "--out", str(out), "--seed", str(seed)]
        cmd += ["--linear", "--iterations", "200"]
        run_script(python, script, cmd, "imitation mce")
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
