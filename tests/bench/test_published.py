"""Published tables are what `apprentice bench report` writes from the checked-in records.

Every folder of ``benchmarks/records/`` is a suite's run folder; its ``report.md`` (which the
documentation's benchmark pages include) must be the report its records give today, and every
row of a table the README shows from a suite must be a row of that suite's report.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from apprentice.bench.report import build
from apprentice.bench.store import Store

ROOT = Path(__file__).resolve().parents[2]
RECORDS = sorted(p for p in (ROOT / "benchmarks" / "records").iterdir() if p.is_dir())


def _fresh(folder: Path) -> str:
    store = Store(folder)
    suite = store.suite()
    assert suite is not None, f"{folder} holds no suite.json"
    return build(suite, store.records(), render=False).markdown()


@pytest.mark.parametrize("folder", RECORDS, ids=lambda p: p.name)
def test_a_checked_in_report_is_what_its_records_give(folder: Path) -> None:
    assert (folder / "records.jsonl").is_file(), f"{folder.name}: no records checked in"
    published = folder / "report.md"
    assert published.is_file(), f"{folder.name}: run apprentice bench report {folder}"
    assert published.read_text() == _fresh(folder), (
        f"{folder.name}/report.md is not what its records give: "
        f"run apprentice bench report benchmarks/records/{folder.name}"
    )


def _table_rows(markdown: str) -> list[str]:
    return [
        line.strip()
        for line in markdown.splitlines()
        if line.startswith("|") and not line.startswith("| ---")
    ]


def test_the_readme_headline_rows_are_rows_of_their_report() -> None:
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Headline", 1)[1].split("\n## ", 1)[0]
    name = section.split("`apprentice bench ", 1)[1].split()[0].rstrip("`:")
    report = (ROOT / "benchmarks" / "records" / name / "report.md").read_text()
    rows = _table_rows(section)
    assert rows, "the README's headline shows no table"
    missing = [row for row in rows if row not in _table_rows(report)]
    assert not missing, f"README rows not in benchmarks/records/{name}/report.md: {missing}"
