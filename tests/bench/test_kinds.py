"""Imitation cells: an off-policy cell stopped mid-run continues from its checkpoint when the
suite runs again, keeping its learning curve and adding up its training clock."""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from apprentice.bench import kinds, load_suite
from apprentice.bench.kinds import common
from apprentice.errors import UserError

SUITE = """
name = "resume-test"
title = "SQIL on CartPole, stopped and continued"
kind = "imitation"

[grid]
task = ["CartPole-v1"]
learner = ["sqil"]
demos = [2]
seed = [0]

[settings.sqil]
steps = 1536
check_every = 512
set = ["learner.gradient_steps=4", "learner.learning_starts=256", "learner.hidden_sizes=32"]

[references]
expert = "scripted:cartpole"
demo_episodes = 2
eval_episodes = 2
"""


class Stopped(Exception):
    """The session's end, in the middle of a cell."""


def test_a_stopped_offpolicy_cell_continues_from_its_checkpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "suite.toml"
    path.write_text(SUITE)
    suite = load_suite(path)
    folder = tmp_path / "cells" / "one"
    cell = replace(suite.cells()[0], folder=str(folder))
    kind = kinds.get("imitation")
    shared = kind.prepare(suite, cell, None)

    scored = common.mean_return
    calls: list[int] = []

    def stop_at_the_third(*args: object, **kwargs: object) -> float:
        calls.append(1)
        if len(calls) == 3:
            raise Stopped
        return scored(*args, **kwargs)

    monkeypatch.setattr(common, "mean_return", stop_at_the_third)
    with pytest.raises(Stopped):
        kind.run(suite, cell, shared)
    saved = json.loads((folder / "curve.json").read_text())
    assert [p[0] for p in saved["points"]] == [512, 1024]
    state = json.loads((folder / "checkpoint" / "learner" / "learner.json").read_text())
    assert state["env_steps"] == 1024  # the checkpoint sits at the curve's last point

    calls.clear()
    monkeypatch.setattr(common, "mean_return", stop_at_the_third)  # counts again; stops nothing now
    result = kind.run(suite, cell, shared)
    assert len(calls) == 1  # one new point: the first two were not trained or scored again
    assert [tuple(p) for p in result["curve"][:2]] == [tuple(p) for p in saved["points"]]
    assert [p[0] for p in result["curve"]] == [512, 1024, 1536]
    assert result["env_steps"] == 1536
    assert result["train_s"] > saved["clocks"][1] > saved["clocks"][0] > 0

    calls.clear()  # finished, but its record never written: the rerun trains nothing again
    again = kind.run(suite, cell, shared)
    assert not calls and again["curve"] == result["curve"] and again["env_steps"] == 1536


def expert_suite(task: str, learner: str, settings: str, references: str) -> str:
    """An expert suite of one cell, ``learner`` on ``task`` seed 0, with stable-baselines3's beside."""
    return f"""
name = "expert-peer-test"
title = "{learner} on {task}, apprentice's and stable-baselines3's"
kind = "expert"

[grid]
task = ["{task}"]
learner = ["{learner}"]
seed = [0]

[settings.{learner}]
{settings}

[references]
{references}

[[peers]]
lib = "stable-baselines3"
learners = ["{learner}"]
"""


EXPERTS = expert_suite(
    "Pendulum-v1",
    "td3",
    'steps = 1000\ntime = "5m"\ntarget_fraction = 100.0\neval_every = 500',
    "eval_episodes = 2\nexpert_score = -150.0",
)


def peer_cells(tmp_path: Path, text: str) -> tuple[Any, list[Any], Any, dict[str, Any]]:
    """The suite of ``text``, its cells (ours, then stable-baselines3's), its kind and references."""
    path = tmp_path / "suite.toml"
    path.write_text(text)
    suite = load_suite(path)
    cells = suite.cells(peers=["stable-baselines3"])
    kind = kinds.get("expert")
    return suite, cells, kind, kind.prepare(suite, cells[0], None)


def test_a_stable_baselines3_expert_cell_keeps_the_same_budget(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys

    suite, (_, cell), kind, shared = peer_cells(tmp_path, EXPERTS)
    with pytest.raises(Exception, match="--peer stable-baselines3="):
        kind.run(suite, cell, shared)  # no Python given for it
    monkeypatch.setenv(kinds.PEER_PYTHON.format(lib="STABLE_BASELINES3"), sys.executable)
    result = kind.run(suite, cell, shared)
    # the target (100 x -150, far below any return) is met at the first evaluation; the run
    # stops at the next step (stable-baselines3 stops a run only from a step's callback)
    assert result["stopped"] == "target" and result["env_steps"] == 501
    assert [e["env_steps"] for e in result["target_evaluations"]] == [500]
    assert result["normalized"] == pytest.approx(
        (result["return"] - shared["random"]) / (shared["expert"] - shared["random"])
    )
    assert result["peer_version"] and result["train_s"] > 0


def test_an_expert_suite_refuses_a_peer_it_cannot_run(tmp_path: Path) -> None:
    path = tmp_path / "suite.toml"
    path.write_text(EXPERTS.replace('learners = ["td3"]', 'learners = ["td3=acktr"]'))
    with pytest.raises(UserError) as refused:
        load_suite(path)
    assert str(refused.value) == (
        f"{path}: [[peers]] stable-baselines3 has no 'acktr' here; it runs auto, ppo, a2c, "
        "trpo, dqn, sac, td3, crossq"
    )
    path.write_text(EXPERTS.replace('learners = ["td3"]', 'learners = ["td3=ppo"]'))
    with pytest.raises(UserError, match=r"rl-zoo has no ppo settings for Pendulum-v1 \(bench/"):
        load_suite(path)  # the zoo's table has no PPO entry for Pendulum: refused before any cell
    path.write_text(EXPERTS.replace("eval_every = 500", "eval_every = 500\npeer_settings = 'sb3'"))
    with pytest.raises(UserError, match=r"\[settings.td3\]: peer_settings 'sb3': give rl-zoo or"):
        load_suite(path)


SAME_SETTINGS = expert_suite(
    "CartPole-v1",
    "ppo",
    "steps = 3000\ntarget_fraction = 0.01\nstop_at_target = false\neval_every = 0.3\n"
    'peer_settings = "apprentice"\nset = ["learning_rate=0.002"]',
    "eval_episodes = 3",
)


def test_a_stable_baselines3_cell_trains_with_the_apprentice_cells_settings(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys

    suite, (ours, theirs), kind, shared = peer_cells(tmp_path, SAME_SETTINGS)
    monkeypatch.setenv(kinds.PEER_PYTHON.format(lib="STABLE_BASELINES3"), sys.executable)
    records = [kind.run(suite, cell, shared) for cell in (ours, theirs)]
    for record in records:
        # 32 copies x 32 steps a rollout on both sides: the same 3 rollouts, each one checked
        # after its update (900 steps, 30% of the cell's, have passed since the last check)
        assert record["env_steps"] == 3072 and record["stopped"] == "budget"
        assert [e["env_steps"] for e in record["target_evaluations"]] == [1024, 2048, 3072]
        assert record["normalized"] == pytest.approx(
            (record["return"] - shared["random"]) / (shared["expert"] - shared["random"])
        )
        # the target (1% of 500) is met at the first check; training went on to the budget
        assert record["target_reached"] == "yes" and record["steps_to_target"] == 1024
        assert 0 < record["time_to_target_s"] < record["train_s"] - record["eval_s"]
        assert record["steps_per_second"] > 0 and 0 < record["simulator_limit_fraction"] < 1
    settings = json.loads(records[1]["peer_settings"])
    assert records[1]["peer_settings_from"] == "apprentice's config"
    assert settings["n_envs"] == 32 and settings["learning_rate"] == "lin_0.002"  # the --set
    assert settings["policy_kwargs"]["net_arch"] == {"pi": [64, 64], "vf": [64, 64]}


def test_a_cell_takes_its_share_of_the_cores(monkeypatch: pytest.MonkeyPatch) -> None:
    from apprentice.bench.executor import cell_threads

    monkeypatch.delenv("APPRENTICE_THREADS", raising=False)  # the suite's own cap (conftest)
    cores = len(os.sched_getaffinity(0))
    assert cell_threads(None, 1) == cores
    assert cell_threads(None, cores) == 1
    assert cell_threads(None, None) == 1  # one worker per core
    assert cell_threads("127.0.0.1:6379", 1) == 1  # a cluster's cell has its one CPU


def test_a_driver_capped_by_apprentice_threads_caps_its_cells(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from apprentice.bench.executor import cell_threads

    monkeypatch.setattr(os, "sched_getaffinity", lambda _pid: {0, 1, 2, 3})
    monkeypatch.setenv("APPRENTICE_THREADS", "1")
    assert cell_threads(None, 1) == 1  # a second suite beside this one keeps a core
    monkeypatch.setenv("APPRENTICE_THREADS", "8")
    assert cell_threads(None, 2) == 2  # the cap never raises a cell's share
    monkeypatch.setenv("APPRENTICE_THREADS", "two")
    with pytest.raises(UserError, match="APPRENTICE_THREADS='two': give a whole number"):
        cell_threads(None, 1)


def _first_cell(tmp_path: Path, text: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The result of the first cell of the suite ``text``, run here, and its group's shared."""
    path = tmp_path / "suite.toml"
    path.write_text(text)
    suite = load_suite(path)
    cell = suite.cells()[0]
    kind = kinds.get(suite.kind)
    assert kind.prepare is not None
    shared = kind.prepare(suite, cell, None)
    return kind.run(suite, cell, shared), shared


EVD = """
name = "evd-test"
title = "MaxEnt IRL on a small object world"
kind = "evd"

[grid]
task = ["apprentice/ObjectWorld-v0"]
learner = ["maxent"]
demos = [16]
seed = [1]

[settings.maxent]
set = ["iterations=20"]

[references]
env_kwargs = { size = 8, n_objects = 12 }
"""


def test_an_evd_cell_learns_on_its_seeds_world_as_apprentice_train_does(tmp_path: Path) -> None:
    import gymnasium as gym

    from apprentice.config import build_config
    from apprentice.data import collect
    from apprentice.irl.maxent import MaxEntConfig, expected_value_difference, maxent_irl
    from apprentice.rl.planning import optimal_policy

    result, _ = _first_cell(tmp_path, EVD)

    env = gym.make("apprentice/ObjectWorld-v0", size=8, n_objects=12, layout_seed=1)
    mdp = env.unwrapped.mdp  # type: ignore[attr-defined]
    demos = collect(optimal_policy(mdp), env, n_episodes=16, seed=1, deterministic=True)
    env.close()
    alone = maxent_irl(mdp, demos, build_config(MaxEntConfig, ["iterations=20"]), seed=1)
    evd = expected_value_difference(mdp, alone.reward.table)
    assert result["evd"] == pytest.approx(evd, rel=1e-9)  # the world of the cell's seed
    assert 0.0 < result["score"] <= 1.0
    assert result["score"] == pytest.approx(1.0 - evd / result["optimal_value"])


NEAT = """
name = "neat-test"
title = "NEAT-IRL on a 3x3 grid"
kind = "irl"

[grid]
task = ["corner"]
learner = ["neat-irl"]
demos = [2]
seed = [3]

[settings.neat-irl]
set = ["population_size=10", "generations=2"]

[references]
metrics = "optimal-actions"

[references.worlds.corner]
env = "apprentice/GridWorld-v0"
size = 3
actions = 5
goals = [[0, 2]]
features = "goal-distance"
horizon = 2
"""


def test_an_irl_cell_learns_on_its_world_as_apprentice_train_does(tmp_path: Path) -> None:
    from apprentice.config import build_config
    from apprentice.data import Dataset, collect
    from apprentice.envs import make
    from apprentice.irl.neat_irl import NEATIRLConfig, neat_irl
    from apprentice.rl.planning import expert_agreement, optimal_policy

    result, _ = _first_cell(tmp_path, NEAT)

    world = {"size": 3, "actions": 5, "goals": [[0, 2]], "features": "goal-distance"}
    with make("apprentice/GridWorld-v0", **world, horizon=2) as env:
        mdp = env.unwrapped.mdp  # type: ignore[attr-defined]
        demos = collect(optimal_policy(mdp), env, n_episodes=2, seed=3, deterministic=True)
        dataset = Dataset.from_trajectories(demos, env=env)
    config = build_config(NEATIRLConfig, ["population_size=10", "generations=2"])
    alone = neat_irl(mdp, dataset, config, seed=3, progress=False)
    # the world of its task, the demonstrations of its seed, the learner's own figures beside
    assert result["score"] == result["optimal_share"] == expert_agreement(mdp, alone.policy)
    assert result["expert_agreement"] == result["score"]  # NEAT-IRL's own figure agrees
    assert result["agreement"] == alone.agreement and result["generations"] == 2
    assert result["goals_demonstrated"] == 1 and result["train_s"] > 0.0
    assert "random" not in result  # the share itself: no normalization asked


CAR = """
name = "car-test"
title = "Apprenticeship learning on the sensor car, one RL step"
kind = "irl"

[grid]
task = ["car"]
learner = ["max-margin"]
demos = [1]
seed = [0]

[settings.max-margin]
algo = "apprenticeship"
set = ["method=max-margin", "discount=0.99", "max_iterations=1", "rl_steps=1024", "mc_episodes=1", "learner.n_envs=4", "learner.batch_size=64"]

[references]
expert = "scripted:sensor-car"
normalize = true
eval_episodes = 2

[references.worlds.car]  # 200 steps an episode (1,000 in the suite)
env = "apprentice/SensorCar-v0"
max_episode_steps = 200

[references.conditions.jittered]
random_start = true
"""


def test_an_apprenticeship_cell_keeps_its_margins_and_the_true_return(
    tmp_path: Path, apprenticeship_envs: list[dict[str, Any]]
) -> None:
    result, shared = _first_cell(tmp_path, CAR)

    demo = shared["demos"].trajectories[0]
    assert demo.truncated and len(demo) == 200  # scripted:sensor-car does not crash
    # the world's settings make every env the training makes; learner.* set the RL step's
    assert apprenticeship_envs and all(kw["max_episode_steps"] == 200 for kw in apprenticeship_envs)
    assert (result["learner"]["n_envs"], result["learner"]["batch_size"]) == (4, 64)
    assert result["score"] == pytest.approx(
        (result["return"] - result["random"]) / (result["expert"] - result["random"])
    )
    assert result["iterations"] == 1 and len(result["margins"]) == 2
    assert result["final_margin"] == result["margins"][-1] and len(result["gains"]) == 1
    assert result["mixture_distance"] >= 0.0 and result["env_steps"] == 1024
    assert 0.0 <= result["terminated_rate"] <= 1.0
    assert 0.0 <= result["jittered_terminated_rate"] <= 1.0 and "jittered_return" in result
    assert "headline" not in result and "jittered_headline" not in result


def test_an_irl_suite_refuses_a_bad_learner_field_in_one_line(tmp_path: Path) -> None:
    path = tmp_path / "suite.toml"
    path.write_text(CAR.replace("learner.n_envs=4", "learner.n_env=4"))
    with pytest.raises(UserError, match="PPOConfig has no field 'n_env'") as caught:
        load_suite(path)
    assert str(caught.value).startswith(str(path)) and "\n" not in str(caught.value)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("goals = [[0, 2]]", "goal = [[0, 2]]"), "task 'corner': GridWorldConfig: unknown field"),
        (('env = "apprentice/GridWorld-v0"', 'env = "CartPole-v1"'), "CartPole-v1 refuses"),
        (('task = ["corner"]', 'task = ["CartPole-v1"]'), "CartPole-v1 has no known dynamics"),
        (
            ('metrics = "optimal-actions"', 'expert = "human"'),
            "expert is 'optimal' or 'scripted:NAME'",
        ),
        (('learner = ["neat-irl"]', 'learner = ["bc"]'), "learner 'bc': unknown reward-learning"),
        (
            ("[settings.neat-irl]", '[settings.neat-irl]\nalgo = "neat"'),
            "learner 'neat-irl': unknown",
        ),
        (('metrics = "optimal-actions"', "normalize = 1"), "normalize is true or false"),
    ],
)
def test_an_irl_suite_refuses_bad_input_in_one_line(
    tmp_path: Path, edit: tuple[str, str], message: str
) -> None:
    path = tmp_path / "suite.toml"
    path.write_text(NEAT.replace(*edit))
    with pytest.raises(UserError, match=message) as caught:
        load_suite(path)
    assert str(caught.value).startswith(str(path)) and "\n" not in str(caught.value)


ROWS = """
name = "rows-test"
title = "reference policies beside BC and a warm-started GAIL on CartPole"
kind = "imitation"
columns = ["return", "of_expert", "start_return"]

[grid]
task = ["CartPole-v1"]
learner = ["expert", "random", "always-left", "bc", "gail-bc"]
demos = [2]
seed = [0]

[settings.expert]
policy = "expert"

[settings.random]
policy = "random"

[settings.always-left]
policy = "constant:0"

[settings.bc]
set = ["epochs=5"]

[settings.gail-bc]
algo = "gail"
steps = 256
set = [
    "learner.n_envs=4", "learner.n_steps=32", "learner.batch_size=64", "learner.n_epochs=1",
    "disc_batch_size=32", "bc=default", "bc.epochs=5",
]

[references]
expert = "scripted:cartpole"
demo_episodes = 2
eval_episodes = 3
"""


def test_reference_rows_and_a_warm_start_are_scored_as_the_learners_are(tmp_path: Path) -> None:
    from apprentice.bench.report import _column, build

    path = tmp_path / "suite.toml"
    path.write_text(ROWS)
    suite = load_suite(path)
    kind = kinds.get("imitation")
    cells = suite.cells()
    shared = kind.prepare(suite, cells[0], None)
    got = {str(c.params["learner"]): kind.run(suite, c, shared) for c in cells}

    expert, rnd, left = got["expert"], got["random"], got["always-left"]
    assert expert["return"] == shared["expert"] and expert["normalized"] == 1.0
    assert expert["of_expert"] == 1.0 and expert["train_s"] == 0.0 and expert["env_steps"] == 0
    assert rnd["return"] == shared["random"] and rnd["normalized"] == 0.0  # the 0 of the score
    assert 8 <= left["return"] <= 11 and left["mean_length"] == left["return"]  # falls at once
    assert all(r["eval_s"] > 0 and "figures" not in r for r in (expert, rnd, left))

    bc, gail = got["bc"], got["gail-bc"]
    assert bc["figures"]["bc"]["epochs"] == 5 and "start_return" not in bc
    assert gail["env_steps"] >= 256 and gail["figures"]["learner"]["n_envs"] == 4
    start = {k.removeprefix("start_"): v for k, v in gail.items() if k.startswith("start_")}
    assert {"return", "mean_length", "normalized", "of_expert", "eval_s"} <= set(start)
    assert start["normalized"] == (start["return"] - rnd["return"]) / (
        expert["return"] - rnd["return"]
    )

    records = [
        {"cell": dict(c.params), "key": c.key, "status": "ok", "result": got[c.params["learner"]]}
        for c in cells
    ]
    lines = build(suite.to_dict(), records, render=False).markdown().splitlines()
    header = next(line for line in lines if line.startswith("| task |")).split(" | ")
    rows = {line.split(" | ")[1]: line.split(" | ") for line in lines if "| CartPole-v1 |" in line}
    assert list(rows) == ["expert", "random", "always-left", "bc", "gail-bc"]  # the grid's order
    column = header.index("apprentice: start_return")  # its BC pretraining alone
    assert rows["gail-bc"][column] == _column([start["return"]]) and rows["bc"][column] == ""


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (
            'policy = "expert"\nalgo = "bc"',
            r"\[settings.row\] policy is scored as it is, with no 'algo'",
        ),
        (
            'policy = "constant:7"',
            r"\[settings.row\] policy on CartPole-v1: constant:7: not an action",
        ),
        ('policy = "human"', r"\[settings.row\] policy: expert, random, constant:ACTION"),
        (
            'tasks = ["Acrobot-v1"]',
            r"\[settings.row\] tasks: a list of the grid's tasks \(CartPole",
        ),
    ],
)
def test_a_reference_row_or_a_row_s_tasks_refused_in_one_line(
    tmp_path: Path, settings: str, message: str
) -> None:
    path = tmp_path / "suite.toml"
    path.write_text(
        'name = "bad"\ntitle = "bad"\nkind = "imitation"\n[grid]\ntask = ["CartPole-v1"]\n'
        f'learner = ["row"]\ndemos = [1]\nseed = [0]\n[settings.row]\n{settings}\n'
    )
    with pytest.raises(UserError, match=message) as caught:
        load_suite(path)
    assert "\n" not in str(caught.value) and str(path) in str(caught.value)


SAFE_DEFAULTS = """
name = "safe-defaults-test"
title = "MountainCar-v0 with the safe defaults"
kind = "expert"

[grid]
task = ["MountainCar-v0"]
learner = ["auto"]
seed = [0]

[settings."*"]
preset = "none"
steps = 512

[references]
eval_episodes = 1
"""


def test_an_expert_cell_with_preset_none_trains_the_safe_defaults(tmp_path: Path) -> None:
    path = tmp_path / "suite.toml"
    path.write_text(SAFE_DEFAULTS)
    suite = load_suite(path)
    (cell,) = suite.cells()
    kind = kinds.get("expert")
    shared = kind.prepare(suite, cell, None)
    record = kind.run(suite, cell, shared)
    # MountainCar-v0's preset is DQN; the safe default for discrete actions is PPO, and the
    # score is still held to the preset's published reference
    assert record["algo"] == "ppo" and record["env_steps"] >= 512
    assert shared["expert"] == -100.8  # rl-zoo's DQN on MountainCar-v0
    path.write_text(SAFE_DEFAULTS.replace('preset = "none"', 'preset = "tuned"'))
    with pytest.raises(UserError, match=r"\[settings.\*\]: preset 'tuned': give auto or none"):
        load_suite(path)
