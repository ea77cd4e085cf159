"""The Learner contract: ``learn(env, total_steps, *, reward_fn=None, callback=None) -> Policy``.

A learner owns a policy and whatever trains it (critics, optimizers, replay). ``learn`` is a loop
over two steps that are also public, so that an adversarial or IRL trainer can interleave its own
updates with them::

    learner.setup(env)                       # build networks for env's spaces, reset env
    batch = learner.collect(reward_fn=disc)  # act in env; rewards from reward_fn if given
    metrics = learner.update(batch)          # one policy update

Checkpoints (:meth:`Learner.save` / :func:`load_learner`) hold the policy (a normal policy folder,
loadable alone), every network, optimizer state, normalisation statistic, random generator and
counter, so a loaded learner continues exactly as the saved one would. Environments are not
saved: every ``setup`` (so every ``learn`` call) resets them with a seed drawn from the
learner's generator, for an uninterrupted learner and a loaded one alike.
"""

from __future__ import annotations

import json
import os
import shutil
import time
import uuid
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import VectorEnv

from apprentice._fs import replace_folder
from apprentice.config import check_fields, config_from_json
from apprentice.errors import DataError, UserError
from apprentice.nn.networks import check_network_fields
from apprentice.nn.policy import Policy, load_policy
from apprentice.progress import Progress
from apprentice.rl.common import RewardFn, as_vector_env, check_spaces
from apprentice.runlog import RunLog

Callback = Callable[["Learner", dict[str, float]], bool | None]
"""Called after each update with the learner and its metrics; returning False stops ``learn``."""

FORMAT_VERSION = 1
STATE_FILE = "learner.json"
TENSORS_FILE = "learner.safetensors"
POLICY_DIR = "policy"


@dataclass(frozen=True, kw_only=True)
class LearnerConfig:
    """The settings every RL learner has; each learner's config adds its own (and its defaults)."""

    algo: ClassVar[str]
    """The algorithm's name (each learner's config sets its own)."""
    kind: ClassVar[Literal["learner"]] = "learner"
    """An RL learner (:data:`apprentice.registry.Kind`)."""

    n_envs: int = 1
    """Environment copies stepped together (when the learner makes the env from an id)."""
    gamma: float = 0.99
    """Discount factor."""
    learning_rate: float = 3e-4
    """Optimizer step size."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden layer widths of the learner's MLPs (vector observations)."""
    activation: str = "tanh"
    """MLP activation."""
    threads: int = 0
    """Torch threads while training; 0: the learner's choice (one for small MLPs)."""

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("n_envs", "learning_rate"),
            unit=("gamma",),
            nonnegative=("threads",),
        )
        check_network_fields(self)


class Learner(ABC):
    """Base of every RL learner; subclasses implement ``_build``, ``collect`` and ``update``."""

    config_class: ClassVar[type[LearnerConfig]]
    """The algorithm's config class; its ``algo`` names the algorithm."""
    config: LearnerConfig

    def __init__(
        self,
        config: LearnerConfig | None = None,
        *,
        seed: int = 0,
        observation_space: gym.Space[Any] | None = None,
        action_space: gym.Space[Any] | None = None,
    ) -> None:
        self.config = self.config_class() if config is None else config
        if not isinstance(self.config, self.config_class):
            raise UserError(
                f"{type(self).__name__} takes a {self.config_class.__name__}, got {type(config).__name__}"
            )
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.env_steps = 0
        """Environment steps (summed over copies) taken so far."""
        self.n_updates = 0
        self.span: tuple[int, int] | None = None
        """``(start, end)`` env steps of the current ``learn`` call, for schedules; None outside
        ``learn`` (``collect``/``update`` called directly run at the schedules' initial values)."""
        self.env: VectorEnv | None = None
        self._owns_env = False
        self._policy: Policy | None = None
        self.episode_stats: dict[str, float] = {}
        """Mean env return/length of the episodes that ended in the last ``collect`` (or empty)."""
        if (observation_space is None) != (action_space is None):
            raise UserError("give both observation_space and action_space, or neither")
        if observation_space is not None and action_space is not None:
            self._build(observation_space, action_space)

    @property
    def algo(self) -> str:
        """Name of the algorithm (``"ppo"``, ...), as the CLI and checkpoints spell it."""
        return str(self.config_class.algo)

    # -- what each algorithm provides -------------------------------------------------------
    @abstractmethod
    def _build(self, observation_space: gym.Space[Any], action_space: gym.Space[Any]) -> None:
        """Create the policy, critics and optimizers for these spaces; set ``self._policy``."""

    @abstractmethod
    def _start(self, env: VectorEnv) -> None:
        """Begin stepping ``env`` (reset it with a seed from ``self.rng``)."""

    @abstractmethod
    def collect(self, reward_fn: RewardFn | None = None) -> Any:
        """Act in the env; return the batch :meth:`update` consumes."""

    @abstractmethod
    def update(self, batch: Any) -> dict[str, float]:
        """Update on ``batch``; return scalar metrics (losses, statistics)."""

    @abstractmethod
    def state_tensors(self) -> dict[str, torch.Tensor]:
        """Every tensor of the learner's state besides the policy's own weights."""

    @abstractmethod
    def load_state_tensors(self, tensors: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`state_tensors`."""

    def state_json(self) -> dict[str, Any]:
        """JSON-serialisable state besides tensors (subclasses extend)."""
        return {}

    def load_state_json(self, state: dict[str, Any]) -> None:  # noqa: B027 - optional hook
        """Restore :meth:`state_json`."""

    # -- the loop -----------------------------------------------------------------------------
    @property
    def policy(self) -> Policy:
        """The policy being trained (acts alone; save it with ``policy.save``)."""
        if self._policy is None:
            raise UserError(
                f"{type(self).__name__} has no policy yet; call learn() or setup(env) first"
            )
        return self._policy

    @property
    def progress(self) -> float:
        """Fraction of the current ``learn`` call done, in ``[0, 1]`` (0 outside ``learn``)."""
        if self.span is None:
            return 0.0
        start, end = self.span
        return min(1.0, max(0.0, (self.env_steps - start) / max(1, end - start)))

    def setup(self, env: str | gym.Env[Any, Any] | VectorEnv) -> VectorEnv:
        """Attach ``env``, build networks if needed, and reset it with a seed from ``self.rng``.

        An env id makes ``config.n_envs`` copies (closed when another env replaces them). Given
        the vector env the learner already steps, nothing is reset: its episodes continue.
        """
        if env is self.env and self.env is not None:
            return self.env
        vec = as_vector_env(env, self.config.n_envs)
        if self._policy is None:
            self._build(vec.single_observation_space, vec.single_action_space)
        check_spaces(vec, self.policy.observation_space, self.policy.action_space)
        if self.env is not None and self._owns_env and self.env is not vec:
            self.env.close()
        self.env, self._owns_env = vec, not isinstance(env, VectorEnv)
        self._start(vec)
        return vec

    def learn(
        self,
        env: str | gym.Env[Any, Any] | VectorEnv,
        total_steps: int,
        *,
        reward_fn: RewardFn | None = None,
        callback: Callback | None = None,
        log_dir: str | os.PathLike[str] | None = None,
        progress: bool = True,
    ) -> Policy:
        """Train for ``total_steps`` more env steps; return the policy.

        Args:
            env: env id, Gymnasium env or vector env.
            total_steps: environment steps to take (summed over the env copies).
            reward_fn: replaces the env's reward (see :data:`~apprentice.rl.common.RewardFn`);
                episode returns in logs and metrics stay the env's.
            callback: called after each update; returning False stops early.
            log_dir: write TensorBoard scalars (losses, returns, steps/s) there.
            progress: show a progress bar on a terminal.
        """
        if total_steps < 1:
            raise UserError(f"total_steps must be at least 1, got {total_steps}")
        self.setup(env)
        self.span = (self.env_steps, self.env_steps + int(total_steps))
        try:
            return self._run(reward_fn, callback, log_dir, progress)
        finally:
            self.span = None

    def _run(
        self,
        reward_fn: RewardFn | None,
        callback: Callback | None,
        log_dir: str | os.PathLike[str] | None,
        progress: bool,
    ) -> Policy:
        assert self.span is not None
        end = self.span[1]
        log = RunLog(log_dir)
        if log_dir is not None:
            log.text("config", json.dumps({"algo": self.algo, **asdict(self.config)}, indent=2))
        t0, steps0 = time.perf_counter(), self.env_steps
        with (
            torch_threads(self.threads()),
            log,
            Progress(
                end - self.env_steps, f"{self.algo} training", unit="steps", disable=not progress
            ) as bar,
        ):
            while self.env_steps < end:
                before = self.env_steps
                metrics = self.update(self.collect(reward_fn))
                metrics.update(self.episode_stats)
                self.n_updates += 1
                elapsed = time.perf_counter() - t0
                metrics["steps_per_second"] = (self.env_steps - steps0) / max(elapsed, 1e-9)
                log.scalars(metrics, self.env_steps, prefix="train/")
                bar.advance(self.env_steps - before)
                if callback is not None and callback(self, metrics) is False:
                    break
        return self.policy

    def threads(self) -> int:
        """Torch threads for training: ``config.threads``, or (when 0) an automatic choice.

        Automatic: see :func:`auto_threads`.
        """
        n = self.config.threads
        if n > 0:
            return n
        arch = getattr(self._policy, "architecture", {"network": "mlp"})
        return auto_threads(arch.get("network", "mlp"))

    # -- checkpoints --------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write a checkpoint folder (see the module docstring); atomic, refuses to overwrite."""
        folder = Path(path)
        if folder.exists() and not overwrite:
            raise UserError(f"{folder}: already exists; choose another path or pass overwrite=True")
        if folder.exists() and not (folder / STATE_FILE).is_file():
            raise UserError(
                f"{folder}: exists and is not a learner checkpoint, so it is not replaced"
            )
        from safetensors.torch import save_file

        folder.parent.mkdir(parents=True, exist_ok=True)
        tmp = folder.parent / f".{folder.name}.partial-{uuid.uuid4().hex[:8]}"
        tmp.mkdir()
        try:
            # state_json first: it may bring the policy up to date (e.g. fold pending observation
            # statistics into it), and the saved policy must be the one the state belongs to
            extra = self.state_json()
            self.policy.save(tmp / POLICY_DIR)
            state = {
                "algo": self.algo,
                "class": _class_name(type(self)),
                "format_version": FORMAT_VERSION,
                "config": asdict(self.config),
                "seed": self.seed,
                "env_steps": self.env_steps,
                "n_updates": self.n_updates,
                "span": None if self.span is None else list(self.span),
                "rng": self.rng.bit_generator.state,
                **extra,
            }
            (tmp / STATE_FILE).write_text(json.dumps(state, indent=2) + "\n")
            tensors = {k: v.detach().contiguous().clone() for k, v in self.state_tensors().items()}
            save_file(tensors, tmp / TENSORS_FILE)
            replace_folder(tmp, folder)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp)
        return folder

    def resume(
        self,
        env: str | gym.Env[Any, Any] | VectorEnv,
        *,
        reward_fn: RewardFn | None = None,
        callback: Callback | None = None,
        log_dir: str | os.PathLike[str] | None = None,
        progress: bool = True,
    ) -> Policy:
        """Finish the ``learn`` call a checkpoint was saved in (same schedule, same end).

        The learner's state continues exactly; the envs restart from a seeded reset.
        """
        if self.span is None or self.env_steps >= self.span[1]:
            raise UserError(
                f"nothing to resume: the checkpoint was saved outside a learn() call or after it "
                f"finished ({self.env_steps} env steps)"
            )
        self.setup(env)
        try:
            return self._run(reward_fn, callback, log_dir, progress)
        finally:
            self.span = None


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the block with ``n`` torch intra-op threads, restoring the previous count after."""
    old = torch.get_num_threads()
    if n > 0 and n != old:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if torch.get_num_threads() != old:
            torch.set_num_threads(old)


THREADS_VARIABLE = "APPRENTICE_THREADS"
"""Environment variable capping the threads :func:`auto_threads` gives (several runs at once)."""


def auto_threads(network: str) -> int:
    """Torch threads to train ``network`` with: one for an MLP, every core for a CNN.

    Small networks run faster on one thread than on several (measured on 2 cores); the count
    does not follow ``torch.get_num_threads()``, which the CLI sets to one for acting. "Every
    core" is the cores this process may run on, at most ``APPRENTICE_THREADS`` when that is
    set: several runs sharing a machine each take a share instead of all of it (a CNN trained
    on 2 threads beside another busy process took 1.8x the time it took on 1).
    """
    if network == "mlp":
        return 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    limit = thread_cap()
    return max(1, min(cores or 1, limit or cores or 1))


def thread_cap() -> int | None:
    """``APPRENTICE_THREADS`` as a number of threads, or None where it is not set."""
    cap = os.environ.get(THREADS_VARIABLE, "")
    if not cap.strip():
        return None
    try:
        limit = int(cap)
    except ValueError:
        raise UserError(f"{THREADS_VARIABLE}={cap!r}: give a whole number of threads") from None
    if limit < 1:
        raise UserError(f"{THREADS_VARIABLE}={cap!r}: give at least 1 thread")
    return limit


def _class_name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def _learner_class(algo: str, written_by: str | None = None) -> type[Learner]:
    """The :class:`Learner` subclass whose own config is ``algo``'s (a checkpoint's writer).

    Looked up among the subclasses rather than in :mod:`apprentice.registry`, which names this
    class in its annotations: the two would import each other. Where several classes claim
    ``algo`` (a user's subclass of SAC that keeps SACConfig), the one that wrote the checkpoint
    (``written_by``, a class already imported; nothing is imported by name) is chosen.
    """
    found, todo = [], list(Learner.__subclasses__())
    while todo:
        cls = todo.pop()
        todo.extend(cls.__subclasses__())
        own = cls.__dict__.get("config_class")
        if own is not None and own.__dict__.get("algo") == algo:
            found.append(cls)
    if not found:
        raise UserError(f"unknown RL algorithm {algo!r}: this checkpoint needs a newer apprentice")
    writer = [cls for cls in found if _class_name(cls) == written_by]
    if writer:
        return writer[0]
    ours = [cls for cls in found if cls.__module__.startswith("apprentice.")]
    if len(found) > 1 and len(ours) != 1:
        names = ", ".join(sorted(_class_name(cls) for cls in found))
        raise UserError(f"learner {algo!r}: {names} all claim it; import the one that saved it")
    return (ours or found)[0]


def load_learner(path: str | os.PathLike[str]) -> Learner:
    """Load a checkpoint written by :meth:`Learner.save`."""
    import apprentice.rl  # noqa: F401 - registers every learner

    folder = Path(path)
    file = folder / STATE_FILE
    if not file.is_file():
        raise UserError(f"{folder}: not a learner checkpoint (no {STATE_FILE})")
    try:
        state = json.loads(file.read_text())
        if int(state.get("format_version", 1)) > FORMAT_VERSION:
            raise DataError(f"{file}: written by a newer apprentice; upgrade")
        cls = _learner_class(str(state["algo"]), state.get("class"))
        config = config_from_json(cls.config_class, state["config"])
        seed, env_steps, n_updates = (
            int(state["seed"]),
            int(state["env_steps"]),
            int(state["n_updates"]),
        )
        span = None if state["span"] is None else (int(state["span"][0]), int(state["span"][1]))
        rng_state = state["rng"]
    except (
        json.JSONDecodeError,
        UnicodeDecodeError,
        KeyError,
        TypeError,
        ValueError,
        AttributeError,
    ) as exc:
        raise DataError(f"{file}: unreadable learner checkpoint ({exc!r})") from exc
    except UserError as exc:
        if isinstance(exc, DataError):
            raise
        raise DataError(f"{file}: {exc}") from exc
    policy = load_policy(folder / POLICY_DIR)
    learner = cls(
        config,
        seed=seed,
        observation_space=policy.observation_space,
        action_space=policy.action_space,
    )
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    try:
        tensors = load_file(folder / TENSORS_FILE)
    except (SafetensorError, OSError) as exc:
        raise DataError(f"{folder / TENSORS_FILE}: unreadable ({exc})") from exc
    learner.policy.module.load_state_dict(policy.module.state_dict())  # type: ignore[attr-defined]
    try:
        learner.load_state_tensors(tensors)
        learner.load_state_json(state)
    except (KeyError, RuntimeError, ValueError) as exc:
        raise DataError(f"{folder}: checkpoint files do not match each other ({exc})") from exc
    learner.env_steps, learner.n_updates, learner.span = env_steps, n_updates, span
    try:
        learner.rng.bit_generator.state = rng_state
    except (TypeError, ValueError, KeyError) as exc:
        raise DataError(f"{file}: unreadable generator state ({exc!r})") from exc
    return learner
