"""The algorithm registry: one registration per algorithm, read by the CLI and the run layer."""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import pytest

from apprentice import registry
from apprentice.errors import UserError
from apprentice.nn.policy import RandomPolicy
from apprentice.registry import Kind, Task, Trained
from cli_helpers import collect, ok, read_json, run_cli


@dataclass(frozen=True, kw_only=True)
class ToyConfig:
    """A toy imitation algorithm: a random policy, learned from nothing."""

    algo: ClassVar[str] = "toy"
    kind: ClassVar[Kind] = "imitation"

    patience: int = 3
    """How many times the toy pretends to look at the demonstrations."""


def train_toy(config: ToyConfig, task: Task) -> Trained:
    meta = task.demos.metadata
    policy = RandomPolicy(meta.observation_space, meta.action_space, seed=task.seed)
    return Trained(
        policy=policy,
        headline=f"looked {config.patience} times",
        figures={"looked": config.patience, "steps_seen": task.demos.n_steps},
    )


TOY_EXAMPLE = registry.Example(env="CartPole-v1", expert="scripted:cartpole")


@pytest.fixture
def toy() -> Iterator[registry.Algorithm]:
    entry = registry.register(
        ToyConfig, make=train_toy, summary="A toy that learns nothing.", example=TOY_EXAMPLE
    )
    yield entry
    registry.unregister("toy")


def _named_in_the_sources() -> dict[str, str]:
    """Every algorithm a config class of src/ names (``algo: ClassVar[str] = "..."``) -> its
    module: what the registry must hold, read from the code rather than kept by hand."""
    src = Path(__file__).resolve().parents[1] / "src" / "apprentice"
    named = {}
    for path in sorted(src.rglob("*.py")):
        for match in re.finditer(r'^    algo: ClassVar\[str\] = "([^"]+)"', path.read_text(), re.M):
            named[match.group(1)] = str(path.relative_to(src))
    return named


def test_every_algorithm_a_config_names_is_registered_once_with_its_kind() -> None:
    import apprentice.runs  # noqa: F401  (imports every algorithm package)

    named = _named_in_the_sources()
    assert len(named) >= 20  # the reader found the configs
    assert sorted(registry.names()) == sorted(named), "configs that are not registered, or back"
    for entry in registry.algorithms():
        assert registry.of_config(entry.config) is entry
        assert entry.summary and entry.name == entry.config.__dict__["algo"]
        module = entry.config.__module__
        assert module.replace(".", "/").endswith(named[entry.name].removesuffix(".py"))
    from apprentice.rl.onpolicy import OnPolicyLearner

    for entry in registry.algorithms("learner"):  # on-policy: what adversarial imitation drives
        assert entry.on_policy == issubclass(entry.make, OnPolicyLearner)


def test_a_config_must_name_its_algorithm_and_kind() -> None:
    @dataclass(frozen=True)
    class Nameless:
        kind: ClassVar[str] = "imitation"

    @dataclass(frozen=True)
    class Kindless:
        algo: ClassVar[str] = "x"
        kind: ClassVar[str] = "poetry"

    class Inherits(ToyConfig):  # a subclass does not inherit its parent's name
        pass

    for config in (Nameless, Kindless, Inherits):
        with pytest.raises(TypeError):
            registry.register(config, make=train_toy, summary="", example=TOY_EXAMPLE)
    assert "x" not in registry.names()


def test_unknown_names_list_the_choices() -> None:
    import apprentice.runs  # noqa: F401

    with pytest.raises(UserError, match="unknown RL algorithm 'bc'; choose one of a2c"):
        registry.get("bc", "learner")


def test_a_registered_toy_appears_in_the_cli_and_runs_end_to_end(
    toy: registry.Algorithm, tmp_path: Path
) -> None:
    help_text = ok(run_cli("train", "--help", cwd=tmp_path)).stdout
    assert re.search(r"^│ toy\s+A toy that learns nothing\.", help_text, re.MULTILINE)
    fields = ok(run_cli("train", "config", "toy", cwd=tmp_path)).stdout
    assert re.search(r"^│ patience\s+│ 3\s+│ How many times the toy", fields, re.MULTILINE)

    ok(collect(tmp_path, tmp_path / "demos", episodes=1))
    out = tmp_path / "run"
    proc = ok(
        run_cli(
            *("train", "toy", "CartPole-v1", "--demos", tmp_path / "demos", "--out", out),
            *("--set", "patience=5", "--eval-episodes", "2"),
            cwd=tmp_path,
        )
    )
    assert proc.stdout.startswith("toy on CartPole-v1: 500 demonstrated steps, looked 5 times")
    summary = read_json(out / "train.json")
    assert summary["algo"] == "toy" and summary["kind"] == "imitation"
    assert summary["config"] == {"patience": 5}
    assert summary["figures"] == {"looked": 5, "steps_seen": 500}
    assert summary["eval"]["normalized"] is not None  # the dataset's scripted expert
    assert read_json(out / "policy" / "config.json")["kind"] == "random"
