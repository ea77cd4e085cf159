"""The ``teams`` kind: one team of the pursuit game, trained as ``apprentice train teams`` trains it.

A cell's ``learner`` names a row, and ``[settings.ROW]`` says what the row is:

- a training (the default): an ``apprentice train teams`` run
  (:func:`apprentice.runs.teams.train_teams`) with ``team`` first, for ``rounds`` rounds (1 by
  default), with the run's fields (``steps``, ``human_learner``, ``human_set``, ``opponent``,
  ...: :data:`RUN_FIELDS`) and the game's (``game``, what ``--env-set`` sets); the row's policy
  is its last round's;
- a player: ``player = NAME``, a scripted strategy of ``team`` (``evader``, ``chase``,
  ``collaborative``) or ``random``, played as it is;
- the optimum: ``player = "best-response"``, Team Human's exact best response to
  ``computer_start`` (:func:`apprentice.envs.pursuit.best_response`); its win rate is the
  solver's value over the same new games.

A row is scored by the share of ``eval_episodes`` new games (game ``i`` reset with seed
1,000,000 ``+ i``, most likely actions) its team wins against the other team's start player:
the ``returns`` metric's ``success_rate`` (:mod:`apprentice.eval.metrics`), the games of a
training's win-rate matrix. ``against`` adds
the share won against other players (``won_vs_NAME``; ``after``: the policy of the cell the row
runs after). ``exact`` adds, for a computer team, its ``exploitability`` (the exact best
response's win rate against it), and for a human team the ``best_response``'s win rate and the
``fraction_of_best`` reached. A training's record holds its win-rate matrix (``matrix``: Team
Human's share of games won, every policy of each team against every one of the other) and each
computer policy's exploitability when ``exact``.

An imitation learner learns from recorded games: ``demos = "after"``, games of the policy of the
cell the row runs after (``[after]``; ``won_only`` keeps the won ones: BC on the PPO row's won
games), or ``demos = NAME``, games of the team's scripted strategy NAME; ``demo_games`` games
against the other team's start player. A cell leaves its policy (``policy/``, and
``player.json`` naming its team) for the cells that run after it, and a training its run's
``teams.json`` and ``matrix.md``.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from apprentice.bench.kinds.common import cell_folder
from apprentice.bench.suite import CellKind, register_kind
from apprentice.errors import UserError

if TYPE_CHECKING:
    from apprentice.bench.suite import Cell, Suite
    from apprentice.envs.pursuit import PursuitConfig

ENV_ID = "apprentice/PursuitEvasion-v0"
EVAL_GAMES = 1000
DEMO_SEED = 7
"""Recorded game ``i`` is reset with seed ``DEMO_SEED + seed + i`` (never an evaluation's)."""
RUN_FIELDS = (
    "rounds",
    "steps",
    "opponent",
    "human_learner",
    "computer_learner",
    "human_set",
    "computer_set",
    "human_start",
    "computer_start",
    "human_players",
    "computer_players",
    "warm_start",
)
"""Fields of :class:`~apprentice.runs.teams.TeamsArgs` a row sets, as ``train teams`` options."""
PLAYERS = ("random", "best-response")
"""Players that are no strategy of :mod:`apprentice.envs.pursuit.strategies`."""
TEAMS_SETTINGS = {
    "team": "the row's team: human (default) or computer; a training's first team",
    "player": "no training: a scripted strategy of the team, random, or best-response (Team "
    "Human's exact best response to computer_start)",
    **{k: f"as `apprentice train teams --{k.replace('_', '-')}`" for k in RUN_FIELDS},
    "game": "fields of the game, a table (`--env-set`: width, n_humans, computer_speeds, "
    "joint_action, ...)",
    "exact": "add the exact best response's figures (exploitability; one human, the default "
    "game's size at most)",
    "demos": "an imitation learner's recorded games: after (the policy of the cell it runs "
    "after) or a scripted strategy of the team",
    "demo_games": "games recorded (default 4000)",
    "won_only": "keep only the recorded games the team won",
    "against": "more opponents to score against: strategies of the other team, or after",
    "eval_games": "new games of this row's scores (default: [references] eval_episodes)",
}
TEAMS_REFERENCES = {
    "eval_episodes": f"new games of each score (default {EVAL_GAMES}); game i is reset with "
    "seed 1,000,000 + i, as in `train teams`' win-rate matrix",
}


def _other(team: str) -> str:
    return "computer" if team == "human" else "human"


def _game(given: Mapping[str, Any]) -> PursuitConfig:
    from apprentice.envs.pursuit import PursuitConfig

    game = given.get("game", {})
    if not isinstance(game, Mapping):
        raise UserError("game is a table of the game's fields, e.g. game = { width = 10 }")
    try:
        return PursuitConfig().replace(**game)
    except (TypeError, UserError) as exc:
        raise UserError(f"game: {exc}") from exc


def _start(given: Mapping[str, Any], team: str) -> str:
    """The start player of ``team``: the row's ``TEAM_start`` or ``train teams``' default."""
    from apprentice.runs.teams import TeamsArgs

    return str(given.get(f"{team}_start", getattr(TeamsArgs(), f"{team}_start")))


def _args(given: Mapping[str, Any], seed: int, games: int, demos: str | None) -> Any:
    """The :class:`~apprentice.runs.teams.TeamsArgs` of a training row."""
    from apprentice.runs.teams import TeamsArgs

    fields: dict[str, Any] = {"rounds": 1, **{k: given[k] for k in RUN_FIELDS if k in given}}
    for key in ("human_set", "computer_set"):
        fields[key] = tuple(fields.get(key, ()))
    team = str(given.get("team", "human"))
    if demos is not None:
        fields[f"{team}_demos"] = demos
    return TeamsArgs(
        first=team,
        seed=seed,
        eval_games=games,
        exact=bool(given.get("exact", False)),
        env_kwargs=dict(given.get("game", {})),
        **fields,
    )


def _scored_team(given: Mapping[str, Any]) -> str:
    """The team of the row's policy: a training's last round's."""
    team = str(given.get("team", "human"))
    rounds = int(given.get("rounds", 1))
    return team if given.get("player") is not None or rounds % 2 else _other(team)


def _check_teams(suite: Suite, where: str) -> None:
    for key in TEAMS_REFERENCES:
        value = suite.references.get(key, 1)
        if not isinstance(value, int) or value < (key == "eval_episodes"):
            raise UserError(f"{where}: [references] {key} must be a whole number")
    for row in dict.fromkeys(suite.grid.get("learner", ()) + suite.quick.get("learner", ())):
        try:
            _check_row(suite, row, suite.settings_for(row))
        except UserError as exc:
            raise UserError(f"{where}: [settings.{row}] {exc}") from exc


def _check_row(suite: Suite, row: str, given: Mapping[str, Any]) -> None:
    """One row's mistakes, each a one-line error."""
    from apprentice import registry
    from apprentice.envs.pursuit import team_player
    from apprentice.envs.pursuit.exact import unsolvable
    from apprentice.runs.teams import TEAMS, check

    team = given.get("team", "human")
    if team not in TEAMS:
        raise UserError(f"team {team!r}: give human or computer")
    config = _game(given)
    for key in ("human_set", "computer_set", "against"):
        items = given.get(key, [])
        if not isinstance(items, list) or not all(isinstance(i, str) for i in items):
            raise UserError(f"{key} is a list of text, e.g. {key} = ['n_envs=64']")
    for key in ("rounds", "steps", "demo_games", "eval_games"):
        if key in given and (not isinstance(given[key], int) or given[key] < 1):
            raise UserError(f"{key} must be a whole number >= 1")
    player, after = given.get("player"), bool(suite.after.get(row))
    scored = _scored_team(given)
    left = _after_team(suite, row)
    uses = []  # what the row does with the policy of the cell it runs after, as which team
    if given.get("demos") == "after":
        uses.append(("records its games", team))
    if "after" in given.get("against", []):
        uses.append(("plays against it", _other(scored)))
    for use, wanted in uses if left is not None else ():
        if left == "best-response":
            raise UserError(
                "the cell it runs after is the exact best response, which leaves no policy"
            )
        if left != wanted:
            raise UserError(
                f"it {use} as Team {str(wanted).capitalize()}, and the cell it runs after "
                f"([after]) leaves a Team {str(left).capitalize()} policy"
            )
    if given.get("exact") or player == "best-response":
        reason = unsolvable(config)
        if reason is not None:
            raise UserError(f"exact: {reason}; drop exact, or play a game the solver solves")
    if player is not None:
        own = suite.settings.get(row, {})  # a suite's "*" may give every row a budget
        trains = [k for k in (*RUN_FIELDS, "demos") if k in own and not k.endswith("_start")]
        if trains:
            raise UserError(f"a player row trains nothing: drop {trains[0]}")
        if player == "best-response" and team != "human":
            raise UserError("best-response is Team Human's: give team = 'human'")
        if player not in PLAYERS:
            team_player(config, team, player)
    else:
        demos = given.get("demos")
        args = _args(given, 0, 1, None if demos is None else "recorded")
        learner = args.of(team, "learner")
        if demos is not None and learner in registry.names("learner"):
            raise UserError(f"demos: {team}_learner {learner} is an RL learner; it needs none")
        if demos == "after" and not after:
            raise UserError("demos = 'after' needs [after]: the cell whose policy is recorded")
        if demos is not None and demos != "after":
            team_player(config, team, demos)
        check(args, demos_later=True)
    for name in given.get("against", []):
        if name == "after" and not after:
            raise UserError("against 'after' needs [after]: the cell whose policy plays")
        if name != "after":
            team_player(config, _other(scored), name)


def _after_team(suite: Suite, row: str) -> str | None:
    """The team whose policy the first cell ``row`` runs after leaves (None: no ``[after]``).

    ``best-response`` where that cell is the exact best response, which leaves no policy.
    """
    changes = suite.after.get(row, ())
    if not changes:
        return None
    given = suite.settings_for(str(changes[0].get("learner", row)))
    if given.get("player") == "best-response":
        return "best-response"
    return _scored_team(given)


def _acting(config: PursuitConfig, team: str, spec: str, seed: int) -> Any:
    """A :class:`~apprentice.nn.policy.Policy` playing ``team`` as ``spec`` in the joint game.

    A saved team policy plays through its :class:`~apprentice.envs.pursuit.Player` (joint,
    shared-parameter or joint-action policies alike), its most likely actions.
    """
    from apprentice.envs.pursuit import PursuitVectorEnv, team_player
    from apprentice.nn import RandomPolicy
    from apprentice.nn.policy import FunctionPolicy

    cfg = config.replace(team=team, decentralised=False, joint_action=False)
    env = PursuitVectorEnv(1, cfg)
    spaces = env.single_observation_space, env.single_action_space
    if spec == "random":
        return RandomPolicy(*spaces, seed=seed)
    return FunctionPolicy(team_player(cfg, team, spec, greedy=True), *spaces)


def _won(
    suite: Suite, cell: Cell, config: PursuitConfig, team: str, spec: str, against: str
) -> dict[str, float]:
    """``spec``'s figures as ``team`` against ``against``: the ``returns`` metric's.

    One env copy per game, so that game ``i`` is reset with seed ``eval_seed + i``: the games
    of the run's win-rate matrix (:func:`~apprentice.envs.pursuit.envs.play_games`).
    """
    from apprentice.envs.pursuit.envs import EVAL_SEED
    from apprentice.eval import metric

    env = {
        **dict(cell.settings.get("game", {})),
        "team": team,
        _other(team): against,
        "decentralised": False,
        "joint_action": False,
    }
    games = _games(suite, cell)
    policy = _acting(config, team, spec, int(cell.params.get("seed", 0)))
    measured = metric("returns").measure(
        policy, ENV_ID, games, n_envs=games, seed=EVAL_SEED, deterministic=True, **env
    )
    return measured.figures


def _games(suite: Suite, cell: Cell) -> int:
    return int(cell.settings.get("eval_games", suite.references.get("eval_episodes", EVAL_GAMES)))


def _input_player(cell: Cell) -> tuple[str, str]:
    """The team and player the cell this one runs after left (its first dependency)."""
    if not cell.inputs:
        raise UserError(f"{cell.label}: no output of a cell it runs after ([after])")
    folder = Path(cell.inputs[0])
    left = json.loads((folder / "player.json").read_text())
    if left["player"] == "best-response":
        raise UserError(f"{cell.label}: the exact best response plays no game here")
    spec = str(folder / "policy") if left["player"] == "policy" else str(left["player"])
    return str(left["team"]), spec


def _record_games(
    cell: Cell, config: PursuitConfig, team: str, spec: str, path: Path
) -> dict[str, int]:
    """Recorded games of ``spec`` as ``team`` against the other team's start, into ``path``."""
    from apprentice.data import Dataset, collect, save_dataset
    from apprentice.envs.pursuit import PursuitVectorEnv

    given = cell.settings
    against = _start(given, _other(team))
    cfg = config.replace(team=team, decentralised=False, joint_action=False)
    cfg = cfg.replace(**{_other(team): against})
    games = int(given.get("demo_games", 4000))
    env = PursuitVectorEnv(min(games, 64), cfg)
    seed = DEMO_SEED + int(cell.params.get("seed", 0))
    policy = _acting(cfg, team, spec, seed)
    trajs = collect(policy, env, n_episodes=games, seed=seed, deterministic=True, record_infos=True)
    if given.get("won_only"):
        trajs = [t for t in trajs if t.infos and t.infos[-1]["won"]]
        if not trajs:
            raise UserError(f"{cell.label}: none of the {games} recorded games was won")
    name = "the policy it runs after" if given.get("demos") == "after" else spec
    data = Dataset.from_trajectories(trajs, env=env, env_id=ENV_ID, expert=name)
    save_dataset(data, path, overwrite=True)
    return {"demo_games": games, "demo_episodes": len(trajs), "demo_steps": data.n_steps}


def _train(
    suite: Suite, cell: Cell, config: PursuitConfig, base: Path, out: Path
) -> tuple[str, str, dict[str, Any]]:
    """A training row: the ``train teams`` run in ``base``; its last policy copied to ``out``."""
    from apprentice.runs.teams import player_label, train_teams

    given = cell.settings
    team = str(given.get("team", "human"))
    figures: dict[str, Any] = {}
    demos = None
    if given.get("demos") is not None:
        demos = str(base / "games")
        if given["demos"] == "after":
            theirs, spec = _input_player(cell)
            if theirs != team:
                raise UserError(
                    f"{cell.label}: demos = 'after' records Team {team.capitalize()}'s games, "
                    f"and the cell it runs after left a Team {theirs.capitalize()} policy"
                )
        else:
            spec = str(given["demos"])
        figures.update(_record_games(cell, config, team, spec, Path(demos)))
    args = _args(given, int(cell.params.get("seed", 0)), _games(suite, cell), demos)
    run = base / "run"
    resume = (run / "teams.json").is_file() and (run / "args.json").is_file()
    data = train_teams(args, run, resume=resume, overwrite=not resume, progress=False)
    last = data["rounds"][-1]
    shutil.copytree(last["policy"], out / "policy")
    for name in ("teams.json", "matrix.md"):
        shutil.copy(run / name, out / name)
    players = data["players"]
    won = [
        [data["won"].get(f"{i},{j}") for j in range(len(players["computer"]))]
        for i in range(len(players["human"]))
    ]
    figures.update(
        env_steps=sum(int(r["env_steps"]) for r in data["rounds"]),
        train_s=sum(float(r["train_s"]) for r in data["rounds"]),
        rounds=[
            {k: r[k] for k in ("round", "team", "env_steps", "train_s")} for r in data["rounds"]
        ],
        matrix={
            "human": [player_label(p, "human") for p in players["human"]],
            "computer": [player_label(p, "computer") for p in players["computer"]],
            "won": won,
        },
    )
    if data["best_response"]:
        figures["exploitabilities"] = {
            player_label(players["computer"][int(j)], "computer"): v
            for j, v in data["best_response"].items()
        }
    return str(last["team"]), str(out / "policy"), figures


def _run_teams(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    """A row's policy (trained, scripted or exact), scored (see the module docstring)."""
    given = cell.settings
    config = _game(given)
    with tempfile.TemporaryDirectory(prefix="apprentice-bench-teams-") as tmp:
        out = Path(cell.output) if cell.output is not None else Path(tmp) / "output"
        out.mkdir(parents=True, exist_ok=True)
        result: dict[str, Any] = {}
        player = given.get("player")
        if player is None:
            base = (cell_folder(cell) or Path(tmp) / "cell").resolve()
            team, spec, result = _train(suite, cell, config, base, out)
        else:
            team, spec = str(given.get("team", "human")), str(player)
        result["team"] = team
        against = _start(given, _other(team))
        if spec == "best-response":
            result["success_rate"] = _exact(suite, cell, config, against)
        else:
            figures = _won(suite, cell, config, team, spec, against)
            result["success_rate"], result["return"] = figures["success_rate"], figures["return"]
            for name in given.get("against", []):
                opponent = _input_player(cell)[1] if name == "after" else name
                won = _won(suite, cell, config, team, spec, opponent)["success_rate"]
                result[f"won_vs_{name}"] = won
            if given.get("exact"):
                result.update(_exact_figures(suite, cell, config, team, spec, result))
        left = "policy" if (out / "policy").is_dir() else spec
        (out / "player.json").write_text(json.dumps({"team": team, "player": left}))
    return result


def _exact(suite: Suite, cell: Cell, config: PursuitConfig, computer: str) -> float:
    """Team Human's exact best response's win rate against ``computer`` over the new games."""
    from apprentice.envs.pursuit import best_response
    from apprentice.runs.teams import eval_starts

    starts = eval_starts(config, _games(suite, cell))
    return float(best_response(config, computer).win_rate(starts))


def _exact_figures(
    suite: Suite,
    cell: Cell,
    config: PursuitConfig,
    team: str,
    spec: str,
    result: Mapping[str, Any],
) -> dict[str, Any]:
    """A computer team's exploitability, or a human team's best response and its fraction.

    A training solved its computer policies already (``exploitabilities``); they are reused.
    """
    known = result.get("exploitabilities", {})
    if team == "computer":
        label = result["matrix"]["computer"][-1] if "matrix" in result else spec
        value = known.get(label)
        return {"exploitability": value if value is not None else _exact(suite, cell, config, spec)}
    against = _start(cell.settings, "computer")
    best = known.get(against)  # the start player's, solved in the run
    if best is None:
        best = _exact(suite, cell, config, against)
    fraction = result["success_rate"] / best if best > 0 else None
    return {"best_response": best, "fraction_of_best": fraction}


register_kind(
    CellKind(
        name="teams",
        summary="a team of the pursuit game, trained as `apprentice train teams` trains it, "
        "scripted, or the exact best response; scored by the share of new games won",
        axes={"learner": str, "seed": int},
        required=("learner", "seed"),
        settings=TEAMS_SETTINGS,
        references=TEAMS_REFERENCES,
        metric="success_rate",
        check=_check_teams,
        run=_run_teams,
        after="records the policy it left as demonstrations (demos = 'after'), or plays it "
        "(against = ['after'])",
    )
)
