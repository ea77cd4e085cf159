"""The report: report.md and a self-contained report.html from a folder's records."""

from __future__ import annotations

import base64
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from apprentice.bench import Store, load_suite, report
from apprentice.bench.suite import Cell
from cli_helpers import assert_user_error, run_cli


def fill(folder: Path) -> None:
    """Records of the classic-imitation suite's quick grid, scores made up, one cell failed."""
    suite = load_suite("classic-imitation")
    store = Store(folder)
    store.save_suite(suite.to_dict())
    rng = np.random.default_rng(0)
    cells = suite.cells(quick=True)
    for i, cell in enumerate(cells):
        record = {
            "key": cell.key,
            "suite": suite.name,
            "kind": suite.kind,
            "cell": dict(cell.params),
        }
        record["settings"] = dict(cell.settings)
        if i == 3:
            store.append({**record, "status": "failed", "error": "RuntimeError: out of luck"})
            continue
        result = {"normalized": float(rng.uniform(0.5, 1.0)), "train_s": 1.0 + i}
        if cell.params["learner"] == "gail":
            result["curve"] = [[s, min(1.0, s / 40_000)] for s in (16_384, 32_768, 49_152)]
        store.append({**record, "status": "ok", "result": result, "wall_s": 2.0, "host": "h"})
    peer = Cell(suite.name, suite.kind, {**cells[0].params, "lib": "imitation"}, {})
    store.append(
        {
            "key": peer.key,
            "suite": suite.name,
            "kind": suite.kind,
            "cell": dict(peer.params),
            "settings": {},
            "status": "ok",
            "result": {"normalized": 0.4, "train_s": 9.0},
        }
    )


def test_report_writes_markdown_and_a_self_contained_page(tmp_path: Path) -> None:
    fill(tmp_path)
    proc = run_cli("bench", "report", tmp_path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    md = (tmp_path / "report.md").read_text()
    page = (tmp_path / "report.html").read_text()
    assert md.startswith("# BC, DAgger, SMILe, GAIL and AIRL on classic control")
    assert "20 cells finished, 1 failed" in md and "out of luck" in md
    assert "IQM of normalized [95% CI]" in md and "P(X > Y)" in md
    assert "bc (imitation)" in md  # the peer's column and method
    rerun = re.search(r"Rerun or extend it with `apprentice bench (\w+) ", md)
    assert rerun is not None and rerun.group(1) == "run"  # the subcommand --help lists
    assert "GAIL paper, Figure 1" in md  # the published figure beside ours
    for png in ("score_vs_demos.png", "curves.png", "profiles.png"):
        assert f"]({png})" in md
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"
    images = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    assert len(images) == 3 and all(base64.b64decode(i)[:4] == b"\x89PNG" for i in images)
    assert "<table>" in page and "http" not in page.split("<body>")[1]  # nothing fetched


@pytest.mark.parametrize("n_tasks", [1, 4])
def test_every_figure_title_lies_inside_its_saved_figure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, n_tasks: int
) -> None:
    fill(tmp_path)
    store = Store(tmp_path)
    suite = store.suite()
    assert suite is not None
    names = ["CartPole-v1", "apprentice/ContinuingHalfCheetah-v5", "Walker2d-v5", "Ant-v5"]
    records = [  # the quick grid's one task as n_tasks tasks, one panel each
        {**r, "key": f"{r['key']}-{i}", "cell": {**r["cell"], "task": name}}
        for r in store.records()
        for i, name in enumerate(names[:n_tasks])
    ]
    titles: list[list[tuple[str, Any]]] = []
    real = report._png

    def keep(fig: Any) -> bytes:
        fig.canvas.draw()  # the layout savefig draws: where each title is, and the figure's box
        renderer = fig.canvas.get_renderer()
        texts = [fig._suptitle, *(ax.title for ax in fig.axes)]
        boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in texts if t and t.get_text()]
        titles.append([*boxes, ("figure", fig.bbox)])
        return real(fig)

    monkeypatch.setattr(report, "_png", keep)
    built = report.build(suite, records)
    assert "score_vs_demos.png" in built.figures  # the figure that cut its title (one panel)
    assert len(titles) == len(built.figures)
    for boxes in titles:
        *texts, (_, inside) = boxes
        for text, box in texts:
            assert inside.x0 <= box.x0 and box.x1 <= inside.x1, text
            assert inside.y0 <= box.y0 and box.y1 <= inside.y1, text


def test_report_of_a_folder_without_a_run_is_an_error(tmp_path: Path) -> None:
    proc = run_cli("bench", "report", tmp_path, cwd=tmp_path)
    assert proc.returncode == 2 and "no suite.json" in proc.stderr


def test_report_of_a_folder_whose_suite_is_not_text_is_one_line(tmp_path: Path) -> None:
    fill(tmp_path)
    (tmp_path / "suite.json").write_bytes(b"\xff\xfe\x00garbage")
    line = assert_user_error(run_cli("bench", "report", tmp_path, cwd=tmp_path))
    assert f"{tmp_path / 'suite.json'}: not a JSON file" in line
    assert not (tmp_path / "report.md").exists()


def test_a_text_column_counts_its_values() -> None:
    from apprentice.bench.report import _column

    assert _column([1.0, 2.0]) == "1.50"
    assert _column([70_000, 100_000.0]) == "85,000"  # counts stay counts
    assert _column([1, 2]) == "1.50"
    assert _column(["target", "time", "target"]) == "target 2/3, time 1/3"
    assert _column([]) == ""
    assert _column([[71.8, 2.414], [3, 1.0]]) == "71.80 2.41; 3.00 1.00"  # a figure per iteration


def test_a_ratio_column_divides_our_mean_by_each_peers() -> None:
    """rl-vs-sb3's steps/s over stable-baselines3's, by hand: (300 + 100) / 2 over 100."""

    def rec(lib: str, learner: str, seed: int, sps: float) -> dict[str, Any]:
        cell = {"task": "CartPole-v1", "learner": learner, "seed": seed, "lib": lib}
        result = {"normalized": 1.0, "steps_per_second": sps, "train_s": 1.0}
        return {"key": f"{lib}{learner}{seed}", "cell": cell, "status": "ok", "result": result}

    suite = load_suite("rl-vs-sb3").to_dict()
    records = [
        rec("apprentice", "ppo", 0, 300.0),
        rec("apprentice", "ppo", 1, 100.0),
        rec("stable-baselines3", "ppo", 0, 100.0),
        rec("apprentice", "acktr", 0, 50.0),  # no peer: a blank ratio
    ]
    md = report.build(suite, records, render=False).markdown()
    header = next(line for line in md.splitlines() if line.startswith("| task |"))
    assert header.rstrip(" |").endswith("apprentice ÷ stable-baselines3: steps_per_second")
    ppo = next(line for line in md.splitlines() if line.startswith("| CartPole-v1 | ppo |"))
    acktr = next(line for line in md.splitlines() if line.startswith("| CartPole-v1 | acktr |"))
    assert ppo.rstrip(" |").endswith("2.00x") and acktr.rstrip().endswith("|  |")


def test_a_cell_that_trained_rounds_gets_its_win_rate_matrix(tmp_path: Path) -> None:
    """The teams suite's iterative row: its matrix as a table and a heat map."""
    suite = load_suite("teams").to_dict()
    matrix = {"human": ["evader", "H1", "H3"], "computer": ["chase", "C2"]}
    matrix["won"] = [[0.386, 0.02], [0.365, 0.13], [0.31, 0.888]]
    result = {
        "success_rate": 0.31,
        "rounds": [{"round": i, "team": t} for i, t in enumerate(("human", "computer", "human"))],
        "matrix": matrix,
        "exploitabilities": {"chase": 0.676, "C2": 0.926},
    }
    cell = {"learner": "iterative", "seed": 0, "lib": "apprentice"}
    records = [{"key": "k", "cell": cell, "status": "ok", "result": result}]
    built = report.build(suite, records)
    md = built.markdown()
    assert "### iterative seed 0: 3 rounds" in md
    assert "| H3 | 31.0% | 88.8% |" in md and "| exploitability | 67.6% | 92.6% |" in md
    png = built.figures["matrix-iterative-seed-0.png"]
    assert png[:4] == b"\x89PNG"
