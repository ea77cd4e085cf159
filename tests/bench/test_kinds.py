"""Imitation cells: an off-policy cell stopped mid-run continues from its checkpoint when the
suite runs again, keeping its learning curve and adding up its training clock."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from apprentice.bench import kinds, load_suite

SUITE = """
name = "resume-test"
title = "SQIL on CartPole, stopped and continued"
kind = "imitation"

[grid]
task = ["CartPole-v1"]
learner = ["sqil"]
demos = [2]
seed = [0]

[settings.sqil]
steps = 1536
check_every = 512
set = ["learner.gradient_steps=4", "learner.learning_starts=256", "learner.hidden_sizes=32"]

[references]
expert = "scripted:cartpole"
demo_episodes = 2
eval_episodes = 2
"""


class Stopped(Exception):
    """The session's end, in the middle of a cell."""


def test_a_stopped_offpolicy_cell_continues_from_its_checkpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "suite.toml"
    path.write_text(SUITE)
    suite = load_suite(path)
    folder = tmp_path / "cells" / "one"
    cell = replace(suite.cells()[0], folder=str(folder))
    kind = kinds.get("imitation")
    shared = kind.prepare(suite, cell, None)

    scored = kinds.mean_return
    calls: list[int] = []

    def stop_at_the_third(*args: object, **kwargs: object) -> float:
        calls.append(1)
        if len(calls) == 3:
            raise Stopped
        return scored(*args, **kwargs)

    monkeypatch.setattr(kinds, "mean_return", stop_at_the_third)
    with pytest.raises(Stopped):
        kind.run(suite, cell, shared)
    saved = json.loads((folder / "curve.json").read_text())
    assert [p[0] for p in saved["points"]] == [512, 1024]
    state = json.loads((folder / "checkpoint" / "learner" / "learner.json").read_text())
    assert state["env_steps"] == 1024  # the checkpoint sits at the curve's last point

    calls.clear()
    monkeypatch.setattr(kinds, "mean_return", stop_at_the_third)  # counts again; stops nothing now
    result = kind.run(suite, cell, shared)
    assert len(calls) == 1  # one new point: the first two were not trained or scored again
    assert [tuple(p) for p in result["curve"][:2]] == [tuple(p) for p in saved["points"]]
    assert [p[0] for p in result["curve"]] == [512, 1024, 1536]
    assert result["env_steps"] == 1536
    assert result["train_s"] > saved["clocks"][1] > saved["clocks"][0] > 0
