"""Infrastructure shared by the RL learners: vector envs, on-policy rollouts, GAE, normalisation.

Only data movement and bookkeeping live here; each algorithm's loss and update live in its own
module (``ppo.py``, ``trpo.py``, ...).

Rollouts run on Gymnasium vector envs in the ``NEXT_STEP`` autoreset mode (Gymnasium's default,
used by CartPole's native vector env) or ``SAME_STEP``:

* ``NEXT_STEP``: the step after an episode ends only resets that copy (its action is ignored and
  its reward is 0). Such steps are marked invalid and left out of every loss; the observation
  returned with ``terminated``/``truncated`` is the true final observation.
* ``SAME_STEP``: the reset happens within the step; the final observation comes from
  ``info["final_obs"]`` and every step is valid.

**Staggered starts** (on-policy learners). Copies of a task whose episodes all last their time
limit (Pendulum, the continuing MuJoCo variants, any fixed horizon) stay in step forever: every
rollout shorter than an episode then holds one stretch of time only (32 steps of PPO's 32 copies
cover steps 0-31 of every episode, then 32-63, ...), and each update fits the policy to that
stretch alone. :func:`stagger_cuts` truncates each copy's first episode at its own fraction of
the time limit, so that the copies' episodes start evenly spread over it from then on (a
truncation, bootstrapped as the time limit's is).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode, VectorEnv

from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.nn.torch_policy import TorchPolicy

RewardFn = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], Any]
"""``reward_fn(obs, actions, next_obs, terminated) -> rewards``, batched over transitions.

Arrays are NumPy with a leading batch axis; the result may be NumPy or torch, shape ``(batch,)``.
When given to a learner it replaces the environment's reward (how GAIL, AIRL and IRL drive it).
"""


def as_vector_env(env: str | gym.Env[Any, Any] | VectorEnv, n_envs: int) -> VectorEnv:
    """``env`` as a vector env whose autoreset mode the rollouts support.

    An env id gives ``n_envs`` copies (Gymnasium's native vectorized env where there is one); a
    single env is wrapped in a one-copy :class:`~gymnasium.vector.SyncVectorEnv`.
    """
    if isinstance(env, str):
        vec = make_vec(env, n_envs)
    elif isinstance(env, VectorEnv):
        vec = env
    elif isinstance(env, gym.Env):
        single = env
        vec = gym.vector.SyncVectorEnv([lambda: single])
    else:
        raise UserError(
            f"env must be an env id, a gymnasium.Env or a VectorEnv, got {type(env).__name__}"
        )
    mode = autoreset_mode(vec)
    if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        raise UserError(
            f"vector env autoreset mode {mode} is not supported by the learners; "
            "use NEXT_STEP (Gymnasium's default) or SAME_STEP"
        )
    return vec


def autoreset_mode(vec: VectorEnv) -> AutoresetMode:
    """The env's autoreset mode (Gymnasium's default when it does not say)."""
    mode = vec.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
    return AutoresetMode(mode) if isinstance(mode, str) else mode


def stagger_cuts(vec: VectorEnv) -> np.ndarray | None:
    """Where each copy's first episode is truncated to spread the copies' starts (see above).

    Copy ``i`` of ``n`` is cut after ``i * T // n`` steps of the time limit ``T`` (copy 0 not at
    all: 0). None where there is nothing to spread or no way to do it: one copy, no time limit,
    or a vector env other than Gymnasium's :class:`~gymnasium.vector.SyncVectorEnv` and
    :class:`~gymnasium.vector.AsyncVectorEnv` (which reset chosen copies with ``reset_mask``).
    """
    n, kinds = vec.num_envs, (gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv)
    if n < 2 or not isinstance(vec, kinds) or type(vec) not in kinds:  # not a subclass either
        return None
    spec = vec.get_attr("spec")[0]  # the copies' own: a limit given to make_vec is only there
    limit = None if spec is None else spec.max_episode_steps
    return None if not limit else np.arange(n) * int(limit) // n


def check_spaces(vec: VectorEnv, policy_obs: gym.Space[Any], policy_act: gym.Space[Any]) -> None:
    """A clear error when an env does not match the spaces a learner was built for."""
    if (
        vec.single_action_space != policy_act
        or vec.single_observation_space.shape != policy_obs.shape
    ):
        raise UserError(
            f"the learner was built for {policy_obs} -> {policy_act}; the env is "
            f"{vec.single_observation_space} -> {vec.single_action_space}"
        )


def check_env_id(
    env_id: str, obs: gym.Space[Any], act: gym.Space[Any], what: str, **env_kwargs: Any
) -> None:
    """:func:`check_spaces` on one copy of ``env_id`` (made with ``env_kwargs``); the error starts with ``what``."""
    env = make_vec(env_id, 1, **env_kwargs)
    try:
        check_spaces(env, obs, act)
    except UserError as exc:
        raise UserError(f"{what}: {exc}") from exc
    finally:
        env.close()


class RunningMeanStd:
    """Running mean and variance over batches (parallel Welford / Chan et al.), in float64."""

    def __init__(self, shape: tuple[int, ...] = ()) -> None:
        self.mean = np.zeros(shape)
        self.var = np.ones(shape)
        self.count = 1e-4

    def update(self, x: np.ndarray) -> None:
        """Fold in a batch ``x`` of shape ``(batch, *shape)``."""
        if len(x) == 0:
            return
        mean, var, n = x.mean(0), x.var(0), len(x)
        delta = mean - self.mean
        total = self.count + n
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + var * n + delta**2 * self.count * n / total) / total
        self.count = total

    def state(self) -> dict[str, Any]:
        """JSON-serialisable state."""
        return {"mean": self.mean.tolist(), "var": self.var.tolist(), "count": self.count}

    def load(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state`."""
        self.mean = np.asarray(state["mean"], dtype=np.float64)
        self.var = np.asarray(state["var"], dtype=np.float64)
        self.count = float(state["count"])


def schedule(value: float, kind: str, progress: float) -> float:
    """``value`` under a schedule: ``"constant"``, or ``"linear"`` from value to 0 over a run."""
    if kind == "linear":
        return value * max(0.0, 1.0 - progress)
    return value


def standardize(x: torch.Tensor) -> torch.Tensor:
    """``(x - mean) / (std + 1e-8)`` (unchanged for a single element)."""
    if len(x) < 2:
        return x
    return (x - x.mean()) / (x.std() + 1e-8)


def gae(
    rewards: np.ndarray,
    values: np.ndarray,
    next_values: np.ndarray,
    terminated: np.ndarray,
    dones: np.ndarray,
    gamma: float,
    lam: float,
) -> np.ndarray:
    """Generalised advantage estimates (Schulman et al. 2016), arrays of shape ``(T, n_envs)``.

    ``delta_t = r_t + gamma (1 - terminated_t) V(s'_t) - V(s_t)`` and
    ``A_t = delta_t + gamma lam (1 - done_t) A_{t+1}``, where ``s'_t`` is the observation that
    followed step ``t`` (the final one when the episode ended) and ``done = terminated | truncated``:
    a truncated episode is bootstrapped from ``V(s'_t)`` but its advantage does not flow back
    across the reset.
    """
    deltas = rewards + gamma * (1.0 - terminated) * next_values - values
    carry = gamma * lam * (1.0 - dones)
    adv: np.ndarray = np.zeros_like(deltas)
    last = np.zeros(deltas.shape[1:], dtype=deltas.dtype)
    for t in range(len(deltas) - 1, -1, -1):
        last = deltas[t] + carry[t] * last
        adv[t] = last
    return adv


@dataclass
class Rollout:
    """One on-policy batch of ``T`` steps of ``N`` env copies (torch tensors unless noted)."""

    obs: torch.Tensor
    """Observations, shape ``(T + 1, N, *obs_shape)``; row ``T`` follows the last step."""
    actions: torch.Tensor
    """Actions in the policy head's form, shape ``(T, N, ...)`` (unclipped for Box)."""
    env_actions: np.ndarray
    """Actions as sent to the env, shape ``(T, N, *act_shape)``."""
    rewards: np.ndarray
    """Rewards the learner optimises (``reward_fn``'s when given), shape ``(T, N)``."""
    terminated: np.ndarray
    """Shape ``(T, N)``, bool."""
    truncated: np.ndarray
    """Shape ``(T, N)``, bool."""
    valid: np.ndarray
    """Steps that are real transitions (False for ``NEXT_STEP`` reset steps), shape ``(T, N)``."""
    final_obs: dict[tuple[int, int], np.ndarray]
    """The true next observation of steps that ended an episode where the row after them
    holds the next episode's first (``SAME_STEP``'s resets, staggered starts' cuts)."""
    log_probs: torch.Tensor | None = None
    """Log-probabilities of ``actions`` when collected, shape ``(T, N)``."""
    values: torch.Tensor | None = None
    """``V(s_t)``, shape ``(T, N)``."""
    advantages: torch.Tensor | None = None
    """GAE advantages, shape ``(T, N)``."""
    returns: torch.Tensor | None = None
    """Value targets ``A_t + V(s_t)``, shape ``(T, N)``."""

    def next_obs(self) -> np.ndarray:
        """The observation that followed each step, shape ``(T, N, *obs_shape)``."""
        nxt: np.ndarray = self.obs[1:].numpy()
        if self.final_obs:
            nxt = nxt.copy()
        for (t, i), o in self.final_obs.items():
            nxt[t, i] = o
        return nxt

    def flat(self, name: str) -> torch.Tensor:
        """Field ``name`` over valid steps only, flattened to ``(n_valid, ...)``."""
        mask = torch.from_numpy(self.valid)
        value = getattr(self, name)
        if name == "obs":
            value = value[:-1]
        if isinstance(value, np.ndarray):
            value = torch.from_numpy(value)
        out: torch.Tensor = value[mask]
        return out

    @property
    def n_valid(self) -> int:
        """Number of valid steps."""
        return int(self.valid.sum())


class EpisodeStats:
    """Returns and lengths of the episodes finished during rollouts (environment reward)."""

    def __init__(self, n_envs: int) -> None:
        self.running_return = np.zeros(n_envs)
        self.running_length = np.zeros(n_envs, dtype=np.int64)
        self.returns: list[float] = []
        self.lengths: list[int] = []

    def step(
        self, rewards: np.ndarray, dones: np.ndarray, valid: np.ndarray, cut: np.ndarray
    ) -> None:
        """Add one vector step; episodes ``cut`` short (staggered starts) are not counted."""
        self.running_return += rewards
        self.running_length += valid
        if dones.any():
            idx = np.flatnonzero(dones & ~cut)
            self.returns.extend(self.running_return[idx].tolist())
            self.lengths.extend(self.running_length[idx].tolist())
            self.running_return[dones] = 0.0
            self.running_length[dones] = 0

    def pop(self) -> dict[str, float]:
        """Mean return/length of the episodes finished since the last call (empty if none)."""
        if not self.returns:
            return {}
        out = {
            "episode_return": float(np.mean(self.returns)),
            "episode_length": float(np.mean(self.lengths)),
            "episodes": float(len(self.returns)),
        }
        self.returns, self.lengths = [], []
        return out


def policy_sampler(policy: TorchPolicy) -> Callable[[np.ndarray], tuple[torch.Tensor, np.ndarray]]:
    """``act`` for :meth:`RolloutCollector.collect`: sample from ``policy`` with its generator."""
    head, generator = policy.head, policy.generator

    def act(obs: np.ndarray) -> tuple[torch.Tensor, np.ndarray]:
        a = head.sample(policy.dist_params(obs), generator)
        return a, policy.to_actions(a)

    return act


class RolloutCollector:
    """Steps a vector env and records :class:`Rollout` batches (for every learner)."""

    def __init__(self, env: VectorEnv, seed: int, *, stagger: bool = False) -> None:
        self.env = env
        self.n_envs = env.num_envs
        cuts = stagger_cuts(env) if stagger else None
        self.cuts = np.zeros(self.n_envs, dtype=np.int64) if cuts is None else cuts
        """Steps after which each copy's first episode is truncated (0: it is not)."""
        self.lengths = np.zeros(self.n_envs, dtype=np.int64)
        """Steps of each copy's current episode."""
        self._no_cut = np.zeros(self.n_envs, dtype=bool)
        self.same_step = autoreset_mode(env) == AutoresetMode.SAME_STEP
        obs, _ = env.reset(seed=seed)
        self.obs = obs
        self.prev_done = np.zeros(self.n_envs, dtype=bool)
        self.stats = EpisodeStats(self.n_envs)
        self.obs_rms: RunningMeanStd | None = None
        self.acting_valid = np.ones(self.n_envs, dtype=bool)
        """During :meth:`collect`: which copies' current step is a real one (False for a
        ``NEXT_STEP`` reset step, whose action the env ignores), for ``act`` to read."""

    def collect(self, act: Callable[[np.ndarray], tuple[Any, np.ndarray]], n_steps: int) -> Rollout:
        """``n_steps`` vector steps; ``act(obs)`` gives ``(action for the learner, env action)``.

        The learner's form (a head's tensor, or the env action itself) lands in
        :attr:`Rollout.actions`, the env's in :attr:`Rollout.env_actions`.
        """
        n, env = self.n_envs, self.env
        obs_buf = np.empty((n_steps + 1, *self.obs.shape), dtype=self.obs.dtype)
        rewards = np.empty((n_steps, n), dtype=np.float32)
        terminated = np.empty((n_steps, n), dtype=bool)
        truncated = np.empty((n_steps, n), dtype=bool)
        valid = np.empty((n_steps, n), dtype=bool)
        actions: list[Any] = []
        env_actions: list[np.ndarray] = []
        final_obs: dict[tuple[int, int], np.ndarray] = {}
        obs, prev_done = self.obs, self.prev_done
        with torch.no_grad():
            for t in range(n_steps):
                obs_buf[t] = obs
                step_valid = np.ones(n, dtype=bool) if self.same_step else ~prev_done
                self.acting_valid = step_valid
                a, env_a = act(obs)
                obs, r, term, trunc, info = env.step(env_a)
                if self.same_step and (term | trunc).any():
                    for i in np.flatnonzero(term | trunc):
                        final_obs[(t, int(i))] = np.asarray(info["final_obs"][i])
                obs, cut = self._stagger(obs, term | trunc, step_valid, final_obs, t)
                trunc = trunc | cut
                done = term | trunc
                rewards[t], terminated[t], truncated[t], valid[t] = r, term, trunc, step_valid
                self.stats.step(r, done, step_valid, cut)
                actions.append(a)
                env_actions.append(env_a)
                prev_done = done & ~cut  # a cut copy is reset already: its next step is real
        obs_buf[n_steps] = obs
        self.obs, self.prev_done = obs, prev_done
        stacked = (
            torch.stack(actions)
            if isinstance(actions[0], torch.Tensor)
            else torch.from_numpy(np.stack(actions))
        )
        return Rollout(
            obs=torch.from_numpy(obs_buf),
            actions=stacked,
            env_actions=np.stack(env_actions),
            rewards=rewards,
            terminated=terminated,
            truncated=truncated,
            valid=valid,
            final_obs=final_obs,
        )

    def _stagger(
        self,
        obs: np.ndarray,
        done: np.ndarray,
        valid: np.ndarray,
        final_obs: dict[tuple[int, int], np.ndarray],
        t: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Truncate and reset the copies whose first episode reached its cut; ``(obs, cut)``."""
        if not self.cuts.any():  # nothing (left) to stagger
            return obs, self._no_cut
        self.lengths += valid
        cut = (self.cuts > 0) & (self.lengths >= self.cuts) & ~done
        ended = done | cut
        self.cuts[ended] = 0
        self.lengths[ended] = 0
        if cut.any():
            for i in np.flatnonzero(cut):
                final_obs[(t, int(i))] = np.array(obs[i])
            fresh, _ = self.env.reset(options={"reset_mask": cut})
            obs = np.array(obs)
            obs[cut] = fresh[cut]
        return obs, cut


def call_reward_fn(
    reward_fn: RewardFn,
    obs: np.ndarray,
    actions: np.ndarray,
    next_obs: np.ndarray,
    terminated: np.ndarray,
) -> np.ndarray:
    """``reward_fn`` on a batch of transitions as float32 NumPy; a clear error on a bad shape."""
    out = reward_fn(obs, actions, next_obs, terminated)
    values = out.detach().cpu().numpy() if isinstance(out, torch.Tensor) else np.asarray(out)
    if values.shape != (len(obs),):
        raise UserError(
            f"reward_fn returned shape {values.shape}; expected ({len(obs)},), one reward per transition"
        )
    return values.astype(np.float32)


def apply_reward_fn(rollout: Rollout, reward_fn: RewardFn) -> None:
    """Replace the rollout's rewards by ``reward_fn`` on its valid transitions (one batched call)."""
    mask = rollout.valid
    obs = rollout.obs[:-1].numpy()[mask]
    values = call_reward_fn(
        reward_fn,
        obs,
        rollout.env_actions[mask],
        rollout.next_obs()[mask],
        rollout.terminated[mask],
    )
    rewards = np.zeros_like(rollout.rewards)
    rewards[mask] = values
    rollout.rewards = rewards


class RewardScaler:
    """Divides rewards by the running std of the discounted return (as SB3's ``VecNormalize``)."""

    def __init__(self, n_envs: int, gamma: float, clip: float = 10.0) -> None:
        self.rms = RunningMeanStd()
        self.ret = np.zeros(n_envs)
        self.gamma = gamma
        self.clip = clip

    def __call__(self, rollout: Rollout) -> None:
        """Scale ``rollout.rewards`` in place; the statistics take in the rollout's returns first."""
        dones = rollout.terminated | rollout.truncated
        rets = np.empty_like(rollout.rewards, dtype=np.float64)
        for t in range(len(rollout.rewards)):
            self.ret = self.ret * self.gamma + rollout.rewards[t]
            rets[t] = self.ret
            self.ret[dones[t]] = 0.0
        self.rms.update(rets[rollout.valid])
        scaled = rollout.rewards / np.sqrt(self.rms.var + 1e-8)
        rollout.rewards = np.clip(scaled, -self.clip, self.clip).astype(np.float32)


class FlatParams:
    """Parameters of several modules made views into one flat tensor, :attr:`param`.

    An optimizer over the single flat parameter steps (and gradients clip) in a handful of tensor
    operations instead of a handful per parameter tensor; for the small networks of classic
    control that halves the cost of a gradient step (``apprentice bench run rl-vs-sb3`` measures
    the learners against stable-baselines3's). The modules keep working as before: their parameters still receive gradients, and
    ``load_state_dict`` (the default, copying) writes through the views. What replaces a
    parameter instead (``copy.deepcopy``, ``load_state_dict(assign=True)``, ``.to()``) cuts it off
    from the optimizer; :meth:`zero_grad` then raises rather than let training stall silently.
    """

    def __init__(self, params: list[torch.nn.Parameter]) -> None:
        self.params = params
        with torch.no_grad():
            flat = torch.cat([p.detach().reshape(-1) for p in params])
        self.param = torch.nn.Parameter(flat)
        offset = 0
        for p in params:
            n = p.numel()
            p.data = self.param.data[offset : offset + n].view_as(p)
            offset += n

    def zero_grad(self) -> None:
        """Drop the gradients of the module parameters (and check they are still views)."""
        storage = self.param.untyped_storage().data_ptr()
        for p in self.params:
            if p.untyped_storage().data_ptr() != storage:
                raise UserError(
                    "the learner's parameters no longer share its flat parameter tensor (after "
                    "copy.deepcopy, load_state_dict(assign=True), .to() or a parameter "
                    "replaced); make a new learner, or load a checkpoint with load_learner"
                )
            p.grad = None

    def gather_grad(self) -> torch.Tensor:
        """The module parameters' gradients as one flat tensor (set as :attr:`param`'s grad)."""
        grad = torch.cat(
            [
                p.grad.reshape(-1) if p.grad is not None else torch.zeros(p.numel())
                for p in self.params
            ]
        )
        self.param.grad = grad
        return grad
