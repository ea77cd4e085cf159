"""Peer runner: the `imitation` library's (1.0.1) GAIL, AIRL and SQIL, as its documentation sets them up.

Runs in the peer virtual env (``benchmarks/peers/README.md``) and never imports apprentice; it
reads the demos ``.npz`` apprentice exports (helpers shared with ``imitation_bc_dagger.py``).

Setup per imitation's GAIL/AIRL tutorials for CartPole: stable-baselines3 PPO (``MlpPolicy``,
batch_size 64, ent_coef 0, learning_rate 4e-4, gamma 0.95, n_epochs 5) on 8 envs (``make_vec_env``
with ``RolloutInfoWrapper``); GAIL's ``BasicRewardNet`` and AIRL's ``BasicShapedRewardNet`` with
``RunningNorm`` inputs; ``demo_batch_size`` 1024 (or all the demonstrated steps, if fewer),
``gen_replay_buffer_capacity`` 512, ``n_disc_updates_per_round`` 8 (GAIL) / 16 (AIRL),
``allow_variable_horizon`` (its episodes end early; imitation warns this biases the result).
On a MuJoCo task of imitation's own benchmark (``TUNED`` in ``imitation_bc_dagger.py``: Hopper)
GAIL and AIRL take the settings that benchmark tuned for it instead (its
``benchmarking/example_{gail,airl}_seals_hopper_best_hp_eval.json``: PPO's rollouts, learning
rate, epochs and the rest, a 64-64 ReLU policy on running-normalised observations, and the
reward net's output normalised by a running norm as well).
SQIL: imitation's ``SQIL`` with its defaults (stable-baselines3's DQN, or its SAC for Box actions,
``MlpPolicy``) on the same 8 envs.
Every ``--eval-every`` generator steps (one round; ``--steps`` is rounded up to whole ones) the policy plays ``--check-episodes`` seeded episodes
(untimed) to find when it first reaches ``--threshold`` of the expert-normalized return; at the
end it plays ``--eval-episodes`` episodes, episode i from ``reset(seed=1000 + i)``.

    /work/peer-venvs/imitation/bin/python benchmarks/peers/imitation_adversarial.py \\
        --env CartPole-v1 --demos demos.npz --algo gail --steps 200000 \\
        --random-return 22 --expert-return 500 --out peer.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from imitation.algorithms.adversarial.airl import AIRL
from imitation.algorithms.adversarial.gail import GAIL
from imitation.policies.base import NormalizeFeaturesExtractor
from imitation.rewards.reward_nets import (
    BasicRewardNet,
    BasicShapedRewardNet,
    NormalizedRewardNet,
    RewardNet,
)
from imitation.util.networks import RunningNorm
from stable_baselines3 import PPO
from stable_baselines3.ppo import MlpPolicy

sys.path.insert(0, str(Path(__file__).parent))
from imitation_bc_dagger import (
    N_ENVS,
    evaluate,
    load_demos,
    make_venv,
    peer_env,
    policy_act,
    quiet_logger,
    tuned,
)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", required=True)
    p.add_argument("--demos", type=Path, required=True)
    p.add_argument("--n-traj", type=int, default=1)
    p.add_argument("--algo", choices=("gail", "airl", "sqil"), required=True)
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-every", type=int, default=16_384)
    p.add_argument("--check-episodes", type=int, default=10)
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--threshold", type=float, default=0.97)
    p.add_argument("--random-return", type=float, required=True)
    p.add_argument("--expert-return", type=float, required=True)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()

    demos = load_demos(args.demos)[: args.n_traj]
    rng = np.random.default_rng(args.seed)
    venv = make_venv(args.env, rng)
    hp = (tuned(args.env) or {}).get(args.algo)
    args.settings = tuned(args.env)["source"] if hp else "imitation's defaults"
    print(f"imitation {args.algo} on {args.env}: runs {peer_env(args.env)}, {args.settings}")
    if args.algo == "sqil":
        run_sqil(args, demos, venv)
        return
    if hp is None:  # its GAIL/AIRL tutorials' settings
        learner = PPO(
            env=venv,
            policy=MlpPolicy,
            batch_size=64,
            ent_coef=0.0,
            learning_rate=0.0004,
            gamma=0.95,
            n_epochs=5,
            seed=args.seed,
            device="cpu",
        )
    else:
        policy_kwargs = {
            "activation_fn": torch.nn.ReLU,
            "features_extractor_class": NormalizeFeaturesExtractor,
            "features_extractor_kwargs": {"normalize_class": RunningNorm},
            "net_arch": {"pi": [64, 64], "vf": [64, 64]},
        }
        learner = PPO(
            env=venv,
            policy=MlpPolicy,
            policy_kwargs=policy_kwargs,
            n_steps=hp["rollout"] // N_ENVS,
            seed=args.seed,
            device="cpu",
            **hp["ppo"],
        )
    n_steps = sum(len(t.acts) for t in demos)
    with tempfile.TemporaryDirectory(prefix="imitation-adv-") as tmp:
        common = {
            "demonstrations": demos,
            "demo_batch_size": min(hp["demo_batch_size"] if hp else 1024, n_steps),
            "gen_replay_buffer_capacity": hp["gen_replay_buffer_capacity"] if hp else 512,
            "venv": venv,
            "gen_algo": learner,
            "allow_variable_horizon": True,
            "custom_logger": quiet_logger(tmp),
            "log_dir": tmp,
        }
        shaped = args.algo == "airl"
        net: RewardNet = (BasicShapedRewardNet if shaped else BasicRewardNet)(
            venv.observation_space, venv.action_space, normalize_input_layer=RunningNorm
        )
        if hp is not None:
            net = NormalizedRewardNet(net, normalize_output_layer=RunningNorm)
        updates = hp["n_disc_updates_per_round"] if hp else (16 if shaped else 8)
        trainer = (AIRL if shaped else GAIL)(
            reward_net=net, n_disc_updates_per_round=updates, **common
        )
        span = args.expert_return - args.random_return
        train_s, reached, done, curve = 0.0, None, 0, []
        while done < args.steps:
            start = time.perf_counter()
            trainer.train(args.eval_every)  # whole rounds: it refuses fewer steps than one
            train_s += time.perf_counter() - start
            done = learner.num_timesteps
            ret, _ = evaluate(policy_act(learner.policy), args.env, args.check_episodes)
            curve.append((int(done), (ret - args.random_return) / span))
            if reached is None and curve[-1][1] >= args.threshold:
                reached = {"env_steps": done, "train_s": train_s}
            print(f"imitation {args.algo} {args.env} steps={done} return={ret:.1f}", flush=True)
        final, std = evaluate(policy_act(learner.policy), args.env, args.eval_episodes)
    write_record(args, args.algo, final, std, int(done), train_s, reached, curve)


def write_record(
    args: argparse.Namespace,
    algo: str,
    final: float,
    std: float,
    env_steps: int,
    train_s: float,
    reached: dict | None,
    curve: list[tuple[int, float]],
) -> None:
    """The run's JSON record in ``--out``."""
    record = {
        "lib": "imitation",
        "algo": algo,
        "env": args.env,
        "n_traj": args.n_traj,
        "seed": args.seed,
        "return": final,
        "std": std,
        "env_steps": env_steps,
        "train_s": train_s,
        "reached": reached,
        "curve": curve,
        "env_run": peer_env(args.env)[0],
        "settings": args.settings,
    }
    args.out.write_text(json.dumps(record, indent=2) + "\n")


def run_sqil(args: argparse.Namespace, demos: list, venv: object) -> None:
    """imitation's SQIL (DQN, its defaults) in one ``train`` call, checked every ``--eval-every``
    steps by a callback whose time is taken out of the clock."""
    from imitation.algorithms.sqil import SQIL
    from stable_baselines3 import DQN, SAC
    from stable_baselines3.common.callbacks import BaseCallback

    box = isinstance(venv.action_space, gym.spaces.Box)
    trainer = SQIL(
        venv=venv,
        demonstrations=demos,
        policy="MlpPolicy",
        rl_algo_class=SAC if box else DQN,
        rl_kwargs={"seed": args.seed},
    )
    span = args.expert_return - args.random_return
    state = {"reached": None, "eval_s": 0.0, "next": args.eval_every, "curve": []}
    start = time.perf_counter()

    class Check(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= state["next"]:
                t = time.perf_counter()
                state["next"] += args.eval_every
                ret, _ = evaluate(policy_act(trainer.policy), args.env, args.check_episodes)
                state["curve"].append((self.num_timesteps, (ret - args.random_return) / span))
                if state["reached"] is None and state["curve"][-1][1] >= args.threshold:
                    clock = t - start - state["eval_s"]
                    state["reached"] = {"env_steps": self.num_timesteps, "train_s": clock}
                print(f"imitation sqil {args.env} steps={self.num_timesteps} return={ret:.1f}")
                state["eval_s"] += time.perf_counter() - t
            return True

    trainer.train(total_timesteps=args.steps, callback=Check())
    train_s = time.perf_counter() - start - state["eval_s"]
    done, reached = trainer.rl_algo.num_timesteps, state["reached"]
    final, std = evaluate(policy_act(trainer.policy), args.env, args.eval_episodes)
    write_record(args, "sqil", final, std, int(done), train_s, reached, state["curve"])


if __name__ == "__main__":
    main()
