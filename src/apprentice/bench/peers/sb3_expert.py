"""Peer runner: a stable-baselines3 expert (sb3-contrib's TRPO and CrossQ), as apprentice's expert cells.

Runs in any Python with stable-baselines3, sb3-contrib and Gymnasium (apprentice's ``[bench]``
extra installs them next to apprentice, so ``--peer stable-baselines3=$(which python)`` will
do) and never imports apprentice. Learners: PPO, A2C, DQN, SAC, TD3 (stable-baselines3), TRPO
and CrossQ (sb3-contrib); stable-baselines3 has no ACKTR.

Settings (``--settings``):

- ``rl-zoo`` (the default): rl-zoo's hyperparameters of the learner on the task, from
  ``rl_zoo.json`` beside this script (its ``about`` says where they come from); a task the zoo
  has no entry of for the learner is refused;
- a JSON file of an apprentice learner's config (the fields ``apprentice expert config ALGO``
  lists, as the bench's expert cell resolved them): translated field by field (:func:`translate`);
  a field stable-baselines3 cannot express at the given value is refused, never dropped.

The protocol is apprentice's ``expert`` cells': the clock starts with training; every
``--eval-every`` env steps the policy plays ``--check-episodes`` episodes (most likely actions,
episode i from ``reset(seed=SEED + i)``; their time counts in ``train_s`` and is reported as
``eval_s``), checked where apprentice's learners call back: after an update, so here as the next
rollout starts and when training ends; training stops at ``--steps``, after ``--time-s`` seconds, or when that mean reaches
``--target`` (at the next vector step: stable-baselines3 stops a run only from a step's
callback; with ``--train-on`` the evaluations only record when it was first reached); then ``--eval-episodes`` episodes, episode i from ``reset(seed=EVAL_SEED + i)``
(``--eval-seed``, 1000), score the policy. Writes one JSON record.

    python sb3_expert.py --env Hopper-v5 --algo td3 --seed 0 --steps 300000 \\
        --time-s 3600 --target 3245.8 --out peer.json
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from stable_baselines3.common.callbacks import BaseCallback

EVAL_SEED = 1000
LEARNERS = ("ppo", "a2c", "trpo", "dqn", "sac", "td3", "crossq")
ZOO_FILE = Path(__file__).with_name("rl_zoo.json")
ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}
OPTIMIZERS = {"rmsprop": torch.optim.RMSprop, "adam": torch.optim.Adam}
WRAPPER_KEYS = ("n_envs", "normalize", "noise_type", "noise_std")
"""rl-zoo's keys that are not the learner's arguments (env copies, VecNormalize, action noise)."""


def zoo_settings(algo: str, env_id: str) -> dict[str, Any]:
    """rl-zoo's entry for ``algo`` on ``env_id`` (or on the group ``env_id`` belongs to)."""
    table = json.loads(ZOO_FILE.read_text())
    entries = table.get(algo, {})
    group = next((g for g, ids in table["groups"].items() if env_id in ids), None)
    entry = entries.get(env_id, entries.get(group) if group else None)
    if entry is None:
        known = ", ".join(k for k in entries if k not in table["groups"]) or "none"
        raise SystemExit(f"rl-zoo has no {algo} settings for {env_id} in {ZOO_FILE.name} ({known})")
    return dict(entry)


def translate(algo: str, config: dict[str, Any]) -> dict[str, Any]:
    """apprentice's config of ``algo`` as stable-baselines3's arguments (rl-zoo's key form).

    Every field is either translated, or one with no effect on the result (``threads``), or
    refused when stable-baselines3 cannot express its value.
    """
    c, out, done = dict(config), {}, {"threads"}

    def take(*names: str) -> list[Any]:
        done.update(names)
        return [c[n] for n in names]

    def refuse(field: str, why: str) -> None:
        raise SystemExit(
            f"{algo}: {field}={c[field]!r} has no stable-baselines3 counterpart ({why})"
        )

    def schedule(value: float, kind: str) -> Any:
        return f"lin_{value!r}" if kind == "linear" else value

    n_envs, gamma, lr, hidden, activation = take(
        "n_envs", "gamma", "learning_rate", "hidden_sizes", "activation"
    )
    out.update(n_envs=n_envs, gamma=gamma)
    net: dict[str, Any] = {"activation_fn": activation}
    if algo in ("ppo", "a2c", "trpo"):
        (kind,) = take("lr_schedule")
        n_steps, lam, norm_adv, norm_obs, norm_rew, log_std, ent = take(
            "n_steps",
            "gae_lambda",
            "normalize_advantage",
            "normalize_obs",
            "normalize_reward",
            "log_std_init",
            "ent_coef",
        )
        out.update(learning_rate=schedule(lr, kind), n_steps=n_steps, gae_lambda=lam)
        out.update(normalize_advantage=norm_adv)
        if norm_obs or norm_rew:
            out["normalize"] = {"norm_obs": bool(norm_obs), "norm_reward": bool(norm_rew)}
        net.update(net_arch={"pi": list(hidden), "vf": list(hidden)}, log_std_init=log_std)
        if algo == "trpo":
            if ent:
                refuse("ent_coef", "sb3-contrib's TRPO has no entropy bonus")
            for name in ("vf_coef", "max_grad_norm"):  # its critic has its own optimizer
                if take(name)[0]:
                    refuse(name, "sb3-contrib's TRPO fits its critic apart, unclipped")
            keys = ("critic_batch_size", "n_critic_updates", "cg_iters", "cg_damping")
            batch, updates, cg, damping = take(*keys)
            shrink, steps, kl = take("line_search_shrink", "line_search_steps", "max_kl")
            out.update(batch_size=batch, n_critic_updates=updates, cg_max_steps=cg)
            out.update(cg_damping=damping, line_search_shrinking_factor=shrink)
            out.update(line_search_max_iter=steps, target_kl=kl)
        else:
            vf, clip_norm = take("vf_coef", "max_grad_norm")
            out.update(ent_coef=ent, vf_coef=vf, max_grad_norm=clip_norm)
        if algo == "ppo":
            batch, epochs, clip, clip_kind, clip_vf, kl = take(
                "batch_size",
                "n_epochs",
                "clip_range",
                "clip_schedule",
                "clip_range_vf",
                "target_kl",
            )
            out.update(batch_size=batch, n_epochs=epochs, clip_range=schedule(clip, clip_kind))
            out.update(clip_range_vf=clip_vf or None, target_kl=kl or None)
        if algo == "a2c":
            alpha, eps = take("rms_alpha", "rms_eps")
            out.update(use_rms_prop=True, rms_prop_eps=eps)
            net.update(optimizer_class="rmsprop", optimizer_kwargs={"alpha": alpha, "eps": eps})
    elif algo == "dqn":
        if take("double_dqn")[0]:
            refuse("double_dqn", "stable-baselines3's DQN is the plain one")
        if not take("huber")[0]:
            refuse("huber", "stable-baselines3's DQN always takes the Huber loss")
        keys = (
            "buffer_size",
            "learning_starts",
            "batch_size",
            "train_freq",
            "gradient_steps",
            "target_update_interval",
            "tau",
            "exploration_fraction",
            "exploration_initial_eps",
            "exploration_final_eps",
        )
        out.update(zip(keys, take(*keys), strict=True), learning_rate=lr)
        (clip_norm,) = take("max_grad_norm")
        out["max_grad_norm"] = clip_norm or 1e9  # 0: no clipping
        net["net_arch"] = list(hidden)
    else:  # sac, td3, crossq
        keys = ("buffer_size", "learning_starts", "batch_size", "train_freq")
        out.update(zip(keys, take(*keys), strict=True), learning_rate=lr)
        (ratio,) = take("utd_ratio")  # gradient steps per env step; train_freq is vector steps
        out["gradient_steps"] = max(1, round(ratio * c["train_freq"] * n_envs))
        if take("normalize_obs")[0]:
            out["normalize"] = {"norm_obs": True, "norm_reward": False}
        net["net_arch"] = list(hidden)
        if algo == "td3":
            keys = ("tau", "policy_delay", "target_policy_noise", "target_noise_clip")
            out.update(zip(keys, take(*keys), strict=True))
            out.update(noise_type="normal", noise_std=take("action_noise")[0])
        else:
            ent, init, target, every = take(
                "ent_coef", "ent_coef_init", "target_entropy", "target_update_interval"
            )
            out["ent_coef"] = ent if ent else f"auto_{init!r}"
            out["target_entropy"] = "auto" if target is None else target
        if algo == "sac":
            out.update(tau=take("tau")[0], target_update_interval=every)
        if algo == "crossq":
            take("tau", "target_update_interval")  # CrossQ has no target networks
            out["policy_delay"] = take("policy_delay")[0]
            beta1, momentum, eps, warmup = take(
                "adam_beta1", "bn_momentum", "bn_eps", "renorm_warmup"
            )
            net.update(batch_norm_momentum=momentum, batch_norm_eps=eps)
            net.update(renorm_warmup_steps=warmup, optimizer_kwargs={"betas": [beta1, 0.999]})
    out["policy_kwargs"] = net
    left = sorted(set(c) - done)
    if left:
        raise SystemExit(f"{algo}: no translation of {', '.join(left)} to stable-baselines3")
    return out


def _schedule(value: Any) -> Any:
    """rl-zoo's ``lin_X``: X falling linearly to 0 over training; else the value."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda remaining: remaining * start
    return value


def build(algo: str, env_id: str, seed: int, given: dict[str, Any]) -> tuple[Any, Any]:
    """The learner ``algo`` with ``given`` settings (rl-zoo's key form) and its training env."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
    from stable_baselines3.common.vec_env import VecNormalize

    kwargs = {k: v for k, v in given.items() if k not in WRAPPER_KEYS}
    env = make_vec_env(env_id, n_envs=int(given.get("n_envs", 1)), seed=seed)
    normalize = given.get("normalize", False)
    if normalize:
        options = normalize if isinstance(normalize, dict) else {}
        env = VecNormalize(env, gamma=kwargs.get("gamma", 0.99), **options)
    if "noise_type" in given:
        n = int(np.prod(env.action_space.shape))
        cls = NormalActionNoise if given["noise_type"] == "normal" else OrnsteinUhlenbeckActionNoise
        kwargs["action_noise"] = cls(np.zeros(n), given["noise_std"] * np.ones(n))
    for key in ("learning_rate", "clip_range"):
        if key in kwargs:
            kwargs[key] = _schedule(kwargs[key])
    net = dict(kwargs.pop("policy_kwargs", {}))
    if "activation_fn" in net:
        net["activation_fn"] = ACTIVATIONS[net["activation_fn"]]
    if "optimizer_class" in net:
        net["optimizer_class"] = OPTIMIZERS[net["optimizer_class"]]
    if "betas" in net.get("optimizer_kwargs", {}):
        net["optimizer_kwargs"] = {
            **net["optimizer_kwargs"],
            "betas": tuple(net["optimizer_kwargs"]["betas"]),
        }
    if algo in ("trpo", "crossq"):
        import sb3_contrib

        cls_: Any = {"trpo": sb3_contrib.TRPO, "crossq": sb3_contrib.CrossQ}[algo]
    else:
        cls_ = getattr(stable_baselines3, algo.upper())
    model = cls_("MlpPolicy", env, seed=seed, verbose=0, device="cpu", policy_kwargs=net, **kwargs)
    return model, env


def mean_return(model: Any, venv: Any, env_id: str, episodes: int, seed: int) -> float:
    """Mean return of the most likely actions, episode i from ``reset(seed=seed + i)``.

    Observations go through the training env's ``VecNormalize`` statistics (frozen) when it has
    them, as the learner saw them.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    env = gym.make(env_id)
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        total, done = 0.0, False
        while not done:
            seen = venv.normalize_obs(obs) if isinstance(venv, VecNormalize) else obs
            action, _ = model.predict(seen, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--env", required=True)
    p.add_argument("--algo", required=True, choices=LEARNERS)
    p.add_argument(
        "--settings", default="rl-zoo", help="rl-zoo, or an apprentice config's JSON file"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, required=True)
    p.add_argument("--time-s", type=float, default=None)
    p.add_argument("--target", type=float, default=None)
    p.add_argument("--train-on", action="store_true", help="reaching --target does not stop it")
    p.add_argument("--eval-every", type=int, default=10_000)
    p.add_argument("--check-episodes", type=int, default=10)
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--eval-seed", type=int, default=EVAL_SEED)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    # the threads apprentice's learner of the same cell may take (APPRENTICE_THREADS, which the
    # bench's workers set to their share of the cores)
    torch.set_num_threads(int(os.environ.get("APPRENTICE_THREADS", "1")))

    if args.settings == "rl-zoo":
        given = zoo_settings(args.algo, args.env)
    else:
        given = translate(args.algo, json.loads(Path(args.settings).read_text()))
    model, venv = build(args.algo, args.env, args.seed, given)
    state: dict[str, Any] = {"stopped": "budget", "next": args.eval_every, "evaluations": []}
    state["eval_s"] = 0.0

    class Watch(BaseCallback):
        """The clock and the target's checks, where apprentice's learners call back: after
        each update (here: as the next rollout starts, and when training ends)."""

        def _on_training_start(self) -> None:
            state["start"] = time.perf_counter()

        def _on_step(self) -> bool:
            elapsed = time.perf_counter() - state["start"]
            if args.time_s is not None and elapsed >= args.time_s:
                state["stopped"] = "time"
            return state["stopped"] == "budget"

        def _on_rollout_start(self) -> None:
            self.check()

        def _on_training_end(self) -> None:
            if state["stopped"] == "budget":
                self.check()

        def check(self) -> None:
            if args.target is None or self.num_timesteps < state["next"]:
                return
            began = time.perf_counter()
            state["next"] = self.num_timesteps + args.eval_every
            ret = mean_return(self.model, venv, args.env, args.check_episodes, args.seed)
            state["evaluations"].append(
                {
                    "env_steps": self.num_timesteps,
                    "train_s": began - state["start"],
                    "eval_s": state["eval_s"],
                    "mean_return": ret,
                }
            )
            state["eval_s"] += time.perf_counter() - began
            if ret >= args.target and not args.train_on:
                state["stopped"] = "target"  # the next step stops training

    model.learn(total_timesteps=args.steps, callback=Watch())
    train_s = time.perf_counter() - state["start"]
    env_steps = int(model.num_timesteps)
    final = mean_return(model, venv, args.env, args.eval_episodes, args.eval_seed)
    training = train_s - state["eval_s"]
    record = {
        "lib": "stable-baselines3",
        "version": stable_baselines3.__version__,
        "algo": args.algo,
        "env": args.env,
        "seed": args.seed,
        "return": final,
        "env_steps": env_steps,
        "train_s": train_s,
        "eval_s": state["eval_s"],
        "steps_per_second": env_steps / training if training > 0 else None,
        "stopped": state["stopped"],
        "target": args.target,
        "target_evaluations": state["evaluations"],
        "settings": json.dumps(given, sort_keys=True),
        "settings_from": "rl-zoo" if args.settings == "rl-zoo" else "apprentice's config",
        "threads": torch.get_num_threads(),
    }
    args.out.write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
