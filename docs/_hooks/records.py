"""An MkDocs hook: benchmark pages show the checked-in records' reports, read at build time.

A line ``{{ record("NAME") }}`` in a page becomes ``benchmarks/records/NAME/report.md`` (what
``apprentice bench report`` wrote), so a page never holds a copy of a suite's numbers that could
drift from its records. The report's headings move down so that its title sits one level below
the page's heading above the line, and its figures and the self-contained ``report.html`` are
published under ``records/NAME/`` in the site. A record that is missing fails the build.
"""

from __future__ import annotations

import posixpath
import re
from pathlib import Path
from typing import Any

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File, Files

DIRECTIVE = re.compile(r'^\{\{ record\("(?P<name>[\w.-]+)"\) \}\}$', flags=re.MULTILINE)
HEADING = re.compile(r"^(#{1,6}) ", flags=re.MULTILINE)
FENCE = re.compile(r"^(`{3,}|~{3,}).*?^\1", flags=re.MULTILINE | re.DOTALL)
LINK = re.compile(r"(!?\[[^\]]*\]\()(?P<target>[^)\s]+)(\))")


def _records(config: Any) -> Path:
    return Path(config["config_file_path"]).parent / "benchmarks" / "records"


def on_files(files: Files, *, config: Any) -> Files:
    """Publish every record's figures and ``report.html`` at ``records/NAME/`` in the site."""
    root = _records(config)
    for report in sorted(root.glob("*/report.md")):
        for path in sorted(report.parent.iterdir()):
            if path.suffix in (".png", ".html"):
                uri = f"records/{report.parent.name}/{path.name}"
                files.append(
                    File(uri, str(root.parent), config["site_dir"], config["use_directory_urls"])
                )
    return files


def on_page_markdown(markdown: str, *, page: Any, config: Any, **kwargs: Any) -> str:
    """Replace each ``{{ record("NAME") }}`` line by that record's report."""
    here = posixpath.dirname(page.file.src_uri)

    def include(match: re.Match[str]) -> str:
        name = match["name"]
        report = _records(config) / name / "report.md"
        if not report.is_file():
            raise PluginError(f"{page.file.src_uri}: no report at {report} (record {name!r})")
        above = HEADING.findall(FENCE.sub("", markdown[: match.start()]))
        shift = len(above[-1]) if above else 1
        text = HEADING.sub(lambda m: "#" * min(len(m[1]) + shift, 6) + " ", report.read_text())

        def relink(link: re.Match[str]) -> str:
            target = link["target"]
            if re.match(r"^([a-z]+:|/|#)", target):
                return link[0]
            moved = posixpath.relpath(f"records/{name}/{target}", here or ".")
            return f"{link[1]}{moved}{link[3]}"

        html = posixpath.relpath(f"records/{name}/report.html", here or ".")
        return (
            LINK.sub(relink, text).rstrip()
            + f"\n\nThe same report with its figures embedded: [report.html]({html}).\n"
        )

    return DIRECTIVE.sub(include, markdown)
