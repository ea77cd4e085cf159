"""The ``teams`` kind: every row type of the pursuit suites on a tiny game, end to end on Ray,
its figures consistent with one another; a bad row is refused in one line."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from apprentice.bench import Store, load_suite, run_suite
from apprentice.errors import UserError
from apprentice.nn import load_policy

TINY_PPO = '["n_envs=8", "n_steps=16", "hidden_sizes=16", "n_epochs=1"]'
SUITE = f"""
name = "teams-test"
title = "every row type of the teams kind, on a 4x4 game with one computer"
kind = "teams"
retries = 0

[grid]
learner = ["random", "evader", "optimum", "chase", "ppo", "bc", "gail", "dqn", "iterative",
           "computer-bc", "shared"]
seed = [0]

[after]
chase = "ppo"
bc = "ppo"
gail = "ppo"

[settings."*"]
steps = 512
game = {{ width = 4, height = 4, n_computers = 1, computer_speeds = 2 }}
human_set = {TINY_PPO}
computer_set = {TINY_PPO}

[settings.random]
player = "random"

[settings.evader]
player = "evader"
exact = true

[settings.optimum]
player = "best-response"

[settings.chase]
team = "computer"
player = "chase"
against = ["after", "evader"]
exact = true

[settings.ppo]
exact = true

[settings.bc]
human_learner = "bc"
human_set = ["epochs=2"]
demos = "after"
won_only = true
demo_games = 64

[settings.gail]
human_learner = "gail"
human_set = ["disc_updates=2", "bc.epochs=2", "learner.n_envs=8", "learner.n_steps=16"]
demos = "after"
won_only = true
demo_games = 64

[settings.dqn]
human_learner = "dqn"
human_set = ["n_envs=4", "learning_starts=64", "hidden_sizes=16"]
game = {{ width = 4, height = 4, n_computers = 1, computer_speeds = 2, joint_action = true }}

[settings.iterative]
rounds = 3
exact = true

[settings.computer-bc]
team = "computer"
computer_learner = "bc"
computer_set = ["epochs=2"]
demos = "collaborative"
demo_games = 32

[settings.shared]
human_players = "shared"
game = {{ width = 5, height = 5, n_humans = 2, n_computers = 1, computer_speeds = 2 }}

[references]
eval_episodes = 40
"""


def test_every_row_type_runs_and_its_figures_agree(tmp_path: Path, suite_file: Any) -> None:
    suite = load_suite(suite_file(SUITE))
    store = Store(tmp_path / "out")
    outcome = run_suite(suite, suite.cells(), store, workers=2, progress=False)
    assert (outcome.ran, outcome.failed) == (11, 0), [r.get("error") for r in store.records()]
    keys = {c.params["learner"]: c.key for c in suite.cells()}
    got = {name: store.latest()[key]["result"] for name, key in keys.items()}
    for result in got.values():
        assert 0.0 <= result["success_rate"] <= 1.0

    # the exact optimum bounds every human team, and is what each run solved for chase
    best = got["optimum"]["success_rate"]
    assert got["evader"]["best_response"] == best == got["ppo"]["exploitabilities"]["chase"]
    assert got["chase"]["exploitability"] == best
    assert got["evader"]["fraction_of_best"] == pytest.approx(got["evader"]["success_rate"] / best)
    assert all(got[r]["success_rate"] <= best for r in ("random", "evader", "ppo", "bc"))
    # the same 40 games everywhere: the matrix of a run, the metric, the other team's side
    ppo = got["ppo"]
    assert ppo["matrix"]["human"] == ["evader", "H1"] and ppo["matrix"]["computer"] == ["chase"]
    assert ppo["matrix"]["won"] == [[got["evader"]["success_rate"]], [ppo["success_rate"]]]
    assert got["chase"]["success_rate"] == pytest.approx(1 - got["evader"]["success_rate"])
    assert got["chase"]["won_vs_after"] == pytest.approx(1 - ppo["success_rate"])  # against H1
    assert got["chase"]["won_vs_evader"] == got["chase"]["success_rate"]
    assert ppo["env_steps"] >= 512 and ppo["team"] == "human"
    # imitation from the PPO row's won games (they ran after it), and from scripted games
    for name in ("bc", "gail"):
        assert 1 <= got[name]["demo_episodes"] <= got[name]["demo_games"] == 64
        assert store.latest()[keys[name]]["after"] == [keys["ppo"]]
    assert got["gail"]["env_steps"] >= 512 and got["bc"]["env_steps"] == 0
    bc = got["computer-bc"]
    assert bc["team"] == "computer" and bc["demo_episodes"] == bc["demo_games"] == 32
    assert bc["success_rate"] == pytest.approx(1 - bc["matrix"]["won"][0][1])
    # DQN on the joint action, scored in the game with one action per player
    dqn = load_policy(store.output_folder(keys["dqn"]) / "policy")
    assert dqn.action_space.n == 4
    # three rounds: the matrix, each computer policy's exploitability, Team Human last
    it = got["iterative"]
    assert [r["team"] for r in it["rounds"]] == ["human", "computer", "human"]
    assert it["matrix"]["human"] == ["evader", "H1", "H3"]
    assert set(it["exploitabilities"]) == {"chase", "C2"}
    assert it["success_rate"] == it["matrix"]["won"][2][0]
    assert it["fraction_of_best"] == pytest.approx(it["success_rate"] / best)
    # two humans, one shared-parameter policy, played through its player in the joint game
    assert got["shared"]["success_rate"] == got["shared"]["matrix"]["won"][1][0]


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ('team = "both"', r"\[settings.bad\] team 'both': give human or computer"),
        ('player = "evader"\nrounds = 2', r"\[settings.bad\] a player row trains nothing"),
        ('player = "chase"', r"\[settings.bad\] PursuitConfig.human: 'chase' is neither"),
        ('human_learner = "bc"', r"\[settings.bad\] --human-learner bc: an imitation learner"),
        ('human_learner = "bc"\ndemos = "after"', r"demos = 'after' needs \[after\]"),
        ('demos = "evader"', r"demos: human_learner ppo is an RL learner"),
        ('against = ["after"]', r"against 'after' needs \[after\]"),
        (
            "exact = true\ngame = { n_humans = 2 }",
            r"\[settings.bad\] exact: the exact solver handles one human",
        ),
        ("game = { colour = 1 }", r"\[settings.bad\] game: .*colour"),
    ],
)
def test_a_bad_row_is_refused_in_one_line(
    tmp_path: Path, suite_file: Any, row: str, message: str
) -> None:
    text = f"""
name = "x"
title = "x"
kind = "teams"

[grid]
learner = ["bad"]
seed = [0]

[settings.bad]
{row}
"""
    with pytest.raises(UserError, match=message) as caught:
        load_suite(suite_file(text))
    assert str(caught.value).startswith(f"{tmp_path / 'suite.toml'}: ")
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize(
    ("dep", "row", "message"),
    [
        (
            'player = "evader"',
            'player = "evader"\nagainst = ["after"]',
            r"plays against it as Team Computer, and the cell it runs after \(\[after\]\) leaves "
            r"a Team Human policy",
        ),
        (
            'team = "computer"\nplayer = "chase"',
            'human_learner = "bc"\ndemos = "after"',
            r"records its games as Team Human, and .* leaves a Team Computer policy",
        ),
        ('player = "best-response"', 'against = ["after"]', r"the exact best response, which"),
    ],
)
def test_a_row_that_reads_the_wrong_teams_policy_is_refused_when_the_file_loads(
    suite_file: Any, dep: str, row: str, message: str
) -> None:
    text = f"""
name = "x"
title = "x"
kind = "teams"

[grid]
learner = ["dep", "bad"]
seed = [0]

[after]
bad = "dep"

[settings.dep]
{dep}

[settings.bad]
{row}
"""
    with pytest.raises(UserError, match=message) as caught:
        load_suite(suite_file(text))
    assert "\n" not in str(caught.value)
