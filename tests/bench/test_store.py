"""The results store: records survive a torn write, the latest record of a cell wins, one writer."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from apprentice.bench import Store
from apprentice.errors import UserError


def test_append_and_read_back(tmp_path: Path) -> None:
    store = Store(tmp_path / "run")
    assert store.records() == [] and store.finished() == set()
    store.append({"key": "a", "status": "ok", "result": {"score": 1.0}})
    store.append({"key": "b", "status": "failed", "error": "boom"})
    assert [r["key"] for r in store.records()] == ["a", "b"]
    assert store.finished() == {"a"}
    store.append({"key": "b", "status": "ok", "result": {"score": 0.5}})  # a rerun that worked
    assert store.finished() == {"a", "b"}
    assert store.latest()["b"]["result"] == {"score": 0.5}


def test_a_torn_last_line_is_left_out_and_cut_before_the_next_record(tmp_path: Path) -> None:
    store = Store(tmp_path)
    store.append({"key": "a", "status": "ok"})
    with store.path.open("ab") as f:  # what a run killed in the middle of a write leaves
        f.write(b'{"key": "b", "sta')
    assert [r["key"] for r in store.records()] == ["a"]
    store.append({"key": "c", "status": "ok"})
    lines = store.path.read_text().splitlines()
    assert [json.loads(line)["key"] for line in lines] == ["a", "c"]


def test_a_damaged_middle_line_is_an_error_naming_it(tmp_path: Path) -> None:
    store = Store(tmp_path)
    store.path.write_text('{"key": "a"}\nnot json\n{"key": "b"}\n')
    with pytest.raises(UserError, match=r"records.jsonl:2"):
        store.records()


def test_files_that_are_not_text_are_errors_naming_them(tmp_path: Path) -> None:
    store = Store(tmp_path)
    store.path.write_bytes(b'{"key": "a"}\n\x89PNG\r\n')
    with pytest.raises(UserError, match=r"records.jsonl:2: not a record"):
        store.records()
    (tmp_path / "suite.json").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(UserError, match=r"suite.json: not a JSON file \(byte 0xff at offset 0"):
        store.suite()
    (tmp_path / "suite.json").write_text("[1, 2]")
    with pytest.raises(UserError, match=r"suite.json: not a suite"):
        store.suite()
    store.save_shared("CartPole-v1", {"random": 1.0}, ("random",))
    (shared,) = (tmp_path / "shared").iterdir()
    shared.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(UserError, match=rf"{shared.name}: not a JSON file.*remove it"):
        store.shared("CartPole-v1")


def test_shared_values_round_trip_with_files(tmp_path: Path) -> None:
    store = Store(tmp_path)
    shared = {"files": {"model.safetensors": b"\x00\x01"}, "random": 1.5, "demos": object()}
    store.save_shared("apprentice/FixedHorizonCartPole-v1", shared, ("files", "random"))
    back = store.shared("apprentice/FixedHorizonCartPole-v1")
    assert back == {
        "group": "apprentice/FixedHorizonCartPole-v1",
        "files": shared["files"],
        "random": 1.5,
    }
    assert store.shared("CartPole-v1") is None


def test_one_writer_per_folder_and_one_suite(tmp_path: Path) -> None:
    store = Store(tmp_path)
    with (
        store.writing(),
        pytest.raises(UserError, match="another apprentice bench"),
        Store(tmp_path).writing(),
    ):
        pass
    store.save_suite({"name": "one"})
    store.save_suite({"name": "one", "grid": {}})
    with pytest.raises(UserError, match="suite 'one'"):
        store.save_suite({"name": "two"})


def test_records_measured_against_other_references_are_refused_not_reused(tmp_path: Path) -> None:
    store = Store(tmp_path)
    first = {"name": "one", "references": {"eval_episodes": 10, "worlds": {"car": {"n": 1}}}}
    store.save_suite(first)
    store.save_suite({**first, "references": {"eval_episodes": 20}})  # no records yet: fine
    store.save_suite(first)
    store.append({"key": "a", "status": "ok", "result": {"score": 1.0}})
    store.save_suite({**first, "grid": {"seed": [0, 1]}})  # a changed grid is fine
    for changed, field in (
        ({"eval_episodes": 20, "worlds": {"car": {"n": 1}}}, "eval_episodes"),
        ({"eval_episodes": 10, "worlds": {"car": {"n": 2}}}, "worlds"),
        ({"eval_episodes": 10}, "worlds"),
    ):
        with pytest.raises(UserError) as caught:
            store.save_suite({**first, "references": changed})
        message = str(caught.value)
        assert message.startswith(str(tmp_path)) and f"[references] {field} changed" in message
        assert "\n" not in message
    assert json.loads((tmp_path / "suite.json").read_text()) == {**first, "grid": {"seed": [0, 1]}}
