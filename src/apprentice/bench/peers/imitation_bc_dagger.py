"""Peer runner: the `imitation` library's (HumanCompatibleAI, 1.0.1) BC and DAgger.

Runs in its own virtual env (imitation 1.0.1 pins gymnasium~=0.29 and stable-baselines3~=2.2.1;
see benchmarks/peers/README.md), so it never imports apprentice. It reads what apprentice
writes: a demos file in the stable-baselines ExpertDataset ``.npz`` layout with apprentice's
extra keys (``apprentice demos export``), and an expert policy folder (``config.json`` +
``model.safetensors``, kind ``torch`` or ``q``), rebuilt here in plain torch.

For each env, number of demo episodes k and seed it trains, as a user of imitation would:

* ``bc``: ``imitation.algorithms.bc.BC`` with its defaults (``FeedForward32Policy``, Adam,
  ``ent_weight=1e-3``, ``l2_weight=0``) on the first k demo episodes, ``train(n_batches=N)``;
* ``dagger``: ``SimpleDAggerTrainer`` (default linear beta schedule over 15 rounds) on a
  DummyVecEnv of 8 envs, starting from the same k episodes, for exactly ``--dagger-rounds``
  rounds, each collecting at least ``--dagger-steps-per-round`` steps with the expert labelling
  and then training BC for N batches on all data so far.

Each trained policy then plays ``--eval-episodes`` episodes with deterministic actions, episode i
from ``reset(seed=1000 + i)``. Training time (``time.perf_counter``, training only) and, for
DAgger, the env steps it took are recorded.

    /work/peer-venvs/imitation/bin/python src/apprentice/bench/peers/imitation_bc_dagger.py \\
        --env CartPole-v1 --demos demos.npz --expert expert/ --n-traj 1 4 7 10 --seeds 0 1 2 \\
        --out imitation.json

Writes a JSON list of records ``{"lib": "imitation", "algo", "env", "n_traj", "seed", "return",
"train_s", "env_steps", "n_batches", ...}`` (``n_batches``: gradient steps in all, i.e.
rounds x batches per round for DAgger) and prints one line per record.
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import datasets
import gymnasium as gym
import numpy as np
import torch
from imitation.algorithms import bc
from imitation.algorithms.dagger import SimpleDAggerTrainer
from imitation.data import types
from imitation.data.wrappers import RolloutInfoWrapper
from imitation.util import logger as imit_logger
from imitation.util.util import make_vec_env
from safetensors.torch import load_file
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from torch import nn

ENVS = ("CartPole-v1", "Acrobot-v1", "MountainCar-v0")
ACTIVATIONS: dict[str, type[nn.Module]] = {
    "tanh": nn.Tanh,
    "relu": nn.ReLU,
    "leaky_relu": nn.LeakyReLU,
    "elu": nn.ELU,
}
OBS_CLIP = 10.0  # apprentice clips normalised observations to [-10, 10]
N_ENVS = 8  # DAgger's vector env, imitation's usual setup
EVAL_SEED = 1000


# --- the expert: an apprentice policy folder rebuilt in plain torch -----------------------------


class ExpertNet(nn.Module):
    """An apprentice MLP policy: optional observation standardisation, then the net; argmax acts."""

    def __init__(
        self, net: nn.Sequential, stats: tuple[torch.Tensor, torch.Tensor] | None, start: int
    ) -> None:
        super().__init__()
        self.net = net
        self.start = start
        self.obs_mean: torch.Tensor | None
        self.obs_var: torch.Tensor | None
        if stats is None:
            self.obs_mean = self.obs_var = None
        else:
            self.register_buffer("obs_mean", stats[0].float())
            self.register_buffer("obs_var", stats[1].float())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs.reshape(obs.shape[0], -1).float()
        if self.obs_mean is not None and self.obs_var is not None:
            # the same operations as apprentice's ObservationEncoder, so ties break alike
            x = ((x - self.obs_mean) * torch.rsqrt(self.obs_var + 1e-8)).clamp(-OBS_CLIP, OBS_CLIP)
        out: torch.Tensor = self.net(x)
        return out

    @torch.no_grad()
    def act(self, obs: np.ndarray | torch.Tensor) -> np.ndarray:
        """Greedy actions (argmax of logits or Q-values) for a batch, in the space's units."""
        x = obs if isinstance(obs, torch.Tensor) else torch.as_tensor(np.asarray(obs))
        return (self(x).argmax(-1) + self.start).numpy()


def _mlp(tensors: dict[str, torch.Tensor], hidden: list[int], activation: str) -> nn.Sequential:
    if activation not in ACTIVATIONS:
        raise SystemExit(f"expert: activation {activation!r} is not one of {sorted(ACTIVATIONS)}")
    first, last = tensors.get("0.weight"), tensors.get(f"{2 * len(hidden)}.weight")
    if first is None or last is None:
        raise SystemExit(f"expert: weights {sorted(tensors)} do not match hidden sizes {hidden}")
    layers: list[nn.Module] = []
    width = int(first.shape[1])
    for h in hidden:
        layers += [nn.Linear(width, h), ACTIVATIONS[activation]()]
        width = h
    layers.append(nn.Linear(width, int(last.shape[0])))
    net = nn.Sequential(*layers)
    try:
        net.load_state_dict(tensors)  # strict: every key and shape must match
    except RuntimeError as exc:
        raise SystemExit(f"expert: weights do not match the config ({exc})") from exc
    return net


def load_expert(folder: Path) -> ExpertNet:
    """An apprentice policy folder of kind ``torch`` (MLP, Discrete actions) or ``q``."""
    config = json.loads((folder / "config.json").read_text())
    kind = config.get("kind")
    if kind not in ("torch", "q"):
        raise SystemExit(f"{folder}: expert kind {kind!r} is not supported (use torch or q)")
    arch = config.get("architecture") or {}
    if arch.get("network", "mlp") != "mlp":
        raise SystemExit(f"{folder}: only MLP experts are supported, got {arch.get('network')!r}")
    act_space = config.get("action_space", "{}")
    act_space = json.loads(act_space) if isinstance(act_space, str) else act_space
    if act_space.get("type") != "Discrete":
        raise SystemExit(f"{folder}: only Discrete action spaces are supported, got {act_space}")
    default_act = "tanh" if kind == "torch" else "relu"
    hidden = [int(h) for h in arch.get("hidden_sizes", (64, 64))]
    activation = arch.get("activation", default_act)
    tensors = dict(load_file(folder / "model.safetensors"))
    stats = None
    if kind == "torch":
        if "log_std" in tensors:
            raise SystemExit(
                f"{folder}: a Gaussian (Box-action) policy; only Discrete is supported"
            )
        if config.get("normalize_obs", False):
            stats = (tensors.pop("obs_mean"), tensors.pop("obs_var"))
        tensors = {k.removeprefix("net."): v for k, v in tensors.items() if k.startswith("net.")}
    net = _mlp(tensors, hidden, activation)
    expert = ExpertNet(net, stats, int(act_space.get("start", 0)))
    if int(net[-1].out_features) != int(act_space["n"]):
        raise SystemExit(f"{folder}: the net has {net[-1].out_features} outputs for {act_space}")
    return expert.eval()


class ExpertPolicy(BasePolicy):
    """The expert as a stable-baselines3 policy.

    imitation 1.0.1's SimpleDAggerTrainer needs one: it checks ``expert_policy.observation_space``
    and rolls the expert out with ``deterministic_policy=True``, which a plain callable refuses.
    """

    def __init__(self, expert: ExpertNet, venv: VecEnv) -> None:
        super().__init__(venv.observation_space, venv.action_space)
        self.expert = expert

    def _predict(self, observation: Any, deterministic: bool = False) -> torch.Tensor:
        with torch.no_grad():
            return self.expert(observation).argmax(-1) + self.expert.start


# --- demos: apprentice's ExpertDataset .npz export -> imitation Trajectories --------------------


def load_demos(path: Path) -> list[types.Trajectory]:
    """All episodes of an apprentice ``.npz`` export, with their final observations."""
    with np.load(path, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    missing = [
        k for k in ("obs", "actions", "episode_starts", "final_obs", "terminated") if k not in data
    ]
    if missing:
        raise SystemExit(
            f"{path}: missing key(s) {missing}; export it with `apprentice demos export` "
            "(the final_obs/terminated keys are needed for exact trajectories)"
        )
    obs, acts = data["obs"], data["actions"]
    if acts.ndim == 2 and acts.shape[1] == 1:  # Discrete actions are stored as a column
        acts = acts[:, 0]
    starts = data["episode_starts"].astype(bool).reshape(-1)
    if len(starts) == 0 or not starts[0]:
        raise SystemExit(f"{path}: episode_starts must be True at row 0")
    bounds = [*np.flatnonzero(starts).tolist(), len(obs)]
    n_ep = len(bounds) - 1
    if len(data["final_obs"]) != n_ep or len(data["terminated"]) != n_ep:
        raise SystemExit(f"{path}: final_obs/terminated have no row per episode ({n_ep})")
    return [
        types.Trajectory(
            obs=np.concatenate([obs[lo:hi], data["final_obs"][e : e + 1]]),
            acts=acts[lo:hi],
            infos=None,
            terminal=bool(data["terminated"][e]),
        )
        for e, (lo, hi) in enumerate(itertools.pairwise(bounds))
    ]


# --- training and evaluation ---------------------------------------------------------------------


class StepCounter(VecEnvWrapper):
    """Counts env steps (summed over the vector env's envs)."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.steps = 0

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> Any:
        self.steps += self.num_envs
        return self.venv.step_wait()


def quiet_logger(folder: str) -> imit_logger.HierarchicalLogger:
    """imitation's logger with no output (its default prints a table to stdout every dump)."""
    return imit_logger.configure(folder=folder, format_strs=[])


def make_bc(
    env: gym.Env[Any, Any] | VecEnv,
    rng: np.random.Generator,
    batch_size: int,
    logger: imit_logger.HierarchicalLogger,
    demonstrations: Any = None,
) -> bc.BC:
    """imitation's BC with its defaults (policy, optimizer, ent_weight, l2_weight)."""
    return bc.BC(
        observation_space=env.observation_space,
        action_space=env.action_space,
        rng=rng,
        demonstrations=demonstrations,
        batch_size=batch_size,
        device="cpu",
        custom_logger=logger,
    )


def bc_train_kwargs(n_batches: int) -> dict[str, Any]:
    # log_rollouts_venv=None: DAgger would otherwise roll the policy out for stats every 500
    # batches inside the timed training (plain BC.train() does not by default)
    return {"n_batches": n_batches, "log_rollouts_venv": None, "progress_bar": False}


def run_bc(
    env_id: str, demos: list[types.Trajectory], seed: int, args: argparse.Namespace, tmp: str
) -> tuple[BasePolicy, dict[str, Any]]:
    torch.manual_seed(seed)
    env = gym.make(env_id)
    trainer = make_bc(env, np.random.default_rng(seed), args.batch_size, quiet_logger(tmp), demos)
    env.close()
    start = time.perf_counter()
    trainer.train(**bc_train_kwargs(args.bc_batches))
    train_s = time.perf_counter() - start
    return trainer.policy, {"train_s": train_s, "env_steps": 0, "n_batches": args.bc_batches}


def run_dagger(
    env_id: str,
    demos: list[types.Trajectory],
    expert: ExpertNet,
    seed: int,
    args: argparse.Namespace,
    tmp: str,
) -> tuple[BasePolicy, dict[str, Any]]:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    venv = StepCounter(
        make_vec_env(
            env_id,
            rng=rng,
            n_envs=N_ENVS,
            post_wrappers=[lambda env, _: RolloutInfoWrapper(env)],
        )
    )
    logger = quiet_logger(tmp)
    trainer = SimpleDAggerTrainer(
        venv=venv,
        scratch_dir=Path(tmp) / "dagger",
        expert_policy=ExpertPolicy(expert, venv),
        rng=rng,
        expert_trajs=demos,
        bc_trainer=make_bc(venv, rng, args.batch_size, logger),
        custom_logger=logger,
    )
    start = time.perf_counter()
    # One train() call per round: each runs exactly one round of >= S steps (a single call with
    # total_timesteps = R*S can run fewer rounds when a round overshoots S, e.g. 8 CartPole
    # episodes of 500 steps ending together).
    for _ in range(args.dagger_rounds):
        trainer.train(
            total_timesteps=args.dagger_steps_per_round,
            rollout_round_min_timesteps=args.dagger_steps_per_round,
            bc_train_kwargs=bc_train_kwargs(args.bc_batches),
        )
    train_s = time.perf_counter() - start
    venv.close()
    demo_steps = sum(len(t) for t in demos)
    labelled = sum(len(t) for t in getattr(trainer, "_all_demos", [])) - demo_steps
    return trainer.policy, {
        "train_s": train_s,
        "env_steps": venv.steps,
        "n_batches": args.bc_batches * trainer.round_num,
        "dagger_rounds": trainer.round_num,
        "n_batches_per_round": args.bc_batches,
        "labelled_steps": labelled,  # steps of finished episodes, what DAgger trains on
    }


def evaluate(act: Any, env_id: str, episodes: int) -> tuple[float, float]:
    """Mean and std of the return of ``act(obs_batch) -> action_batch`` over seeded episodes."""
    env = gym.make(env_id)
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + i)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(
                int(np.asarray(act(obs[None])).reshape(-1)[0])
            )
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return float(np.mean(returns)), float(np.std(returns))


def policy_act(policy: BasePolicy) -> Any:
    return lambda obs: policy.predict(obs, deterministic=True)[0]


# --- command line ---------------------------------------------------------------------------------


def int_list(values: list[str]) -> list[int]:
    """``1 4 7``, ``1,4,7`` or a mix."""
    return [int(v) for value in values for v in value.split(",") if v]


def per_k(values: list[str], n_traj: list[int], name: str) -> list[int]:
    """One budget per --n-traj value, from one number or a list as long as --n-traj."""
    numbers = int_list(values)
    if len(numbers) == 1:
        return numbers * len(n_traj)
    if len(numbers) != len(n_traj):
        raise SystemExit(f"{name}: give one number or {len(n_traj)} (one per --n-traj value)")
    return numbers


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", required=True, help=f"gymnasium env id, e.g. {', '.join(ENVS)}")
    p.add_argument("--demos", required=True, type=Path, help="apprentice .npz demos export")
    p.add_argument("--expert", required=True, type=Path, help="apprentice policy folder")
    p.add_argument("--n-traj", nargs="+", default=["1", "4", "7", "10"], help="first k episodes")
    p.add_argument("--seeds", nargs="+", default=["0", "1", "2"])
    p.add_argument("--algos", default="bc,dagger", help="comma-separated: bc, dagger")
    p.add_argument(
        "--bc-batches",
        nargs="+",
        default=["2000"],
        help="BC gradient steps: one number, or one per --n-traj value",
    )
    p.add_argument(
        "--dagger-bc-batches",
        nargs="+",
        default=None,
        help="DAgger's BC gradient steps per round: one number, or one per --n-traj value "
        "(default: --bc-batches)",
    )
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--dagger-rounds", type=int, default=4)
    p.add_argument("--dagger-steps-per-round", type=int, default=2000)
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument(
        "--eval-expert", action="store_true", help="also evaluate the rebuilt expert (algo=expert)"
    )
    p.add_argument("--out", type=Path, default=Path("imitation_bc_dagger.json"))
    args = p.parse_args(argv)
    args.n_traj = int_list(args.n_traj)
    args.seeds = int_list(args.seeds)
    args.algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    unknown = sorted(set(args.algos) - {"bc", "dagger"})
    if unknown:
        p.error(f"--algos: unknown {unknown}; use bc, dagger")
    return args


def check_spaces(env_id: str, demos: list[types.Trajectory], expert: ExpertNet) -> None:
    env = gym.make(env_id)
    obs_shape, n_actions = env.observation_space.shape, int(env.action_space.n)
    env.close()
    if demos[0].obs.shape[1:] != obs_shape:
        raise SystemExit(
            f"demos hold observations of shape {demos[0].obs.shape[1:]}, {env_id} {obs_shape}"
        )
    if (
        expert.net[0].in_features != int(np.prod(obs_shape))
        or expert.net[-1].out_features != n_actions
    ):
        raise SystemExit(f"the expert's net does not fit {env_id}'s spaces")


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(1)
    logging.getLogger("imitation").setLevel(logging.WARNING)
    datasets.disable_progress_bars()  # DAgger saves every trajectory with `datasets`
    # imitation 1.0.1 logs float(loss) of tensors that need grad; newer torch warns each time
    warnings.filterwarnings("ignore", message="Converting a tensor with requires_grad=True")
    all_demos = load_demos(args.demos)
    expert = load_expert(args.expert)
    check_spaces(args.env, all_demos, expert)
    if max(args.n_traj) > len(all_demos):
        raise SystemExit(
            f"{args.demos}: {len(all_demos)} episodes, --n-traj asks for {max(args.n_traj)}"
        )
    records: list[dict[str, Any]] = []

    def emit(record: dict[str, Any]) -> None:
        records.append(record)
        ret = "n/a" if record["return"] is None else f"{record['return']:.1f}"
        train_s = "n/a" if record["train_s"] is None else f"{record['train_s']:.2f}"
        line = (
            f"{record['lib']} {record['algo']:6s} {record['env']} n_traj={record['n_traj']} "
            f"seed={record['seed']} return={ret} train_s={train_s} "
            f"env_steps={record['env_steps']} n_batches={record['n_batches']}"
        )
        print(line + (f" error={record['error']}" if "error" in record else ""), flush=True)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(records, indent=1) + "\n")  # rewritten as records come

    base = {"lib": "imitation", "env": args.env}
    if args.eval_expert:
        mean, std = evaluate(expert.act, args.env, args.eval_episodes)
        emit(
            {**base, "algo": "expert", "n_traj": 0, "seed": -1, "return": mean}
            | {"return_std": std, "train_s": 0.0, "env_steps": 0, "n_batches": 0}
        )
    budgets = {
        "bc": per_k(args.bc_batches, args.n_traj, "--bc-batches"),
        "dagger": per_k(
            args.dagger_bc_batches or args.bc_batches, args.n_traj, "--dagger-bc-batches"
        ),
    }
    for i, k in enumerate(args.n_traj):
        demos = all_demos[:k]
        for seed in args.seeds:
            for algo in args.algos:
                head = {**base, "algo": algo, "n_traj": k, "seed": seed}
                cell = argparse.Namespace(**{**vars(args), "bc_batches": budgets[algo][i]})
                try:
                    with tempfile.TemporaryDirectory(prefix="imitation-peer-") as tmp:
                        if algo == "bc":
                            policy, info = run_bc(args.env, demos, seed, cell, tmp)
                        else:
                            policy, info = run_dagger(args.env, demos, expert, seed, cell, tmp)
                except ValueError as exc:  # e.g. BC: fewer demo transitions than one batch
                    emit(
                        head
                        | {"return": None, "return_std": None, "train_s": None, "env_steps": 0}
                        | {"n_batches": 0, "error": str(exc)}
                    )
                    continue
                mean, std = evaluate(policy_act(policy), args.env, args.eval_episodes)
                emit(head | {"return": mean, "return_std": std, **info})
    print(f"wrote {args.out} ({len(records)} records)", file=sys.stderr)


if __name__ == "__main__":
    main()
