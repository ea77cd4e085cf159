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

On a MuJoCo task of imitation's own benchmark (:data:`TUNED`: Hopper) both use the settings that
benchmark tuned for it instead, as its ``train_imitation`` script runs them: BC for 20 epochs,
DAgger for 100k env steps with an exponential beta schedule. Gymnasium 0.29 has no ``-v5``
MuJoCo tasks; :func:`peer_env` says what runs in their place.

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
from imitation.algorithms.dagger import ExponentialBetaSchedule, SimpleDAggerTrainer
from imitation.data import types
from imitation.data.wrappers import RolloutInfoWrapper
from imitation.policies.base import FeedForward32Policy, NormalizeFeaturesExtractor
from imitation.util import logger as imit_logger
from imitation.util.networks import RunningNorm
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
    """An apprentice MLP policy: optional observation standardisation, then the net.

    A Discrete policy (kind ``torch`` or ``q``) acts by argmax; a ``squashed`` one (SAC, TD3,
    CrossQ) by ``tanh`` of its mean, mapped onto the Box's bounds, as apprentice's deterministic
    actions are.
    """

    def __init__(
        self,
        net: nn.Sequential,
        stats: tuple[torch.Tensor, torch.Tensor] | None,
        start: int,
        box: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        super().__init__()
        self.net = net
        self.start = start
        self.box = box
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

    @property
    def n_out(self) -> int:
        """Actions per row: the Discrete space's n, or the Box's dimension."""
        return len(self.box[0]) if self.box is not None else int(self.net[-1].out_features)

    @torch.no_grad()
    def act(self, obs: np.ndarray | torch.Tensor) -> np.ndarray:
        """Deterministic actions for a batch, in the space's units."""
        x = obs if isinstance(obs, torch.Tensor) else torch.as_tensor(np.asarray(obs))
        out = self(x)
        if self.box is None:
            return (out.argmax(-1) + self.start).numpy()
        low, high = self.box
        unit = torch.tanh(out[:, : len(low)]).numpy()  # a stochastic actor's mean comes first
        return np.clip(low + (unit + 1.0) * (high - low) / 2.0, low, high).astype(np.float32)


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
    """An apprentice policy folder of kind ``torch`` or ``q`` (MLP, Discrete actions) or
    ``squashed`` (MLP, Box actions)."""
    config = json.loads((folder / "config.json").read_text())
    kind = config.get("kind")
    if kind not in ("torch", "q", "squashed"):
        raise SystemExit(
            f"{folder}: expert kind {kind!r} is not supported (use torch, q or squashed)"
        )
    arch = config.get("architecture") or {}
    if arch.get("network", "mlp") != "mlp":
        raise SystemExit(f"{folder}: only MLP experts are supported, got {arch.get('network')!r}")
    act_space = config.get("action_space", "{}")
    act_space = json.loads(act_space) if isinstance(act_space, str) else act_space
    wanted = "Box" if kind == "squashed" else "Discrete"
    if act_space.get("type") != wanted:
        raise SystemExit(
            f"{folder}: a {kind} expert needs a {wanted} action space, got {act_space}"
        )
    default_act = "tanh" if kind == "torch" else "relu"
    hidden = [int(h) for h in arch.get("hidden_sizes", (64, 64))]
    activation = arch.get("activation", default_act)
    tensors = dict(load_file(folder / "model.safetensors"))
    stats = None
    box = None
    if kind == "squashed":
        box = (
            np.asarray(act_space["low"], dtype=np.float32).reshape(-1),
            np.asarray(act_space["high"], dtype=np.float32).reshape(-1),
        )
        if config.get("normalize_obs", False):
            stats = (tensors.pop("obs_mean"), tensors.pop("obs_var"))
        tensors = {k.removeprefix("net."): v for k, v in tensors.items() if k.startswith("net.")}
    elif kind == "torch":
        if "log_std" in tensors:
            raise SystemExit(
                f"{folder}: a Gaussian (Box-action) policy; only Discrete is supported"
            )
        if config.get("normalize_obs", False):
            stats = (tensors.pop("obs_mean"), tensors.pop("obs_var"))
        tensors = {k.removeprefix("net."): v for k, v in tensors.items() if k.startswith("net.")}
    net = _mlp(tensors, hidden, activation)
    expert = ExpertNet(net, stats, int(act_space.get("start", 0)), box)
    outputs = int(net[-1].out_features)
    fits = outputs in (expert.n_out, 2 * expert.n_out) if box else outputs == int(act_space["n"])
    if not fits:
        raise SystemExit(f"{folder}: the net has {outputs} outputs for {act_space}")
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
        return torch.as_tensor(self.expert.act(observation))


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


TUNED: dict[str, dict[str, Any]] = {
    "Hopper": {
        "source": "imitation's benchmark settings for seals/Hopper-v0 "
        "(benchmarking/example_{bc,dagger,gail,airl}_seals_hopper_best_hp_eval.json)",
        "bc": {
            "batch_size": 64,
            "l2_weight": 1.3610189916104634e-6,
            "lr": 7.172435323620212e-4,
            "n_epochs": 20,
        },
        "dagger": {
            "batch_size": 16,
            "l2_weight": 1e-4,
            "lr": 1e-3,
            "n_epochs": 1,
            "beta_decay": 0.7,
            "round_min_episodes": 10,
            "total_timesteps": 100_000,
        },
        "gail": {
            "demo_batch_size": 128,
            "gen_replay_buffer_capacity": 4096,
            "n_disc_updates_per_round": 8,
            "rollout": 4096,  # env steps per round, over the 8 envs
            "ppo": {
                "batch_size": 512,
                "clip_range": 0.1,
                "ent_coef": 0.001255299425412744,
                "gae_lambda": 0.98,
                "gamma": 0.995,
                "learning_rate": 4.3984856156897565e-5,
                "max_grad_norm": 0.9,
                "n_epochs": 20,
                "vf_coef": 0.20315938606555833,
            },
        },
        "airl": {
            "demo_batch_size": 2048,
            "gen_replay_buffer_capacity": 8192,
            "n_disc_updates_per_round": 16,
            "rollout": 8192,
            "ppo": {
                "batch_size": 512,
                "clip_range": 0.1,
                "ent_coef": 0.009709494745755033,
                "gae_lambda": 0.98,
                "gamma": 0.995,
                "learning_rate": 0.0005807211840258373,
                "max_grad_norm": 0.9,
                "n_epochs": 20,
                "vf_coef": 0.20315938606555833,
            },
        },
    }
}
"""imitation's own tuned settings per MuJoCo task (its benchmark, on the seals variant), which
a user of imitation on that task would start from; tasks not here get its defaults."""


def tuned(env_id: str) -> dict[str, Any] | None:
    """imitation's tuned settings for ``env_id``'s robot (``Hopper-v5``, its continuing variant)."""
    name = env_id.rsplit("/", 1)[-1].rsplit("-v", 1)[0].removeprefix("Continuing")
    return TUNED.get(name)


def peer_env(env_id: str) -> tuple[str, dict[str, Any]]:
    """``env_id`` as this gymnasium (0.29) makes it: the id and its keyword arguments.

    gymnasium 0.29 has MuJoCo ``-v4`` tasks, not ``-v5``: a ``-v5`` id runs as its ``-v4``, the
    same model, observation and reward but for one step (v4 also pays the alive bonus on the
    step that ends an episode). apprentice's continuing-physics variants
    (``apprentice/ContinuingHopper-v5``) are rebuilt from the same arguments apprentice gives
    them: no termination when unhealthy, the position observed, 1,000 steps.
    """
    kwargs: dict[str, Any] = {}
    if env_id.startswith("apprentice/Continuing"):
        env_id = env_id.removeprefix("apprentice/Continuing")
        kwargs = {"terminate_when_unhealthy": False, "max_episode_steps": 1000}
        kwargs["exclude_current_positions_from_observation"] = False
    if env_id not in gym.registry and env_id.endswith("-v5"):
        env_id = env_id.removesuffix("-v5") + "-v4"
    return env_id, kwargs


def make_env(env_id: str) -> gym.Env[Any, Any]:
    name, kwargs = peer_env(env_id)
    return gym.make(name, **kwargs)


def make_venv(env_id: str, rng: np.random.Generator, n_envs: int = N_ENVS) -> VecEnv:
    """imitation's vector env (``make_vec_env`` with ``RolloutInfoWrapper``) for ``env_id``."""
    name, kwargs = peer_env(env_id)
    steps = kwargs.pop("max_episode_steps", None)
    return make_vec_env(
        name,
        rng=rng,
        n_envs=n_envs,
        max_episode_steps=steps,
        env_make_kwargs=kwargs or None,
        post_wrappers=[lambda env, _: RolloutInfoWrapper(env)],
    )


def make_bc(
    env: gym.Env[Any, Any] | VecEnv,
    rng: np.random.Generator,
    batch_size: int,
    logger: imit_logger.HierarchicalLogger,
    demonstrations: Any = None,
    hp: dict[str, Any] | None = None,
) -> bc.BC:
    """imitation's BC: its defaults, or its benchmark's tuned ``hp`` (batch, lr, l2, and its
    ``FeedForward32Policy`` with a running normalisation of observations)."""
    if hp is None:
        extra: dict[str, Any] = {"batch_size": batch_size}
    else:
        policy = FeedForward32Policy(
            env.observation_space,
            env.action_space,
            lr_schedule=lambda _: hp["lr"],
            features_extractor_class=NormalizeFeaturesExtractor,
            features_extractor_kwargs={"normalize_class": RunningNorm},
        )
        extra = {"policy": policy, "batch_size": hp["batch_size"], "l2_weight": hp["l2_weight"]}
        extra["optimizer_kwargs"] = {"lr": hp["lr"]}
    return bc.BC(
        observation_space=env.observation_space,
        action_space=env.action_space,
        rng=rng,
        demonstrations=demonstrations,
        device="cpu",
        custom_logger=logger,
        **extra,
    )


def bc_train_kwargs(n_batches: int | None, n_epochs: int | None = None) -> dict[str, Any]:
    # log_rollouts_venv=None: DAgger would otherwise roll the policy out for stats every 500
    # batches inside the timed training (plain BC.train() does not by default)
    budget = {"n_batches": n_batches} if n_epochs is None else {"n_epochs": n_epochs}
    return {**budget, "log_rollouts_venv": None, "progress_bar": False}


def run_bc(
    env_id: str, demos: list[types.Trajectory], seed: int, args: argparse.Namespace, tmp: str
) -> tuple[BasePolicy, dict[str, Any]]:
    torch.manual_seed(seed)
    hp = (tuned(env_id) or {}).get("bc")
    env = make_env(env_id)
    rng = np.random.default_rng(seed)
    trainer = make_bc(env, rng, args.batch_size, quiet_logger(tmp), demos, hp)
    env.close()
    start = time.perf_counter()
    trainer.train(**bc_train_kwargs(args.bc_batches, hp and hp["n_epochs"]))
    train_s = time.perf_counter() - start
    if hp is None:
        n_batches = args.bc_batches
    else:  # its loader drops the last, partial batch of each epoch
        n_batches = hp["n_epochs"] * (sum(len(t) for t in demos) // hp["batch_size"])
    return trainer.policy, {"train_s": train_s, "env_steps": 0, "n_batches": n_batches}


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
    hp = (tuned(env_id) or {}).get("dagger")
    venv = StepCounter(make_venv(env_id, rng))
    logger = quiet_logger(tmp)
    trainer = SimpleDAggerTrainer(
        venv=venv,
        scratch_dir=Path(tmp) / "dagger",
        expert_policy=ExpertPolicy(expert, venv),
        rng=rng,
        expert_trajs=demos,
        bc_trainer=make_bc(venv, rng, args.batch_size, logger, hp=hp),
        custom_logger=logger,
        **({} if hp is None else {"beta_schedule": ExponentialBetaSchedule(hp["beta_decay"])}),
    )
    start = time.perf_counter()
    if hp is not None:  # imitation's benchmark protocol: one train() call over its budget
        trainer.train(
            total_timesteps=hp["total_timesteps"],
            rollout_round_min_episodes=hp["round_min_episodes"],
            bc_train_kwargs=bc_train_kwargs(None, hp["n_epochs"]),
        )
    # One train() call per round: each runs exactly one round of >= S steps (a single call with
    # total_timesteps = R*S can run fewer rounds when a round overshoots S, e.g. 8 CartPole
    # episodes of 500 steps ending together).
    for _ in range(args.dagger_rounds if hp is None else 0):
        trainer.train(
            total_timesteps=args.dagger_steps_per_round,
            rollout_round_min_timesteps=args.dagger_steps_per_round,
            bc_train_kwargs=bc_train_kwargs(args.bc_batches),
        )
    train_s = time.perf_counter() - start
    venv.close()
    demo_steps = sum(len(t) for t in demos)
    labelled = sum(len(t) for t in getattr(trainer, "_all_demos", [])) - demo_steps
    per_round = args.bc_batches if hp is None else None  # epochs: rounds differ in batches
    return trainer.policy, {
        "train_s": train_s,
        "env_steps": venv.steps,
        "n_batches": per_round and per_round * trainer.round_num,
        "dagger_rounds": trainer.round_num,
        "n_batches_per_round": per_round,
        "labelled_steps": labelled,  # steps of finished episodes, what DAgger trains on
    }


def evaluate(act: Any, env_id: str, episodes: int) -> tuple[float, float]:
    """Mean and std of the return of ``act(obs_batch) -> action_batch`` over seeded episodes."""
    env = make_env(env_id)
    discrete = isinstance(env.action_space, gym.spaces.Discrete)
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + i)
        total, done = 0.0, False
        while not done:
            action = np.asarray(act(obs[None]))
            obs, reward, terminated, truncated, _ = env.step(
                int(action.reshape(-1)[0]) if discrete else action.reshape(env.action_space.shape)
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
    env = make_env(env_id)
    obs_shape, space = env.observation_space.shape, env.action_space
    env.close()
    n_actions = (
        int(space.n) if isinstance(space, gym.spaces.Discrete) else int(np.prod(space.shape))
    )
    if demos[0].obs.shape[1:] != obs_shape:
        raise SystemExit(
            f"demos hold observations of shape {demos[0].obs.shape[1:]}, {env_id} {obs_shape}"
        )
    if expert.net[0].in_features != int(np.prod(obs_shape)) or expert.n_out != n_actions:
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

    name, kwargs = peer_env(args.env)
    hp = tuned(args.env)
    base = {"lib": "imitation", "env": args.env, "env_run": name, "env_kwargs": kwargs}
    base["settings"] = hp["source"] if hp else "imitation's defaults"
    print(f"imitation on {args.env}: runs {name} {kwargs or ''}, {base['settings']}", flush=True)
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
