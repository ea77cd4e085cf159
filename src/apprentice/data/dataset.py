"""Demonstration datasets: in memory (:class:`Dataset`) and on disk in Minari's HDF5 format.

A dataset on disk is a Minari dataset folder (``<folder>/data/metadata.json`` and
``<folder>/data/main_data.hdf5``), so Minari's own tools read what apprentice writes and vice versa.
It is addressed either by a folder path or by a Minari dataset id (``namespace/name-v0``), which
lives under ``MINARI_DATASETS_PATH`` (default ``~/.minari/datasets``).

Images are stored losslessly (Minari's JPEG encoding is turned off). Per-step ``info`` dicts are
stored as one column per key; a key missing at some steps gets a ``_key`` mask column, the
convention Gymnasium's vector envs use for batched infos.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import uuid
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from apprentice._fs import read_json, replace_folder
from apprentice.data.types import Trajectory, Transitions, flatten
from apprentice.data.values import unusable
from apprentice.envs import make
from apprentice.errors import DataError, Note, UserError
from apprentice.spaces import space_from_json

FORMAT_VERSION = 1
_ID_RE = re.compile(r"^(?:[\w.-]+/)*[\w.-]+-v\d+$")


@dataclass(frozen=True)
class DatasetMetadata:
    """What a dataset says about itself."""

    observation_space: gym.Space[Any]
    """Observation space of the environment the demonstrations come from."""

    action_space: gym.Space[Any]
    """Action space of that environment."""

    env_id: str | None = None
    """Gymnasium id of the environment, when it is a registered one."""

    expert: str | None = None
    """Who or what demonstrated: ``scripted:cartpole``, a policy folder, ``human:alice``..."""

    algorithm: str | None = None
    """How the demonstrations were produced (Minari's ``algorithm_name``)."""

    description: str | None = None
    """Free text for people."""

    author: str | None = None
    """Who made the dataset."""

    dataset_id: str | None = None
    """Minari dataset id, when the dataset was saved or loaded by id."""

    extra: Mapping[str, Any] = field(default_factory=dict)
    """Other JSON-serialisable metadata, kept as is."""


class Dataset:
    """An immutable collection of trajectories and their metadata.

    Every operation returns a new dataset (or a batch of transitions); nothing changes in place.
    """

    def __init__(self, trajectories: Sequence[Trajectory], metadata: DatasetMetadata) -> None:
        self._trajectories = tuple(trajectories)
        self._metadata = metadata
        for index, traj in enumerate(self._trajectories):
            _check_against_spaces(traj, metadata, index)

    @classmethod
    def from_trajectories(
        cls,
        trajectories: Sequence[Trajectory],
        *,
        env: gym.Env[Any, Any] | gym.vector.VectorEnv | str | None = None,
        observation_space: gym.Space[Any] | None = None,
        action_space: gym.Space[Any] | None = None,
        **metadata: Any,
    ) -> Dataset:
        """Build a dataset, taking spaces and env id from ``env`` unless they are given.

        Keyword arguments beyond these are fields of :class:`DatasetMetadata`
        (``expert``, ``algorithm``, ``description``, ``author``, ``extra``).
        """
        env_id = metadata.pop("env_id", None)
        if isinstance(env, str):
            env_id = env_id or env
            made = make(env)
            observation_space = observation_space or made.observation_space
            action_space = action_space or made.action_space
            made.close()
        elif isinstance(env, gym.vector.VectorEnv):
            observation_space = observation_space or env.single_observation_space
            action_space = action_space or env.single_action_space
            env_id = env_id or _spec_id(env)
        elif env is not None:
            observation_space = observation_space or env.observation_space
            action_space = action_space or env.action_space
            env_id = env_id or _spec_id(env)
        if observation_space is None or action_space is None:
            raise UserError(
                "Dataset.from_trajectories: give env, or both observation_space and action_space"
            )
        meta = DatasetMetadata(
            observation_space=observation_space,
            action_space=action_space,
            env_id=env_id,
            **metadata,
        )
        return cls(trajectories, meta)

    @property
    def metadata(self) -> DatasetMetadata:
        """The dataset's metadata."""
        return self._metadata

    @property
    def trajectories(self) -> tuple[Trajectory, ...]:
        """All trajectories, in order."""
        return self._trajectories

    def __len__(self) -> int:
        """Number of trajectories."""
        return len(self._trajectories)

    def __iter__(self) -> Iterator[Trajectory]:
        return iter(self._trajectories)

    def __getitem__(self, index: int) -> Trajectory:
        return self._trajectories[index]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Dataset):
            return NotImplemented
        return self._trajectories == other._trajectories and _same_meta(
            self._metadata, other._metadata
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"Dataset({len(self)} trajectories, {self.n_steps} steps, "
            f"env={self._metadata.env_id!r}, expert={self._metadata.expert!r})"
        )

    @property
    def n_steps(self) -> int:
        """Total number of steps (actions) over all trajectories."""
        return sum(len(t) for t in self._trajectories)

    def returns(self) -> np.ndarray:
        """Undiscounted return of each trajectory (raises if some have no rewards)."""
        return np.array([t.ret for t in self._trajectories], dtype=np.float64)

    def fingerprint(self) -> dict[str, Any]:
        """Episodes, steps and a SHA-256 of the observations and actions: to recognise a dataset."""
        digest = hashlib.sha256()
        for traj in self.trajectories:
            digest.update(np.ascontiguousarray(traj.obs).tobytes())
            digest.update(np.ascontiguousarray(traj.actions).tobytes())
        return {"episodes": len(self), "steps": self.n_steps, "sha256": digest.hexdigest()}

    def return_stats(self) -> dict[str, float] | None:
        """Mean, std, min, max and median return, or ``None`` when rewards are missing or empty."""
        if not self._trajectories or any(t.rewards is None for t in self._trajectories):
            return None
        r = self.returns()
        return {
            "mean": float(r.mean()),
            "std": float(r.std()),
            "min": float(r.min()),
            "max": float(r.max()),
            "median": float(np.median(r)),
        }

    def _with(self, trajectories: Sequence[Trajectory]) -> Dataset:
        return Dataset(trajectories, self._metadata)

    def filter(self, predicate: Callable[[Trajectory], bool]) -> Dataset:
        """The trajectories for which ``predicate(traj)`` is true, e.g. only games that were won."""
        return self._with([t for t in self._trajectories if predicate(t)])

    def take(self, n: int) -> Dataset:
        """The first ``n`` trajectories."""
        if n < 0 or n > len(self):
            raise UserError(
                f"Dataset.take: asked for {n} trajectories, the dataset has {len(self)}"
            )
        return self._with(self._trajectories[:n])

    def split(
        self, val_fraction: float = 0.2, *, seed: int | None = None
    ) -> tuple[Dataset, Dataset]:
        """Split by whole episodes into (train, validation), shuffled with ``seed``.

        The validation part gets ``round(val_fraction * len)`` episodes, and at least one.
        """
        if not 0.0 < val_fraction < 1.0:
            raise UserError(f"Dataset.split: val_fraction must be in (0, 1), got {val_fraction}")
        if len(self) < 2:
            raise UserError(
                f"Dataset.split: needs at least 2 trajectories, the dataset has {len(self)}"
            )
        order = np.random.default_rng(seed).permutation(len(self))
        n_val = min(max(1, round(val_fraction * len(self))), len(self) - 1)
        val = sorted(order[:n_val].tolist())
        train = sorted(order[n_val:].tolist())
        return (
            self._with([self._trajectories[i] for i in train]),
            self._with([self._trajectories[i] for i in val]),
        )

    def transitions(self) -> Transitions:
        """All steps as one flat batch."""
        return flatten(self._trajectories)

    def subsample(self, every: int, *, seed: int | None = None) -> Transitions:
        """Every ``every``-th step of each trajectory, from a random offset in ``[0, every)``.

        This is how the GAIL paper thinned its expert data (every 20th state-action pair).
        """
        if every < 1:
            raise UserError(f"Dataset.subsample: every must be >= 1, got {every}")
        rng = np.random.default_rng(seed)
        keep = []
        for traj in self._trajectories:
            mask = np.zeros(len(traj), dtype=np.bool_)
            mask[int(rng.integers(every)) :: every] = True
            keep.append(mask)
        return self.transitions()[np.concatenate(keep)]


def concatenate(datasets: Sequence[Dataset]) -> Dataset:
    """One dataset holding the trajectories of all, in order; spaces must match.

    The metadata is the first dataset's; differing experts are joined with ``" + "``.
    """
    if not datasets:
        raise UserError("concatenate: no datasets given")
    first = datasets[0].metadata
    for i, d in enumerate(datasets[1:], start=1):
        for name in ("observation_space", "action_space"):
            if getattr(d.metadata, name) != getattr(first, name):
                raise UserError(
                    f"concatenate: dataset {i} has {name} {getattr(d.metadata, name)}, "
                    f"dataset 0 has {getattr(first, name)}"
                )
    experts = list(dict.fromkeys(d.metadata.expert for d in datasets if d.metadata.expert))
    meta = replace(first, expert=" + ".join(experts) if experts else None, dataset_id=None)
    return Dataset([t for d in datasets for t in d], meta)


# --- checks ----------------------------------------------------------------------------------


def _space_shape(space: gym.Space[Any], what: str) -> tuple[int, ...]:
    if isinstance(space, spaces.Box | spaces.Discrete | spaces.MultiDiscrete | spaces.MultiBinary):
        return tuple(space.shape or ())
    raise DataError(
        f"{what}: {type(space).__name__} spaces are not supported; use Box, Discrete, "
        "MultiDiscrete or MultiBinary (flatten Dict/Tuple spaces with gymnasium's FlattenObservation)"
    )


def _check_against_spaces(traj: Trajectory, meta: DatasetMetadata, index: int) -> None:
    if len(traj) == 0:
        raise DataError(f"trajectory {index}: empty (no actions); drop it before saving")
    obs_shape = _space_shape(meta.observation_space, "observation_space")
    act_shape = _space_shape(meta.action_space, "action_space")
    if traj.obs.shape[1:] != obs_shape:
        raise DataError(
            f"trajectory {index}: obs has shape {traj.obs.shape}, expected (len + 1, *{obs_shape}) "
            f"from observation_space {meta.observation_space}"
        )
    if traj.actions.shape[1:] != act_shape:
        raise DataError(
            f"trajectory {index}: actions have shape {traj.actions.shape}, expected "
            f"(len, *{act_shape}) from action_space {meta.action_space}"
        )
    for name, values, space in (
        ("obs", traj.obs, meta.observation_space),
        ("actions", traj.actions, meta.action_space),
    ):
        if not dtype_matches(values.dtype, space):
            raise DataError(
                f"trajectory {index}: {name} have dtype {values.dtype}, the space says "
                f"{space.dtype}; cast them (e.g. .astype(np.{space.dtype}))"
            )


def dtype_matches(dtype: np.dtype[Any], space: gym.Space[Any]) -> bool:
    """Whether data of ``dtype`` fits ``space``: the same dtype, or both integer kinds."""
    if space.dtype is None or dtype == space.dtype:
        return True
    return bool(np.issubdtype(dtype, np.integer) and np.issubdtype(space.dtype, np.integer))


def _same_meta(a: DatasetMetadata, b: DatasetMetadata) -> bool:
    keys = ("observation_space", "action_space", "env_id", "expert", "algorithm", "description")
    return all(getattr(a, k) == getattr(b, k) for k in keys)


def _spec_id(env: Any) -> str | None:
    spec = getattr(env, "spec", None)
    return getattr(spec, "id", None)


# --- infos as columns ------------------------------------------------------------------------


def _infos_to_columns(infos: Sequence[Mapping[str, Any]], where: str) -> dict[str, Any]:
    keys = list(dict.fromkeys(k for info in infos for k in info))
    columns: dict[str, Any] = {}
    n = len(infos)
    for key in keys:
        if key.startswith("_"):
            continue
        present = np.array([key in info for info in infos], dtype=np.bool_)
        values = [info[key] for info in infos if key in info]
        if all(isinstance(v, Mapping) for v in values):
            sub = [info.get(key, {}) for info in infos]
            columns[key] = _infos_to_columns(sub, f"{where}, info key {key!r}")
            if not present.all():
                columns["_" + key] = present
        else:
            try:
                stacked = np.asarray(values)
                if stacked.dtype == object:
                    raise ValueError("values of mixed types or shapes")
            except ValueError as exc:
                warnings.warn(
                    f"{where}: info key {key!r} not saved ({exc}); store arrays, numbers or strings",
                    Note,
                    stacklevel=4,
                )
                continue
            if stacked.dtype.kind == "U":
                stacked = stacked.astype(object)  # h5py stores str as variable-length utf-8
            full = np.zeros((n, *stacked.shape[1:]), dtype=stacked.dtype)
            if stacked.dtype == object:
                full[:] = ""
            full[present] = stacked
            columns[key] = full
            if not present.all():
                columns["_" + key] = present
    return columns


def _columns_to_infos(columns: Mapping[str, Any], n: int) -> list[dict[str, Any]]:
    infos: list[dict[str, Any]] = [{} for _ in range(n)]
    for key, value in columns.items():
        if key.startswith("_"):
            continue
        mask = columns.get("_" + key)
        if isinstance(value, Mapping):
            per_step = _columns_to_infos(value, n)
            for i in range(n):
                if mask is None or mask[i]:
                    infos[i][key] = per_step[i]
            continue
        array = np.asarray(value)
        if len(array) == n + 1:  # Minari's DataCollector also records the reset info: drop it
            array = array[1:]
        for i in range(n):
            if mask is None or mask[i]:
                item = array[i]
                if isinstance(item, bytes):
                    item = item.decode("utf-8")
                infos[i][key] = item
    return infos


# --- on disk ---------------------------------------------------------------------------------


def _datasets_root() -> Path:
    return Path(os.environ.get("MINARI_DATASETS_PATH", Path.home() / ".minari" / "datasets"))


def _looks_like_id(target: str) -> bool:
    return bool(_ID_RE.fullmatch(target)) and not target.startswith((".", "/", "~"))


def dataset_path(id_or_path: str | os.PathLike[str]) -> Path:
    """The folder of an existing dataset given by folder or by Minari id."""
    text = os.fspath(id_or_path)
    path = Path(text).expanduser()
    for candidate in (path, _datasets_root() / text if _looks_like_id(text) else None):
        if candidate is None:
            continue
        if (candidate / "data" / "metadata.json").is_file():
            return candidate
        if candidate.name == "data" and (candidate / "metadata.json").is_file():
            return candidate.parent
    if path.is_dir():
        raise UserError(
            f"{path}: a folder, but not a dataset (no data/metadata.json in it); "
            "make one with `apprentice demos collect`"
        )
    hint = (
        f" or a dataset id under MINARI_DATASETS_PATH={_datasets_root()}"
        if _looks_like_id(text)
        else ""
    )
    raise UserError(
        f"{text}: no such dataset (looked for a folder{hint}); "
        "make one with `apprentice demos collect ... --out PATH`"
    )


def save_target(target: str | os.PathLike[str]) -> tuple[Path, str]:
    """Where :func:`save_dataset` writes ``target`` (a folder, or a Minari id), and the id it records."""
    text = os.fspath(target)
    first = Path(text).parts[0] if Path(text).parts else ""
    if _looks_like_id(text) and not Path(text).exists() and not Path(first).is_dir():
        return _datasets_root() / text, text
    path = Path(text).expanduser()
    name = re.sub(r"[^\w.-]", "_", path.resolve().name) or "dataset"
    return path, name if re.search(r"-v\d+$", name) else f"{name}-v0"


def save_dataset(
    dataset: Dataset, target: str | os.PathLike[str], *, overwrite: bool = False
) -> Path:
    """Write ``dataset`` as a Minari dataset, to a folder or under a Minari id.

    The dataset is written to a temporary folder beside the target and moved into place only when
    complete, so a failure never leaves half a dataset, and never harms one already there.

    Args:
        dataset: what to save.
        target: a folder path, or a Minari id ``(namespace/)name-vN`` saved under
            ``MINARI_DATASETS_PATH``.
        overwrite: replace a dataset already at ``target``; without it that is an error.

    Returns:
        The dataset's folder.
    """
    from minari.dataset.minari_storage import MinariStorage

    folder, dataset_id = save_target(target)
    folder = folder.resolve()  # Minari's size bookkeeping mangles relative paths
    if folder.exists() and not overwrite:
        raise UserError(
            f"{folder}: already exists; choose another --out, or pass overwrite=True (--overwrite)"
        )
    if folder.exists() and not (folder / "data" / "metadata.json").is_file():
        raise UserError(
            f"{folder}: exists and is not a dataset, so it is not replaced; choose another --out"
        )
    if not dataset.trajectories:
        raise UserError("save_dataset: the dataset has no trajectories")
    meta = dataset.metadata
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = folder.parent / f".{folder.name}.partial-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        env_spec = None
        if meta.env_id is not None and meta.env_id in gym.registry:
            env_spec = gym.spec(meta.env_id)
        storage = MinariStorage.new(
            tmp / "data",
            observation_space=meta.observation_space,
            action_space=meta.action_space,
            env_spec=env_spec,
            data_format="hdf5",
            jpeg_encoding=False,
        )
        storage.update_episodes(_buffers(dataset))
        storage.update_metadata(_minari_metadata(dataset, dataset_id))
        replace_folder(tmp, folder)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return folder


def _buffers(dataset: Dataset) -> Iterator[Any]:
    from minari.data_collector import EpisodeBuffer

    for index, traj in enumerate(dataset):
        infos = None
        if traj.infos is not None:
            infos = _infos_to_columns(traj.infos, f"trajectory {index}")
        terminations = np.zeros(len(traj), dtype=np.bool_)
        truncations = np.zeros(len(traj), dtype=np.bool_)
        if len(traj):
            terminations[-1] = traj.terminated
            truncations[-1] = traj.truncated
        rewards = traj.rewards if traj.rewards is not None else np.zeros(len(traj))
        yield EpisodeBuffer(
            id=index,
            observations=np.asarray(traj.obs),
            actions=np.asarray(traj.actions),
            rewards=np.asarray(rewards),
            terminations=terminations,
            truncations=truncations,
            infos=infos,
        )


def _minari_metadata(dataset: Dataset, dataset_id: str) -> dict[str, Any]:
    import minari

    meta = dataset.metadata
    out: dict[str, Any] = {
        "dataset_id": dataset_id,
        "minari_version": minari.__version__,
        "apprentice": {
            "format_version": FORMAT_VERSION,
            "env_id": meta.env_id,
            "expert": meta.expert,
            "episodes_without_rewards": [i for i, t in enumerate(dataset) if t.rewards is None],
            "episodes_without_infos": [i for i, t in enumerate(dataset) if t.infos is None],
            "return_stats": dataset.return_stats(),
            "extra": dict(meta.extra),
        },
    }
    if meta.algorithm is not None:
        out["algorithm_name"] = meta.algorithm
    if meta.description is not None:
        out["description"] = meta.description
    if meta.author is not None:
        out["author"] = {meta.author}
    return out


def read_metadata(folder: Path) -> dict[str, Any]:
    """The raw ``metadata.json`` of a dataset folder, with a clear error when it is unreadable."""
    file = folder / "data" / "metadata.json"
    hint = "give a dataset folder apprentice or Minari wrote, or make this one again"
    try:
        raw = read_json(file, hint=hint)
    except OSError as exc:
        raise DataError(f"{file}: cannot read the dataset's metadata ({exc})") from exc
    if not isinstance(raw, dict):
        raise DataError(f"{file}: not a dataset's metadata (no JSON object); {hint}")
    return raw


def metadata_from_raw(raw: Mapping[str, Any], file: Path) -> DatasetMetadata:
    """Rebuild :class:`DatasetMetadata` from a Minari ``metadata.json``."""
    for key in ("observation_space", "action_space"):
        if key not in raw:
            raise DataError(f"{file}: no {key}; the file is not a Minari dataset's metadata")
    obs_space = space_from_json(raw["observation_space"], f"{file}, observation_space")
    act_space = space_from_json(raw["action_space"], f"{file}, action_space")
    ours = raw.get("apprentice") or {}
    env_id = ours.get("env_id")
    if env_id is None and raw.get("env_spec"):
        try:
            env_id = json.loads(raw["env_spec"]).get("id")
        except (json.JSONDecodeError, AttributeError):
            env_id = None
    author = raw.get("author")
    if isinstance(author, list | set | tuple):
        author = ", ".join(sorted(author))
    return DatasetMetadata(
        observation_space=obs_space,
        action_space=act_space,
        env_id=env_id,
        expert=ours.get("expert"),
        algorithm=raw.get("algorithm_name"),
        description=raw.get("description"),
        author=author,
        dataset_id=raw.get("dataset_id"),
        extra=ours.get("extra", {}),
    )


def load_dataset(id_or_path: str | os.PathLike[str]) -> Dataset:
    """Load a Minari dataset (written by apprentice or not) from a folder or by Minari id.

    Values no learner can train on are refused with a :class:`DataError` naming the episode and
    field: NaN or inf in observations, actions or rewards, and discrete actions outside the
    action space (``apprentice demos check`` lists every problem of a dataset).
    """
    from minari.dataset.minari_storage import MinariStorage

    folder = dataset_path(id_or_path)
    raw = read_metadata(folder)
    meta = metadata_from_raw(raw, folder / "data" / "metadata.json")
    ours = raw.get("apprentice")
    # Datasets apprentice wrote say which episodes lack rewards or infos; others have what they hold.
    no_rewards = set(ours.get("episodes_without_rewards", [])) if ours else set()
    no_infos = set(ours.get("episodes_without_infos", [])) if ours else set()
    try:
        storage = MinariStorage.read(folder / "data")
        episodes = list(storage.get_episodes(range(storage.total_episodes)))
    except (OSError, KeyError, ValueError) as exc:
        raise DataError(
            f"{folder}: cannot read the episodes ({exc}); run `apprentice demos check {folder}`"
        ) from exc
    trajectories = []
    for ep in episodes:
        where = f"{folder}, episode {ep['id']}"
        obs, actions = ep["observations"], ep["actions"]
        if not isinstance(obs, np.ndarray) or not isinstance(actions, np.ndarray):
            raise DataError(f"{where}: Dict/Tuple observations or actions are not supported")
        terms, truncs = np.asarray(ep["terminations"]), np.asarray(ep["truncations"])
        n = len(actions)
        infos = None
        if ep["id"] not in no_infos and (ours or ep.get("infos")):
            infos = tuple(_columns_to_infos(ep.get("infos") or {}, n))
        try:
            traj = Trajectory(
                obs=obs,
                actions=actions,
                rewards=None if ep["id"] in no_rewards else ep["rewards"],
                terminated=bool(terms[-1]) if n else False,
                truncated=bool(truncs[-1]) if n else False,
                infos=infos,
            )
        except DataError as exc:
            raise DataError(f"{where}: {exc}; run `apprentice demos check {folder}`") from exc
        for name, values, space in (
            ("observations", traj.obs, None),
            ("actions", traj.actions, meta.action_space),
            ("rewards", traj.rewards, None),
        ):
            why = None if values is None else unusable(values, space)
            if why is not None:
                raise DataError(
                    f"{where}: {name}: {why}; no learner can train on it (`apprentice demos "
                    f"check {folder}` lists every problem)"
                )
        trajectories.append(traj)
    try:
        return Dataset(trajectories, meta)
    except DataError as exc:
        raise DataError(f"{folder}: {exc}; run `apprentice demos check {folder}`") from exc
