"""What DAgger and SMILe share: rollouts labeled by the expert, and rounds saved to disk.

Both algorithms alternate between rolling out a policy (possibly mixed with the expert) in
the environment, asking the expert what it would have done in every state visited, and training
on those labels. :func:`labeled_rollout` does the first two steps on a vector env.

A run given a ``folder`` saves each finished round there, so that calling the algorithm again on
the same folder continues after the last finished round and gives the same result as a run that
was never interrupted (every round draws its randomness from ``(seed, round)``)::

    folder/run.json               algorithm, config, seed and a fingerprint of the demonstrations
    folder/round-000/policy/      the policy trained in round 0 (BC on the demonstrations)
    folder/round-001/data/        round 1's visited states with the expert's labels (Minari)
    folder/round-001/policy/      the policy trained in round 1
    folder/round-001/round.json   round 1's figures; written last, it marks the round finished
"""

from __future__ import annotations

import contextlib
import json
import math
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorEnv

from apprentice._fs import write_atomic
from apprentice.data.dataset import Dataset, load_dataset, save_dataset
from apprentice.data.rollout import bind_to
from apprentice.data.types import Trajectory
from apprentice.envs import make_vec
from apprentice.errors import DataError, UserError
from apprentice.il.bc import BCReport, check_bc, fit_threads
from apprentice.nn.policy import Policy, load_policy
from apprentice.nn.torch_policy import TorchPolicy
from apprentice.progress import Progress
from apprentice.registry import Algorithm, Example, Task, Trained, register
from apprentice.rl.common import Rollout, RolloutCollector, as_vector_env, check_spaces
from apprentice.rl.learner import torch_threads
from apprentice.runlog import RunLog

RoundCallback = Callable[[int, Policy, Mapping[str, Any]], None]
"""``callback(round, policy, info)`` after each round (round 0 is BC on the demonstrations)."""


def round_seed(seed: int, round_: int) -> int:
    """The seed of round ``round_`` of a run seeded ``seed`` (independent streams per round)."""
    return int(np.random.SeedSequence([seed, round_]).generate_state(1)[0])


def labeled_rollout(
    env: VectorEnv,
    policy: Policy,
    expert: Policy,
    n_steps: int,
    *,
    beta: float,
    seed: int,
) -> tuple[list[Trajectory], dict[str, float]]:
    """Roll out the mixture "expert with probability ``beta``, else ``policy``" for ``n_steps``.

    The choice is made per step and per env copy. The expert is asked for its (most likely)
    action in every visited state, whoever acts (but not on the reset steps of ``NEXT_STEP``
    envs, which visit no state); those labels are the returned trajectories' actions.
    ``policy`` samples its actions. Episodes still running at the end are cut there (neither
    terminated nor truncated), and the trajectories carry no rewards: the rewards earned belong
    to the executed actions, not to the labels. Returns the trajectories and figures: the env
    steps taken (all copies, reset steps included) and the mean return and length of the
    episodes that finished, under the environment's reward.
    """
    n = env.num_envs
    rng = np.random.default_rng(seed)
    for who in (policy, expert):
        if hasattr(who, "seed"):
            who.seed(seed)

    whole_batch = getattr(expert, "reads_env", False)  # it answers for all copies at once
    for who in (policy, expert):
        bind_to(who, env)

    def act(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        own = np.asarray(policy.act(obs))
        asked = collector.acting_valid  # a reset step's state is never stored: do not ask
        labels = own.copy()
        if whole_batch:
            labels[asked] = np.asarray(expert.act(obs, deterministic=True))[asked]
        elif asked.any():
            labels[asked] = np.asarray(expert.act(obs[asked], deterministic=True))
        if beta <= 0.0:
            return labels, own
        mask = (rng.random(n) < beta).reshape(n, *([1] * (labels.ndim - 1)))
        return labels, np.where(mask, labels, own).astype(own.dtype)

    collector = RolloutCollector(env, seed)
    steps = max(1, math.ceil(n_steps / n))
    rollout = collector.collect(act, steps)
    return segments(rollout), {**collector.stats.pop(), "env_steps": float(steps * n)}


def segments(rollout: Rollout) -> list[Trajectory]:
    """The rollout's valid steps as trajectories, one per episode piece, per env copy in order."""
    obs = rollout.obs.numpy()
    nxt = rollout.next_obs()
    labels = rollout.actions.numpy()
    done = rollout.terminated | rollout.truncated
    steps, n = rollout.valid.shape
    out: list[Trajectory] = []
    for i in range(n):
        start: int | None = None
        for t in range(steps):
            if not rollout.valid[t, i]:
                continue
            if start is None:
                start = t
            if done[t, i] or t == steps - 1:
                out.append(
                    Trajectory(
                        obs=np.concatenate([obs[start : t + 1, i], nxt[t, i][None]]),
                        actions=labels[start : t + 1, i].copy(),
                        terminated=bool(rollout.terminated[t, i]),
                        truncated=bool(rollout.truncated[t, i]),
                    )
                )
                start = None
    return out


def _differences(saved: Mapping[str, Any], now: Mapping[str, Any], prefix: str = "") -> list[str]:
    """``key saved, not now`` for each (dotted) key whose values differ."""
    out = []
    for key in sorted(set(saved) | set(now)):
        a, b = saved.get(key), now.get(key)
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out += _differences(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key} {a!r}, not {b!r}")
    return out


class RoundStore:
    """Rounds of an interactive run in ``folder`` (see the module docstring); None keeps nothing."""

    def __init__(
        self,
        folder: str | Path | None,
        *,
        algorithm: str,
        config: Any,
        seed: int,
        demos: Dataset,
    ) -> None:
        self.folder = None if folder is None else Path(folder)
        if self.folder is None:
            return
        meta = {
            "algorithm": algorithm,
            "config": json.loads(json.dumps(asdict(config))),
            "seed": seed,
            "demos": demos.fingerprint(),
        }
        run = self.folder / "run.json"
        if run.is_file():
            try:
                saved = json.loads(run.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise DataError(
                    f"{run}: unreadable ({exc}); remove {self.folder} to start over"
                ) from exc
            differ = _differences(saved, meta)
            if differ:
                raise UserError(
                    f"{self.folder}: holds a {saved.get('algorithm')} run with other settings "
                    f"({'; '.join(differ)}); give another folder, or the same settings and "
                    "demonstrations to continue it"
                )
        else:
            self.folder.mkdir(parents=True, exist_ok=True)
            write_atomic(run, json.dumps(meta, indent=2) + "\n")

    def _round(self, index: int) -> Path:
        assert self.folder is not None
        return self.folder / f"round-{index:03d}"

    def finished(self) -> int:
        """How many rounds (0, 1, ...) are finished on disk, counted without gaps."""
        count = 0
        while self.folder is not None and (self._round(count) / "round.json").is_file():
            count += 1
        return count

    def load(self, index: int) -> tuple[Policy, Dataset | None, dict[str, Any]]:
        """Round ``index``'s policy, labeled data (None for round 0) and figures."""
        folder = self._round(index)
        try:
            info = json.loads((folder / "round.json").read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DataError(
                f"{folder / 'round.json'}: unreadable ({exc}); remove {folder} and the rounds "
                "after it, and the run redoes them"
            ) from exc
        data = load_dataset(folder / "data") if (folder / "data").is_dir() else None
        return load_policy(folder / "policy"), data, info

    def save(
        self, index: int, policy: Policy, data: Dataset | None, info: Mapping[str, Any]
    ) -> None:
        """Write round ``index`` (replacing an unfinished one left by an interruption)."""
        if self.folder is None:
            return
        folder = self._round(index)
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        if data is not None:
            save_dataset(data, folder / "data")
        policy.save(folder / "policy")
        write_atomic(folder / "round.json", json.dumps(dict(info), indent=2, default=str) + "\n")


@dataclass(frozen=True)
class InteractiveResult:
    """What a DAgger or SMILe run produced."""

    policy: Policy
    """The policy to use: DAgger's last round's, SMILe's mixture."""
    trained: tuple[TorchPolicy, ...]
    """The policy trained in each round (0 = BC on the demonstrations)."""
    rounds: tuple[dict[str, Any], ...]
    """Per round: beta, env steps, labeled pairs, the rollout's episode returns, BC figures."""
    env_steps: int
    """Env steps rolled out over all rounds (every copy's, reset steps included)."""
    train_s: float
    """Wall time of this call (rounds loaded from a folder cost nothing)."""


Fit = Callable[[int, Sequence[Dataset], Sequence[TorchPolicy], int], tuple[TorchPolicy, BCReport]]
"""``fit(round, data, trained, seed) -> (policy, report)``: train round ``round``'s policy.

``data[0]`` is the demonstrations and ``data[i]`` round ``i``'s labeled states; ``trained`` holds
the policies of the rounds before."""


def run_rounds(
    env: str | gym.Env[Any, Any] | VectorEnv,
    demos: Dataset,
    expert: Policy,
    config: Any,
    *,
    fit: Fit,
    executed: Callable[[Sequence[TorchPolicy]], Policy],
    beta: Callable[[int], float],
    seed: int,
    folder: str | Path | None,
    callback: RoundCallback | None,
    log: RunLog | None,
    progress: bool,
) -> InteractiveResult:
    """The round loop of DAgger and SMILe.

    Round 0 fits on the demonstrations; round ``i >= 1`` rolls out ``executed(trained)`` mixed
    with the expert at rate ``beta(i)``, has the expert label the visited states, and fits
    again. ``config`` needs ``rounds``, ``steps_per_round``, ``n_envs`` and ``bc``. Rounds already
    finished in ``folder`` are loaded, not redone. ``config.algo`` names the algorithm.
    """
    algorithm = str(config.algo)
    start = time.perf_counter()
    vec = as_vector_env(env, config.n_envs)
    owned = contextlib.closing(vec) if isinstance(env, str) else contextlib.nullcontext()
    with owned:  # an env made here from an id is closed here
        meta = demos.metadata
        check_spaces(vec, meta.observation_space, meta.action_space)
        store = RoundStore(folder, algorithm=algorithm, config=config, seed=seed, demos=demos)
        data: list[Dataset] = [demos]
        trained: list[TorchPolicy] = []
        rounds: list[dict[str, Any]] = []
        for index in range(min(store.finished(), config.rounds + 1)):  # continue an interrupted run
            policy, round_data, saved = store.load(index)
            if not isinstance(policy, TorchPolicy):
                raise DataError(f"{store.folder}: round {index} holds a {policy.kind} policy")
            trained.append(policy)
            if round_data is not None:
                data.append(round_data)
            rounds.append(saved)
        env_steps = sum(int(r.get("env_steps", 0)) for r in rounds)
        with (
            torch_threads(fit_threads(config.bc, meta.observation_space)),
            Progress(config.rounds + 1, algorithm, unit="rounds", disable=not progress) as bar,
        ):
            bar.advance(len(rounds))
            for index in range(len(rounds), config.rounds + 1):
                rseed = round_seed(seed, index)
                info: dict[str, Any] = {"round": index}
                new: Dataset | None = None
                if index > 0:
                    rate = beta(index)
                    trajs, stats = labeled_rollout(
                        vec,
                        executed(trained),
                        expert,
                        config.steps_per_round,
                        beta=rate,
                        seed=rseed,
                    )
                    new = Dataset.from_trajectories(
                        trajs,
                        observation_space=meta.observation_space,
                        action_space=meta.action_space,
                        env_id=meta.env_id,
                        algorithm=f"apprentice {algorithm} round {index}",
                        description="states visited in the round's rollout, labeled by the expert",
                        extra={"round": index, "beta": rate},
                    )
                    data.append(new)
                    env_steps += int(stats["env_steps"])
                    info.update(
                        beta=rate,
                        env_steps=int(stats["env_steps"]),
                        labeled=new.n_steps,
                        **_rollout_figures(stats),
                    )
                policy, report = fit(index, data, trained, rseed)
                trained.append(policy)
                bc = report.to_dict()
                bc.pop("history")  # per-epoch losses go to TensorBoard
                info.update(pairs=report.n_train + report.n_val, bc=bc)
                store.save(index, policy, new, info)
                rounds.append(info)
                if log is not None:
                    log.scalars(
                        {k: v for k, v in info.items() if isinstance(v, int | float)},
                        index,
                        prefix=f"{algorithm}/",
                    )
                if callback is not None:
                    callback(index, executed(trained), info)
                bar.advance()
        return InteractiveResult(
            policy=executed(trained),
            trained=tuple(trained),
            rounds=tuple(rounds),
            env_steps=env_steps,
            train_s=time.perf_counter() - start,
        )


def _rollout_figures(stats: Mapping[str, float]) -> dict[str, float]:
    """The finished episodes' mean return and length, named for a round's record."""
    if "episode_return" not in stats:
        return {}
    return {
        "rollout_return": stats["episode_return"],
        "rollout_length": stats["episode_length"],
        "rollout_episodes": int(stats["episodes"]),
    }


def _trainer(
    run: Callable[..., InteractiveResult],
) -> Callable[[Any, Task], Trained]:
    """The run contract's ``make(config, task)`` for DAgger or SMILe (``run``).

    ``config.n_envs`` copies of the task's env are rolled out; ``task.expert`` labels, and the
    rounds are saved in (and continued from) ``task.folder``.
    """

    def train(config: Any, task: Task) -> Trained:
        if task.expert is None:
            raise UserError(f"{config.algo} asks an expert to label the states its learner visits")
        env = make_vec(task.env_id, config.n_envs, **task.env_kwargs)
        try:
            result = run(
                env,
                task.demonstrations(),
                task.expert,
                config,
                seed=task.seed,
                folder=task.folder,
                log=task.log,
                progress=task.progress,
            )
        finally:
            env.close()
        return Trained(
            policy=result.policy,
            env_steps=result.env_steps,
            figures={"rounds": list(result.rounds)},
            headline=f"{len(result.rounds) - 1} rounds, {result.env_steps} env steps",
        )

    return train


def register_rounds(
    config: type[Any],
    run: Callable[..., InteractiveResult],
    *,
    summary: str,
    example: Example,
    presets: Mapping[str, tuple[str, ...]] | None = None,
) -> Algorithm:
    """Register ``run`` (DAgger or SMILe), whose ``config`` class names it.

    The run hands it the expert that labels and a folder for its rounds (``--resume``); its
    round's BC settings (``config.bc``) are checked against the demonstrations first.
    """
    return register(
        config,
        make=_trainer(run),
        summary=summary,
        check=lambda cfg, env_id, demos, env_kwargs: check_bc(cfg.bc, demos.metadata),
        needs_expert=True,
        resumable=True,
        presets=presets,
        example=example,
    )
