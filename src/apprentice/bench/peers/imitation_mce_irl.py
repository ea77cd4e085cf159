"""Peer runner: the `imitation` library's (HumanCompatibleAI, 1.0.1) maximum-causal-entropy IRL.

Runs in imitation's own virtual env (see benchmarks/peers/README.md), so it never imports
apprentice. It reads a known tabular MDP and its demonstrations from an ``.npz``:

* ``transitions`` (S, A, S), ``features`` (S, K), ``start`` (S,): the dynamics, the state
  features the reward is learnt over, and the start distribution;
* ``horizon``: T, the demonstrations' length; ``discount``: the discount MCE IRL uses;
* ``demo_obs`` (n, T + 1) and ``demo_acts`` (n, T): state and action indices.

It trains as a user of imitation would: ``seals.base_envs.TabularModelPOMDP`` (the env type
``imitation.algorithms.mce_irl.MCEIRL`` takes) with ``observation_matrix = features``,
``horizon = T`` and a zero true reward (MCE IRL never reads it); the demonstrations as
``imitation.data.types.Trajectory`` objects (MCEIRL turns them into a discounted state
occupancy measure); a ``BasicRewardNet`` of the state only; MCEIRL's defaults (Adam, and its
``linf_eps=1e-3`` / ``grad_l2_eps=1e-4`` early stop) except ``--lr`` and ``discount``;
``MCEIRL.train(max_iter=N)``.

    /work/peer-venvs/imitation/bin/python benchmarks/peers/imitation_mce_irl.py \\
        --mdp world.npz --out mce.json [--seed 0] [--linear | --mlp] [--lr 0.01] \\
        [--iterations 1000]

Writes ``{"reward": [R(s) for every s], "train_s", "iterations", "library", "reward_net"}``
plus ``iterations_run`` (MCEIRL stops early once its tolerances are met) and ``linf_delta``
(the largest gap between the demonstrations' occupancy measure and the learnt reward's, as
MCEIRL computes it, before its last step).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import warnings
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import torch
from imitation.algorithms.mce_irl import MCEIRL
from imitation.data import types
from imitation.rewards.reward_nets import BasicRewardNet
from imitation.util import logger as imit_logger
from seals.base_envs import TabularModelPOMDP

KEYS = ("transitions", "features", "start", "horizon", "discount", "demo_obs", "demo_acts")
DEFAULT_LR = 1e-2  # MCEIRL's default optimizer_kwargs
DEFAULT_ITERATIONS = 1000  # MCEIRL.train's default max_iter


def load_mdp(path: Path) -> dict[str, Any]:
    """The arrays of ``path``, checked against one another."""
    with np.load(path, allow_pickle=False) as npz:
        missing = [k for k in KEYS if k not in npz.files]
        if missing:
            raise SystemExit(f"{path}: missing key(s) {missing} (needs {', '.join(KEYS)})")
        data = {k: npz[k] for k in KEYS}
    P = np.asarray(data["transitions"], dtype=np.float64)
    if P.ndim != 3 or P.shape[0] != P.shape[2]:
        raise SystemExit(f"{path}: transitions must be (S, A, S), got {P.shape}")
    n_states, n_actions = P.shape[:2]
    features = np.asarray(data["features"], dtype=np.float64)
    if features.ndim != 2 or features.shape[0] != n_states:
        raise SystemExit(f"{path}: features must be ({n_states}, K), got {features.shape}")
    start = np.asarray(data["start"], dtype=np.float64).reshape(-1)
    if start.shape != (n_states,):
        raise SystemExit(f"{path}: start must be ({n_states},), got {start.shape}")
    horizon = int(data["horizon"])
    obs = np.asarray(data["demo_obs"]).astype(np.int64)
    acts = np.asarray(data["demo_acts"]).astype(np.int64)
    if obs.ndim != 2 or obs.shape[1] != horizon + 1 or acts.shape != (len(obs), horizon):
        raise SystemExit(
            f"{path}: demo_obs must be (n, {horizon + 1}) and demo_acts (n, {horizon}), "
            f"got {obs.shape} and {acts.shape}"
        )
    if len(obs) == 0:
        raise SystemExit(f"{path}: no demonstrations")
    if obs.min() < 0 or obs.max() >= n_states or acts.min() < 0 or acts.max() >= n_actions:
        raise SystemExit(f"{path}: demo_obs/demo_acts hold indices outside the MDP")
    return {
        "transitions": P,
        "features": features,
        "start": start,
        "horizon": horizon,
        "discount": float(data["discount"]),
        "demo_obs": obs,
        "demo_acts": acts,
    }


def make_env(mdp: dict[str, Any]) -> TabularModelPOMDP:
    """seals' tabular POMDP: the state's observation is its feature vector."""
    n_states = mdp["transitions"].shape[0]
    return TabularModelPOMDP(
        transition_matrix=mdp["transitions"],
        observation_matrix=mdp["features"],
        reward_matrix=np.zeros(n_states),  # MCE IRL learns the reward; it never reads this
        horizon=mdp["horizon"],
        initial_state_dist=mdp["start"],
    )


def make_reward_net(env: TabularModelPOMDP, kind: str) -> tuple[BasicRewardNet, str]:
    """``BasicRewardNet`` of the state: linear (no hidden layer) or imitation's default MLP."""
    common = {"use_state": True, "use_action": False, "use_next_state": False, "use_done": False}
    if kind == "linear":
        # imitation's documented linear approximator: build_mlp with hid_sizes=() is one
        # nn.Linear, which always has a bias (build_mlp has no option to drop it). The bias's
        # gradient is zero up to float32 rounding (both occupancy measures have the same total
        # mass), but Adam normalises that rounding noise, so b drifts (by up to lr a step). A
        # constant shift changes no policy, so it only shifts the returned table.
        net = BasicRewardNet(env.observation_space, env.action_space, hid_sizes=(), **common)
        return net, "BasicRewardNet(hid_sizes=()): linear theta . phi(s) + bias, state only"
    net = BasicRewardNet(env.observation_space, env.action_space, **common)
    return net, "BasicRewardNet default MLP: hid_sizes=(32, 32), ReLU, state only"


def reward_table(net: BasicRewardNet, env: TabularModelPOMDP) -> np.ndarray:
    """R(s) for every state, as MCEIRL evaluates it (the net on the observation matrix)."""
    x = torch.as_tensor(env.observation_matrix, dtype=net.dtype, device=net.device)
    with torch.no_grad():
        return net(x, None, None, None).reshape(-1).double().cpu().numpy()


def run(args: argparse.Namespace) -> dict[str, Any]:
    mdp = load_mdp(args.mdp)
    env = make_env(mdp)
    demos = [
        types.Trajectory(obs=obs, acts=acts, infos=None, terminal=True)
        for obs, acts in zip(mdp["demo_obs"], mdp["demo_acts"], strict=True)
    ]
    torch.manual_seed(args.seed)
    reward_net, description = make_reward_net(env, args.reward_net)
    calls = [0]  # MCEIRL evaluates the reward net once per iteration
    reward_net.register_forward_hook(lambda *_: calls.__setitem__(0, calls[0] + 1))
    with tempfile.TemporaryDirectory(prefix="imitation-peer-") as tmp:
        trainer = MCEIRL(
            demos,
            env,
            reward_net,
            rng=np.random.default_rng(args.seed),
            optimizer_kwargs={"lr": args.lr},
            discount=mdp["discount"],
            # imitation's logger with no output (its default prints a table every dump)
            custom_logger=imit_logger.configure(folder=tmp, format_strs=[]),
        )
        assert trainer.demo_state_om is not None
        demo_om = trainer.demo_state_om.copy()
        start = time.perf_counter()
        visitations = trainer.train(max_iter=args.iterations)
        train_s = time.perf_counter() - start
    iterations_run = calls[0]
    return {
        "reward": reward_table(reward_net, env).tolist(),
        "train_s": train_s,
        "iterations": args.iterations,
        "library": f"imitation {metadata.version('imitation')}",
        "reward_net": description,
        "iterations_run": iterations_run,
        "linf_delta": float(np.max(np.abs(demo_om - visitations))),
        "lr": args.lr,
        "seed": args.seed,
    }


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mdp", required=True, type=Path, help="the MDP and demonstrations (.npz)")
    p.add_argument("--out", required=True, type=Path, help="where to write the JSON result")
    p.add_argument("--seed", type=int, default=0)
    net = p.add_mutually_exclusive_group()
    net.add_argument(
        "--linear",
        dest="reward_net",
        action="store_const",
        const="linear",
        help="linear reward over the features (the default)",
    )
    net.add_argument(
        "--mlp",
        dest="reward_net",
        action="store_const",
        const="mlp",
        help="imitation's default BasicRewardNet MLP over the features",
    )
    p.set_defaults(reward_net="linear")
    p.add_argument("--lr", type=float, default=DEFAULT_LR, help="Adam's step size (MCEIRL's)")
    p.add_argument(
        "--iterations",
        type=int,
        default=DEFAULT_ITERATIONS,
        help="MCEIRL.train(max_iter=N) (MCEIRL's default)",
    )
    args = p.parse_args(argv)
    if args.iterations < 1 or args.lr <= 0:
        p.error("--iterations and --lr must be positive")
    return args


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(1)
    # imitation 1.0.1 logs float() of tensors that need grad; newer torch warns each time
    warnings.filterwarnings("ignore", message="Converting a tensor with requires_grad=True")
    result = run(args)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result) + "\n")
    print(
        f"{result['library']} MCE IRL ({args.reward_net}): {result['iterations_run']}/"
        f"{args.iterations} iterations, train_s={result['train_s']:.2f}, "
        f"linf_delta={result['linf_delta']:.2e}; wrote {args.out}"
    )


if __name__ == "__main__":
    main()
