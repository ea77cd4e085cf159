"""Both teams of the pursuit game learn, in turn: the pursuit-game thesis's iterative framework.

"An iterative framework that learns policies for one team while holding that of the competitor
fixed": round 1 trains one team against the other team's starting player (a scripted strategy),
round 2 the other team against round 1's policy, and so on, alternating best responses. A round
trains with any RL learner (:func:`~apprentice.runs.expert.train_expert`) or any imitation
learner from that team's demonstrations (:func:`~apprentice.runs.imitation.train_imitation`),
against the other team's latest policy or, fictitious-play style, a mixture of all of its
policies so far (each game draws one). Each round is a run folder of its own under
``rounds/``, saved when it ends; ``resume`` continues an interrupted run after its last finished
round (and finishes an interrupted RL round from its checkpoint), and can add rounds.

After every round its policy plays 1,000 new games (game ``i`` reset with seed
:data:`~apprentice.envs.pursuit.envs.EVAL_SEED` ``+ i``, most likely actions) against every
policy of the other team so far: the win-rate matrix, written as ``matrix.md`` and the heat map
``matrix.png``. With ``exact``, each computer policy's exploitability (Team Human's exact best
response's win rate against it over the same starts, :func:`~apprentice.envs.pursuit.best_response`)
is reported, and each human policy's win rate as a fraction of it; a game the solver cannot
solve (more than one human, random goals, more states than the default game's size allows:
:func:`~apprentice.envs.pursuit.exact.unsolvable`) is refused before anything is trained.
"""

from __future__ import annotations

import dataclasses
import json
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from apprentice import registry
from apprentice._fs import read_json
from apprentice.data import Dataset, Trajectory, load_dataset
from apprentice.envs.pursuit import PursuitConfig, PursuitVectorEnv
from apprentice.envs.pursuit.envs import EVAL_SEED, play_games
from apprentice.envs.pursuit.exact import MAX_STATES, best_response, unsolvable
from apprentice.envs.pursuit.game import observation_bounds
from apprentice.envs.pursuit.players import ego_observations, ego_space, team_player, team_size
from apprentice.errors import DataError, Note, UserError
from apprentice.runs.expert import ExpertArgs, train_expert
from apprentice.runs.folder import RunFolder
from apprentice.runs.imitation import ImitationArgs, train_imitation

ENV_ID = "apprentice/PursuitEvasion-v0"
TEAMS = ("human", "computer")
STATE = "teams.json"


@dataclass(frozen=True, kw_only=True)
class TeamsArgs:
    """The arguments of an iterative two-team run, as its ``args.json`` holds them."""

    rounds: int = 5
    """Rounds of training, alternating between the teams (odd: the first team also trains last)."""
    first: str = "human"
    """The team trained in round 1."""
    steps: int = 2_000_000
    """Game steps of training per round (an RL learner's env steps; a decentralised team's
    learner steps one sub-env per player, so it is given ``steps * players``)."""
    human_learner: str = "ppo"
    """Team Human's learner: an RL learner, or an imitation learner (with ``human_demos``)."""
    computer_learner: str = "ppo"
    """Team Computer's learner."""
    human_demos: str | None = None
    """Recorded games teaching Team Human (any team's recordings: both teams' actions are kept)."""
    computer_demos: str | None = None
    """Recorded games teaching Team Computer."""
    human_start: str = "evader"
    """Team Human's player before it has trained: a strategy or a saved policy folder."""
    computer_start: str = "chase"
    """Team Computer's player before it has trained."""
    opponent: str = "latest"
    """``latest``: a round trains against the other team's latest policy; ``mixture``: against
    all of its policies so far, the starting player included, one drawn per game (fictitious play)."""
    human_players: str = "joint"
    """``joint``: one policy moves the whole team; ``shared``: each player acts on its own view
    with one shared-parameter policy (``decentralised=True``)."""
    computer_players: str = "joint"
    """``joint`` or ``shared``, for Team Computer."""
    human_set: tuple[str, ...] = ()
    """``FIELD=VALUE`` settings of Team Human's learner."""
    computer_set: tuple[str, ...] = ()
    """``FIELD=VALUE`` settings of Team Computer's learner."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Fields of the game (:class:`~apprentice.envs.pursuit.PursuitConfig`): its size, players..."""
    seed: int = 0
    """Round ``r`` trains with seed ``seed + r``."""
    eval_games: int = 1000
    """New games per pair of policies in the win-rate matrix."""
    exact: bool = False
    """Solve each computer policy's exact best response (exploitability); refused for a game the
    solver cannot solve (:func:`~apprentice.envs.pursuit.exact.unsolvable`)."""
    warm_start: bool = True
    """A team's RL learner carries on from its previous round (weights, optimizer, observation
    statistics) against the new opponent; False: every round trains from scratch."""

    def of(self, team: str, name: str) -> Any:
        """The ``human_*`` or ``computer_*`` field ``name``."""
        return getattr(self, f"{team}_{name}")

    def config(self) -> PursuitConfig:
        """The game, checked."""
        game = {k: v for k, v in self.env_kwargs.items() if k not in ("team", "decentralised")}
        return PursuitConfig().replace(**game)


def other(team: str) -> str:
    """The opposing team."""
    return "computer" if team == "human" else "human"


def check(args: TeamsArgs, *, demos_later: bool = False) -> PursuitConfig:
    """Every mistake in ``args`` as one clear error, before anything is written; the game.

    ``demos_later``: the demonstrations named are recorded before the run starts (a bench
    cell's), so only whether they are given is checked.
    """
    if args.rounds < 1 or args.steps < 1 or args.eval_games < 1:
        raise UserError("--rounds, --steps and --eval-games must be at least 1")
    for name, value, allowed in (
        ("--first", args.first, TEAMS),
        ("--opponent", args.opponent, ("latest", "mixture")),
        ("--human-players", args.human_players, ("joint", "shared")),
        ("--computer-players", args.computer_players, ("joint", "shared")),
    ):
        if value not in allowed:
            raise UserError(f"{name} {value!r}: give one of {', '.join(allowed)}")
    config = args.config()
    reason = unsolvable(config) if args.exact else None
    if reason is not None:
        raise UserError(
            f"--exact: {reason}; drop --exact, or play a game it solves: one human "
            f"(--env-set n_humans=1) with fixed goals, at most {MAX_STATES:,} states (the "
            "default 8x8 grid with 2 computers, or a smaller grid or fewer computers)"
        )
    for team in TEAMS:
        learner = args.of(team, "learner")
        demos = args.of(team, "demos")
        rl = learner in registry.names("learner")
        if not rl:
            registry.get(learner, "imitation", "reward")  # an unknown name is an error
            if demos is None:
                raise UserError(
                    f"--{team}-learner {learner}: an imitation learner needs --{team}-demos, "
                    f"recorded games of the pursuit game (apprentice play, demos collect)"
                )
            if not demos_later and not Path(demos).exists():
                raise UserError(f"--{team}-demos {demos}: no such dataset")
        team_player(config, team, args.of(team, "start"))  # a bad name fails before training
        if args.of(team, "players") == "shared" and not rl:
            raise UserError(
                f"--{team}-players shared trains with an RL learner; imitation rounds learn the "
                "joint team (GAIL with one discriminator over the team's joint transitions)"
            )
    return config


def _spec(names: list[str]) -> str | list[str]:
    return names[0] if len(names) == 1 else list(names)


def team_demos(
    dataset: Dataset, team: str, config: PursuitConfig, *, decentralised: bool = False
) -> Dataset:
    """One team's demonstrations from recorded games of either team (their ``infos`` per step).

    Every step the pursuit envs record keeps all players' actions and rewards
    (``info["actions"]``, ``info["rewards"]``), so one recorded game teaches both teams. The
    result has the team's actions (``MultiDiscrete([4] * k)``), its summed reward and
    ``won`` from its side; with ``decentralised``, each player's own view and action, one
    trajectory per player, for a shared-parameter team.
    """
    k = team_size(config, team)
    cols = slice(0, config.n_humans) if team == "human" else slice(config.n_humans, None)
    mine = 1 if team == "human" else 2
    out = []
    for i, traj in enumerate(dataset.trajectories):
        infos = traj.infos or ()
        if len(infos) != len(traj.actions) or any("actions" not in x for x in infos):
            raise DataError(
                f"team_demos: episode {i} of the dataset keeps no players' actions in its infos; "
                "record games with apprentice's pursuit envs (apprentice play, demos collect)"
            )
        actions = np.stack([np.asarray(x["actions"], dtype=np.int64)[cols] for x in infos])
        rewards = np.array([float(np.asarray(x["rewards"])[cols].sum()) for x in infos])
        kept = tuple(dict(x, won=int(x.get("winner", 0)) == mine) for x in infos)
        obs = np.asarray(traj.obs, dtype=np.float32)
        views = (
            [obs] if not decentralised else list(ego_observations(obs, config, team).swapaxes(0, 1))
        )
        for p, view in enumerate(views):
            out.append(
                Trajectory(
                    obs=view,
                    actions=actions if not decentralised else actions[:, p],
                    rewards=rewards,
                    terminated=traj.terminated,
                    truncated=traj.truncated,
                    infos=kept,
                )
            )
    low, high = observation_bounds(config)
    obs_space: Any = (
        ego_space(config, team) if decentralised else spaces.Box(low, high, dtype=np.float32)
    )
    act_space: Any = spaces.Discrete(4) if decentralised else spaces.MultiDiscrete([4] * k)
    meta = dataset.metadata
    return Dataset.from_trajectories(
        out,
        observation_space=obs_space,
        action_space=act_space,
        env_id=meta.env_id,
        expert=f"Team {team.capitalize()} of {meta.expert or 'recorded games'}",
        algorithm=meta.algorithm,
    )


class _State:
    """``teams.json``: the finished rounds and the win-rate matrix, rewritten after each round."""

    def __init__(self, folder: RunFolder, args: TeamsArgs) -> None:
        self.folder = folder
        file = folder.path / STATE
        data: Any = read_json(file, hint="start again with --overwrite") if file.is_file() else {}
        if not isinstance(data, dict):
            raise DataError(f"{file}: not a teams run's state; start again with --overwrite")
        self.rounds: list[dict[str, Any]] = list(data.get("rounds", []))
        self.players: dict[str, list[dict[str, Any]]] = data.get("players") or {
            "human": [{"name": args.human_start, "path": args.human_start, "round": 0}],
            "computer": [{"name": args.computer_start, "path": args.computer_start, "round": 0}],
        }
        self.won: dict[str, float] = dict(data.get("won", {}))
        """``"i,j"`` -> Team Human policy ``i``'s win rate against Team Computer policy ``j``."""
        self.exact: dict[str, float] = dict(data.get("best_response", {}))
        """Computer policy ``j`` -> its exploitability (the exact best response's win rate)."""

    def save(self) -> None:
        self.folder.write_json(
            STATE,
            {
                "rounds": self.rounds,
                "players": self.players,
                "won": self.won,
                "best_response": self.exact,
            },
        )

    def matrix(self) -> np.ndarray:
        h, c = len(self.players["human"]), len(self.players["computer"])
        out = np.full((h, c), np.nan)
        for key, value in self.won.items():
            i, j = map(int, key.split(","))
            if i < h and j < c:
                out[i, j] = value
        return out


def player_label(player: dict[str, Any], team: str) -> str:
    """A player's name in the matrix: its own before training, ``H3`` for round 3's human."""
    return player["name"] if player["round"] == 0 else f"{team[0].upper()}{player['round']}"


def _evaluate(state: _State, config: PursuitConfig, args: TeamsArgs, progress: bool) -> None:
    """Fill the win-rate matrix's missing entries, and the exact best responses if asked."""
    humans, computers = state.players["human"], state.players["computer"]
    for i, h in enumerate(humans):
        for j, c in enumerate(computers):
            key = f"{i},{j}"
            if key not in state.won:
                won = play_games(config, h["path"], c["path"], args.eval_games)
                state.won[key] = float(won.mean())
    if not args.exact or not exact_possible(config):
        return
    starts = eval_starts(config, args.eval_games)
    for j, c in enumerate(computers):
        if str(j) not in state.exact:
            br = best_response(config, c["path"], progress=progress)
            state.exact[str(j)] = br.win_rate(starts)


def exact_possible(config: PursuitConfig) -> bool:
    """Whether :func:`~apprentice.envs.pursuit.best_response` solves this game."""
    return unsolvable(config) is None


def eval_starts(config: PursuitConfig, games: int, seed: int = EVAL_SEED) -> np.ndarray:
    """The first observations of ``games`` new games (game ``i`` reset with ``seed + i``)."""
    env = PursuitVectorEnv(games, config.replace(team="human", decentralised=False))
    obs, _ = env.reset(seed=seed)
    return obs


def _write_matrix(state: _State, folder: Path) -> None:
    from apprentice.eval.plots import win_matrix

    won = state.matrix()
    rows = [player_label(p, "human") for p in state.players["human"]]
    cols = [player_label(p, "computer") for p in state.players["computer"]]
    win_matrix(
        won,
        rows,
        cols,
        folder / "matrix.png",
        title="pursuit game, iterative rounds:\nTeam Human's share of new games won",
    )
    lines = [
        "# Win-rate matrix: Team Human's share of new games won",
        "",
        "| Team Human \\ Team Computer | " + " | ".join(cols) + " |",
        "| --- | " + " | ".join("---" for _ in cols) + " |",
    ]
    for i, row in enumerate(rows):
        cells = ["-" if np.isnan(v) else f"{100 * v:.1f}%" for v in won[i]]
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    if state.exact:
        lines += [
            "",
            "Exploitability of each Team Computer policy (the exact best response's win rate over "
            "the same starts) and each Team Human policy's win rate as a fraction of it:",
            "",
            "| Team Computer | exploitability | " + " | ".join(rows) + " |",
            "| --- | --- | " + " | ".join("---" for _ in rows) + " |",
        ]
        for j, col in enumerate(cols):
            if str(j) in state.exact:
                best = state.exact[str(j)]
                fractions = [
                    "-" if np.isnan(won[i, j]) or best <= 0 else f"{won[i, j] / best:.2f}"
                    for i in range(len(rows))
                ]
                lines.append(f"| {col} | {100 * best:.1f}% | " + " | ".join(fractions) + " |")
    (folder / "matrix.md").write_text("\n".join(lines) + "\n")


def _round_env(args: TeamsArgs, team: str, opponent: str | list[str]) -> dict[str, Any]:
    return {
        **args.env_kwargs,
        "team": team,
        other(team): opponent,
        "decentralised": args.of(team, "players") == "shared",
    }


def _train_round(
    args: TeamsArgs,
    config: PursuitConfig,
    r: int,
    team: str,
    opponent: Any,
    out: Path,
    progress: bool,
    previous: Path | None,
) -> tuple[str, dict[str, Any]]:
    """Train round ``r``'s team into ``out`` (from ``previous``'s learner, if given)."""
    learner = args.of(team, "learner")
    env_kwargs = _round_env(args, team, opponent)
    seed = args.seed + r
    if learner in registry.names("learner"):
        shared = args.of(team, "players") == "shared"
        steps = args.steps * (team_size(config, team) if shared else 1)
        resume = (out / "checkpoint" / "learner.json").is_file() and not (
            out / "train.json"
        ).is_file()
        init = None
        if previous is not None and (previous / "checkpoint" / "learner.json").is_file():
            init = str(previous / "checkpoint")
        expert_args = ExpertArgs(
            env=ENV_ID,
            algo=learner,
            steps=None if resume else steps,
            seed=None if resume or init else seed,
            overrides=() if resume or init else tuple(args.of(team, "set")),
            env_kwargs=env_kwargs,
            checkpoint_every=max(50_000, steps // 10),
            init=None if resume else init,
        )
        result = train_expert(
            expert_args, out, resume=resume, overwrite=not resume, progress=progress
        )
    else:
        demos_path = out.parent / f"{out.name}-demos"
        recorded = load_dataset(args.of(team, "demos"))
        demos = team_demos(recorded, team, config)
        from apprentice.data import save_dataset

        save_dataset(demos, demos_path, overwrite=True)
        result = train_imitation(
            ImitationArgs(
                algo=learner,
                env=ENV_ID,
                demos=str(demos_path),
                expert="random",
                overrides=tuple(args.of(team, "set")),
                seed=seed,
                steps=args.steps if registry.get(learner).learner_steps is not None else None,
                env_kwargs=env_kwargs,
            ),
            out,
            overwrite=True,
            progress=progress,
        )
    assert result.policy is not None
    return result.policy, {"env_steps": result.env_steps, "train_s": result.train_s}


def train_teams(
    args: TeamsArgs,
    out: str | Path,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the iterative framework into ``out`` (see the module docs); what ``teams.json`` holds."""
    folder = RunFolder(out)
    if resume and overwrite:
        raise UserError("give --resume (continue the run in --out) or --overwrite (replace it)")
    if resume:
        saved = folder.saved_args()
        if saved is None or not (folder.path / STATE).is_file():
            raise UserError(f"{folder.path}: no iterative run to resume (no args.json and {STATE})")
        try:
            kept = TeamsArgs(
                **{
                    **saved,
                    "human_set": tuple(saved.get("human_set", ())),
                    "computer_set": tuple(saved.get("computer_set", ())),
                }
            )
        except TypeError as exc:
            raise DataError(
                f"{folder.path / 'args.json'}: not the arguments of a teams run ({exc})"
            ) from exc
        args = dataclasses.replace(kept, rounds=max(args.rounds, kept.rounds))
        reason = unsolvable(args.config()) if args.exact else None
        if reason is not None:  # a run started before --exact was checked: resume it without
            warnings.warn(Note(f"--exact is dropped for this run: {reason}"), stacklevel=2)
            args = dataclasses.replace(args, exact=False)
    config = check(args)
    if not resume:
        folder.check_new(overwrite=overwrite)
    folder.start(dataclasses.asdict(args), resume=resume)
    state = _State(folder, args)
    if not resume:
        state.save()
    rounds_dir = folder.path / "rounds"
    start = time.perf_counter()
    for r in range(len(state.rounds) + 1, args.rounds + 1):
        team = args.first if r % 2 == 1 else other(args.first)
        theirs = state.players[other(team)]
        names = [p["path"] for p in theirs]
        opponent = _spec(names if args.opponent == "mixture" else names[-1:])
        out_r = rounds_dir / f"{r:02d}-{team}"
        mine = [x for x in state.rounds if x["team"] == team]
        previous = (
            rounds_dir / f"{mine[-1]['round']:02d}-{team}" if mine and args.warm_start else None
        )
        policy, figures = _train_round(args, config, r, team, opponent, out_r, progress, previous)
        state.players[team].append({"name": f"{team}-round-{r}", "path": policy, "round": r})
        state.rounds.append(
            {"round": r, "team": team, "opponent": opponent, "policy": policy, **figures}
        )
        _evaluate(state, config, args, progress)
        state.save()
        _write_matrix(state, folder.path)
    _evaluate(state, config, args, progress)  # fills in only what is missing
    state.save()
    _write_matrix(state, folder.path)
    elapsed = time.perf_counter() - start
    data: dict[str, Any] = json.loads((folder.path / STATE).read_text())
    data["wall_s"] = elapsed
    return data


def summary(data: dict[str, Any]) -> str:
    """A few lines on a finished run: each round and its policy's win rates."""
    lines = []
    for r in data["rounds"]:
        lines.append(
            f"round {r['round']}: Team {r['team'].capitalize()} trained {r['env_steps']} steps "
            f"in {r['train_s']:.0f} s against {r['opponent']}; policy in {r['policy']}"
        )
    return "\n".join(lines)


__all__ = [
    "TeamsArgs",
    "check",
    "eval_starts",
    "exact_possible",
    "other",
    "player_label",
    "summary",
    "team_demos",
    "train_teams",
]
