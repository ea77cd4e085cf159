"""Demonstration data: the trajectory contract, datasets on disk, and rollout collection."""

from apprentice.data.check import Problem, check_dataset
from apprentice.data.dataset import (
    Dataset,
    DatasetMetadata,
    concatenate,
    dataset_path,
    load_dataset,
    save_dataset,
)
from apprentice.data.npz import export_npz, import_npz
from apprentice.data.rollout import SupportsAct, collect
from apprentice.data.types import Trajectory, Transitions, flatten

__all__ = [
    "Dataset",
    "DatasetMetadata",
    "Problem",
    "SupportsAct",
    "Trajectory",
    "Transitions",
    "check_dataset",
    "collect",
    "concatenate",
    "dataset_path",
    "export_npz",
    "flatten",
    "import_npz",
    "load_dataset",
    "save_dataset",
]
