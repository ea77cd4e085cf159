"""Cells that run after others (``[after]``): the order, the outputs handed on, a resumed run
reusing finished dependencies, a failed dependency's dependents, and bad input refused."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest

from apprentice.bench import Store, load_suite, run_suite
from apprentice.errors import UserError

SUITE = """
name = "after-test"
title = "cells that run after others"
kind = "noop"
retries = 0

[grid]
learner = ["first", "second", "third", "bad", "after-bad"]
seed = [0, 1]

[after]
second = "first"
third = ["second", { learner = "first", seed = 0 }]
after-bad = "bad"

[settings.bad]
fail = true
"""


def test_a_cell_names_what_it_runs_after_and_its_key_depends_on_it(suite_file: Any) -> None:
    suite = load_suite(suite_file(SUITE))
    cells = {c.label: c for c in suite.cells()}
    second, third = cells["second seed=1"], cells["third seed=1"]
    assert [d.label for d in second.after] == ["first seed=1"]
    assert [d.label for d in third.after] == ["second seed=1", "first seed=0"]
    assert third.after[0].after == (cells["first seed=1"],)  # dependencies carry their own
    assert not cells["first seed=0"].after
    plain = load_suite(suite_file(SUITE.replace('second = "first"\n', "")))
    alone = next(c for c in plain.cells() if c.label == "second seed=1")
    assert alone.key != second.key  # the dependency is part of what identifies the result
    assert next(c for c in plain.cells() if c.label == "first seed=1").key == (
        cells["first seed=1"].key
    )


@pytest.mark.parametrize(
    ("after", "message"),
    [
        (
            'first = "third"',
            r"suite.toml: \[after\] a cycle: first seed=0 -> third seed=0 -> second seed=0 -> "
            r"first seed=0; a cell cannot run after itself",
        ),
        ('fourth = "first"', r"suite.toml: \[after\] 'fourth' is not a learner of the grid"),
        (
            'first = "zeroth"',
            r"suite.toml: \[after\] first: learner = 'zeroth' is no cell of the grid",
        ),
        ("first = { seed = 7 }", r"suite.toml: \[after\] first: seed = 7 is no cell of the grid"),
        ("first = 3", r"suite.toml: \[after\] first: give a learner or a table of axes"),
        (
            'first = { learner = ["second"] }',
            r"suite.toml: \[after\] first: learner = \['second'\] is no cell of the grid",
        ),
    ],
)
def test_a_cycle_or_an_unknown_dependency_is_refused_in_one_line(
    suite_file: Any, after: str, message: str
) -> None:
    text = SUITE.replace("[after]\n", f"[after]\n{after}\n")
    with pytest.raises(UserError, match=message) as caught:
        load_suite(suite_file(text))
    assert "\n" not in str(caught.value)


def test_a_kind_that_reads_no_output_refuses_after(suite_file: Any) -> None:
    text = """
name = "x"
title = "x"
kind = "expert"

[grid]
task = ["CartPole-v1"]
learner = ["ppo", "dqn"]
seed = [0]

[after]
dqn = "ppo"
"""
    with pytest.raises(UserError, match=r"suite.toml: \[after\]: expert cells read no other"):
        load_suite(suite_file(text))


def test_dependencies_run_first_a_rerun_reuses_them_and_a_failed_one_fails_its_dependents(
    tmp_path: Path, suite_file: Any
) -> None:
    suite = load_suite(suite_file(SUITE))
    store = Store(tmp_path / "out")
    first = run_suite(
        suite,
        suite.cells(only={"learner": ["second", "after-bad"]}),
        store,
        workers=2,
        progress=False,
    )
    assert (first.cells, first.ran, first.failed) == (8, 8, 4)  # first and bad came along
    records = store.records()
    order = [r["key"] for r in records]
    by_label = {c.label: c for c in suite.cells()}
    score = {r["key"]: r["result"]["score"] for r in records if r["status"] == "ok"}
    for seed in (0, 1):
        dep, cell = by_label[f"first seed={seed}"], by_label[f"second seed={seed}"]
        assert order.index(dep.key) < order.index(cell.key)
        got = next(r for r in records if r["key"] == cell.key)
        assert got["after"] == [dep.key]
        assert got["result"]["inputs"] == [score[dep.key]]  # the output it was handed
        assert store.has_output(dep.key)
        lost = next(r for r in records if r["key"] == by_label[f"after-bad seed={seed}"].key)
        assert lost["status"] == "failed" and "result" not in lost  # never ran
        assert lost["error"] == (
            f"not run: the cell it runs after, bad seed={seed}, failed: RuntimeError: this cell "
            "fails on purpose (its suite sets fail = true)"
        )

    shutil.rmtree(store.output_folder(by_label["first seed=0"].key))  # a folder copied without it
    again = run_suite(suite, suite.cells(), store, workers=2, progress=False)
    # third x 2, bad and after-bad again, and the one dependency whose output is gone
    assert (again.cells, again.skipped, again.ran, again.failed) == (10, 3, 7, 4)
    latest = store.latest()
    counts = {
        label: sum(r["key"] == c.key for r in store.records()) for label, c in by_label.items()
    }
    assert counts["first seed=1"] == counts["second seed=0"] == 1  # reused, not run again
    assert counts["first seed=0"] == 2
    for seed in (0, 1):
        third = latest[by_label[f"third seed={seed}"].key]
        deps = [by_label[f"second seed={seed}"].key, by_label["first seed=0"].key]
        assert third["result"]["inputs"] == [latest[k]["result"]["score"] for k in deps]
