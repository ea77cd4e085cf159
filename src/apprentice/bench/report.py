"""The report of a suite run: ``report.md`` and a self-contained ``report.html`` beside it.

Both say the same, built from the same blocks: what the suite measures, the score of every
cell (mean and spread over seeds, each peer library and published figure beside ours), the
aggregates with their 95% stratified bootstrap intervals (interquartile means over tasks, per
number of demonstrations too; probabilities of improvement), the failures, and the figures:
score against the number of demonstrations (as in the GAIL paper's Figure 1), learning curves
where cells recorded them, and performance profiles. The HTML embeds its figures, so it can be
mailed or opened anywhere; the Markdown links the PNGs written beside it.
"""

from __future__ import annotations

import base64
import html
import io
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from apprentice._fs import write_atomic
from apprentice.bench import aggregate
from apprentice.bench.store import Store
from apprentice.bench.suite import LIB, Cell
from apprentice.errors import UserError


@dataclass
class Report:
    """The blocks of a report: ``(type, content)`` with type heading, text, table or figure."""

    blocks: list[tuple[str, Any]] = field(default_factory=list)
    figures: dict[str, bytes] = field(default_factory=dict)

    def heading(self, text: str, level: int = 2) -> None:
        """A heading of ``level`` (1: the title)."""
        self.blocks.append(("heading", (level, text)))

    def text(self, text: str) -> None:
        """A paragraph (``code`` spans allowed)."""
        self.blocks.append(("text", text))

    def table(self, header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
        """A table: its header and rows of text."""
        self.blocks.append(("table", (list(header), [list(r) for r in rows])))

    def figure(self, name: str, png: bytes, caption: str) -> None:
        """A PNG figure, kept as ``name`` beside the Markdown."""
        self.figures[name] = png
        self.blocks.append(("figure", (name, caption)))

    def markdown(self) -> str:
        """The report as Markdown; figures linked by name."""
        out = []
        for kind, content in self.blocks:
            if kind == "heading":
                level, text = content
                out.append(f"{'#' * level} {text}\n")
            elif kind == "text":
                out.append(f"{content}\n")
            elif kind == "table":
                header, rows = content
                out.append("| " + " | ".join(header) + " |")
                out.append("| " + " | ".join("---" for _ in header) + " |")
                out.extend("| " + " | ".join(r) + " |" for r in rows)
                out.append("")
            else:
                name, caption = content
                out.append(f"![{caption}]({name})\n\n*{caption}*\n")
        return "\n".join(out)

    def html(self, title: str) -> str:
        """The report as one HTML page, figures embedded."""
        parts = [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            f"<title>{html.escape(title)}</title>",
            f"<style>{_CSS}</style></head><body><main>",
        ]
        for kind, content in self.blocks:
            if kind == "heading":
                level, text = content
                parts.append(f"<h{level}>{html.escape(text)}</h{level}>")
            elif kind == "text":
                parts.append(f"<p>{_inline(content)}</p>")
            elif kind == "table":
                header, rows = content
                parts.append("<table><thead><tr>")
                parts.extend(f"<th>{html.escape(h)}</th>" for h in header)
                parts.append("</tr></thead><tbody>")
                for r in rows:
                    cells = "".join(f"<td>{_inline(c)}</td>" for c in r)
                    parts.append(f"<tr>{cells}</tr>")
                parts.append("</tbody></table>")
            else:
                name, caption = content
                data = base64.b64encode(self.figures[name]).decode()
                parts.append(
                    f'<figure><img alt="{html.escape(caption)}" '
                    f'src="data:image/png;base64,{data}"><figcaption>'
                    f"{html.escape(caption)}</figcaption></figure>"
                )
        parts.append("</main></body></html>")
        return "\n".join(parts)


_CSS = (
    "body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;color:#222;margin:0;"
    "background:#fafafa}main{max-width:1100px;margin:0 auto;padding:24px 32px;background:#fff}"
    "h1{font-size:1.7em;border-bottom:2px solid #ddd;padding-bottom:8px}h2{margin-top:1.6em}"
    "table{border-collapse:collapse;margin:12px 0;font-size:.9em}"
    "th,td{border:1px solid #ccc;padding:4px 10px;text-align:left}"
    "th{background:#f0f3f7}tr:nth-child(even) td{background:#fafbfc}"
    "figure{margin:16px 0}img{max-width:100%;border:1px solid #eee}"
    "figcaption{color:#555;font-size:.9em}code{background:#f3f3f3;padding:1px 4px}"
)


def _inline(text: str) -> str:
    """Markdown's `code` spans as <code>, the rest escaped."""
    pieces = str(text).split("`")
    return "".join(
        f"<code>{html.escape(p)}</code>" if i % 2 else html.escape(p) for i, p in enumerate(pieces)
    )


# -- the report --------------------------------------------------------------------------------
def write_report(folder: str | Path) -> tuple[Path, Path]:
    """Write ``report.md``, its figures and ``report.html`` into a run folder; return both."""
    store = Store(folder)
    suite = store.suite()
    if suite is None:
        raise UserError(f"{folder}: no suite.json here; give the --out of an apprentice bench run")
    records = store.records()
    report = build(suite, records)
    out = Path(folder)
    for name, png in report.figures.items():
        (out / name).write_bytes(png)
    md, page = out / "report.md", out / "report.html"
    write_atomic(md, report.markdown())
    write_atomic(page, report.html(str(suite["title"])))
    return md, page


def build(
    suite: Mapping[str, Any], records: Sequence[Mapping[str, Any]], *, render: bool = True
) -> Report:
    """The report's blocks from a suite (as ``suite.json`` holds it) and its records.

    ``render=False`` draws no PNG (the figures' blocks stay, empty): the text and tables alone,
    as the test that published tables equal a fresh report reads them.
    """
    from apprentice.bench import kinds

    kind = kinds.get(str(suite["kind"]))
    metric = kind.metric
    done = aggregate.ok(records)
    latest = {str(r.get("key")): r for r in records}
    failed = [r for r in latest.values() if r.get("status") == "failed"]
    report = Report()
    report.heading(str(suite["title"]), 1)
    if suite.get("about"):
        report.text(str(suite["about"]))
    hosts = sorted({str(r.get("host", "")) for r in done})
    cell_s = sum(float(r.get("wall_s", 0.0)) for r in done)
    versions = done[-1].get("versions", {}) if done else {}
    report.text(
        f"Suite `{suite['name']}` ({kind.name} cells, scored by `{metric}`): {len(done)} cells "
        f"finished, {len(failed)} failed; {cell_s / 3600:.2f} cell-hours on "
        f"{', '.join(hosts) or 'no host yet'}. Versions: "
        + ", ".join(f"{k} {v}" for k, v in sorted(versions.items()))
        + f". Rerun or extend it with `apprentice bench run {suite['name']} --out DIR`; "
        "this report with `apprentice bench report DIR`."
    )
    if not done:
        report.text("No cell has finished yet.")
        _failures(report, failed)
        return report
    _scores(report, suite, done, metric)
    _reached(report, suite, done)
    _aggregates(report, suite, done, metric)
    _figures(report, suite, done, metric, render)
    _matrices(report, done, render)
    _failures(report, failed)
    return report


def _fmt(values: Sequence[float]) -> str:
    if not values:
        return ""
    mean = float(np.mean(values))
    if len(values) == 1:
        return f"{mean:.2f} (1)"
    return f"{mean:.2f} ± {float(np.std(values, ddof=1)):.2f} ({len(values)})"


def _column(values: Sequence[Any]) -> str:
    """A column's cell: the mean of numbers, else each text with its count (``target 2/3``).

    Lists of numbers (a figure per iteration) are each run's, to two decimals, ``;`` between
    runs.
    """
    if not values:
        return ""
    if all(isinstance(v, list) and all(isinstance(x, int | float) for x in v) for v in values):
        return "; ".join(" ".join(f"{float(x):.2f}" for x in v) for v in values)
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        mean = float(np.mean(values))
        if all(float(v).is_integer() for v in values) and mean.is_integer():
            return f"{int(mean):,}"  # counts (env steps) as counts
        return f"{mean:.2f}"
    texts = [str(v) for v in values]
    return ", ".join(f"{t} {texts.count(t)}/{len(texts)}" for t in dict.fromkeys(texts))


def _scores(
    report: Report, suite: Mapping[str, Any], done: Sequence[Mapping[str, Any]], metric: str
) -> None:
    """Every grid point: ours and each peer's mean ± std over seeds, published figures beside."""
    demos = sorted({r["cell"]["demos"] for r in done if "demos" in r["cell"]})
    if len(demos) > 1 and not suite.get("columns"):
        _pivot(report, suite, done, metric, demos)
        return
    axes = [a for a in ("task", "learner", "demos") if any(a in r["cell"] for r in done)]
    libs = sorted({str(r["cell"].get("lib", "apprentice")) for r in done})
    libs.sort(key=lambda lib: lib != "apprentice")
    rows: dict[tuple[Any, ...], dict[str, list[Mapping[str, Any]]]] = {}
    for r in done:
        point = tuple(r["cell"].get(a) for a in axes)
        rows.setdefault(point, {}).setdefault(str(r["cell"].get("lib", "apprentice")), []).append(r)
    published = {
        tuple(p.get(a) for a in axes): p for p in suite.get("published", ()) if "score" in p
    }
    columns = [str(c) for c in suite.get("columns", ())]
    ratios = [(lib, str(c)) for lib in libs if lib != LIB for c in suite.get("ratios", ())]
    header = [*axes]
    for lib in libs:
        header += [f"{lib}: {metric} ± sd (seeds)", *(f"{lib}: {c}" for c in columns)]
        header.append(f"{lib}: train s")
    header += [f"{LIB} ÷ {lib}: {c}" for lib, c in ratios]
    if published:
        header.append("published")
    table = []
    for point in sorted(rows, key=lambda p: _order(suite, axes, p)):
        line = [str(x) for x in point]
        for lib in libs:
            recs = rows[point].get(lib, [])
            values = [float(r["result"][metric]) for r in recs if metric in r["result"]]
            secs = [float(r["result"].get("train_s", r.get("wall_s", 0.0))) for r in recs]
            line.append(_fmt(values))
            for c in columns:
                line.append(_column([r["result"][c] for r in recs if c in r["result"]]))
            line.append(f"{np.mean(secs):.1f}" if secs else "")
        for lib, c in ratios:
            line.append(_ratio(rows[point].get(LIB, []), rows[point].get(lib, []), c))
        if published:
            pub = published.get(point)
            line.append(f"{pub['score']:.2f} ({pub['source']})" if pub else "")
        table.append(line)
    report.heading("Every cell")
    report.text(
        f"Mean {metric} over seeds ± its standard deviation, the number of seeds in brackets; "
        f"training seconds are the mean per cell, {_threads(done)}."
    )
    report.table(header, table)


def _ratio(ours: Sequence[Mapping[str, Any]], theirs: Sequence[Mapping[str, Any]], c: str) -> str:
    """The mean of ``c`` over our seeds over the peer's mean (blank where either has none)."""
    mine = [float(r["result"][c]) for r in ours if c in r["result"]]
    peer = [float(r["result"][c]) for r in theirs if c in r["result"]]
    if not mine or not peer or float(np.mean(peer)) == 0.0:
        return ""
    return f"{float(np.mean(mine)) / float(np.mean(peer)):.2f}x"


def _pivot(
    report: Report,
    suite: Mapping[str, Any],
    done: Sequence[Mapping[str, Any]],
    metric: str,
    demos: Sequence[Any],
) -> None:
    """One row per task and method, one column per number of demonstrations."""
    learners = list(suite.get("grid", {}).get("learner", ()))
    grid_tasks = list(suite.get("grid", {}).get("task", ()))
    rows: dict[tuple[str, str], dict[Any, list[Mapping[str, Any]]]] = {}
    for r in done:
        key = (str(r["cell"].get("task", "")), aggregate.method(r))
        rows.setdefault(key, {}).setdefault(r["cell"].get("demos"), []).append(r)
    published: dict[tuple[str, str], list[str]] = {}
    for p in suite.get("published", ()):
        at = f"{p['score']:.2f} at {p.get('demos', '?')} ({p['source']})"
        published.setdefault((str(p.get("task", "")), str(p.get("learner", ""))), []).append(at)
    header = ["task", "method", *(f"{k} demo{'s' if k != 1 else ''}" for k in demos)]
    header.append("train s")
    if published:
        header.append("published")
    table = []
    order = sorted(
        rows,
        key=lambda tm: (
            grid_tasks.index(tm[0]) if tm[0] in grid_tasks else len(grid_tasks),
            tm[0],
            _method_order(learners, tm[1]),
        ),
    )
    for task, name in order:
        line = [task, name]
        cells = rows[(task, name)]
        for k in demos:
            line.append(_fmt([float(r["result"][metric]) for r in cells.get(k, [])]))
        secs = [
            float(r["result"].get("train_s", r.get("wall_s", 0.0)))
            for recs in cells.values()
            for r in recs
        ]
        line.append(f"{np.mean(secs):.1f}")
        if published:
            line.append("; ".join(published.get((task, name), [])))
        table.append(line)
    report.heading("Every cell")
    report.text(
        f"Mean {metric} over seeds ± its standard deviation (the number of seeds in brackets), "
        f"per number of demonstrations; training seconds are the mean per cell, {_threads(done)}."
    )
    report.table(header, table)


def _threads(done: Sequence[Mapping[str, Any]]) -> str:
    """How many torch threads the cells' learners could take, as their records say."""
    wide = "convolutional networks, and SAC, TD3 and CrossQ networks 128 wide; others one"
    given = sorted({int(r["threads"]) for r in done if "threads" in r})
    unknown = sum("threads" not in r for r in done)
    if given == [1] and not unknown:
        return "one CPU and one torch thread each"
    parts = [f"up to {n} torch thread{'s' if n > 1 else ''}" for n in given]
    if given and given != [1]:
        parts[-1] += f" ({wide})"
    if unknown:
        parts.append(
            f"{unknown} record{'s' if unknown > 1 else ''} from before threads were recorded "
            f"(every core of the machine then for {wide})"
        )
    return "; ".join(parts)


def _reached(report: Report, suite: Mapping[str, Any], done: Sequence[Mapping[str, Any]]) -> None:
    """Where cells kept learning curves: when each first reached the threshold."""
    from apprentice.bench.kinds import THRESHOLD

    curved = [r for r in done if r["result"].get("curve") or r["result"].get("reached")]
    if not curved:
        return
    learners = list(suite.get("grid", {}).get("learner", ()))
    grid_tasks = list(suite.get("grid", {}).get("task", ()))
    rows: dict[tuple[str, str, Any], list[Any]] = {}
    for r in curved:
        key = (str(r["cell"].get("task", "")), aggregate.method(r), r["cell"].get("demos"))
        rows.setdefault(key, []).append(r["result"].get("reached"))
    table = []
    for task, name, k in sorted(
        rows,
        key=lambda x: (
            grid_tasks.index(x[0]) if x[0] in grid_tasks else len(grid_tasks),
            _method_order(learners, x[1]),
            x[2] if isinstance(x[2], int | float) else 0,
        ),
    ):
        got = [x for x in rows[(task, name, k)] if x]
        n = len(rows[(task, name, k)])
        if got:
            steps = np.mean([x["env_steps"] for x in got]) / 1000
            secs = np.mean([x["train_s"] for x in got])
            shown = f"{steps:.0f}k / {secs:.1f} s [{len(got)}/{n}]"
        else:
            shown = f"never [0/{n}]"
        table.append([task, name, str(k), shown])
    report.heading(f"Time to {THRESHOLD:g}")
    report.text(
        f"Env steps and training seconds (evaluations taken out) at the first learning-curve point "
        f"that reached {THRESHOLD:g} normalized, means over the seeds that reached it [those "
        "seeds / all seeds]."
    )
    report.table(["task", "method", "demos", f"to {THRESHOLD:g}: steps / s"], table)


def _order(suite: Mapping[str, Any], axes: Sequence[str], point: Sequence[Any]) -> tuple[Any, ...]:
    """A grid point's place: the order the suite's grid lists each axis's values in."""
    out: list[Any] = []
    for axis, value in zip(axes, point, strict=True):
        values = list(suite.get("grid", {}).get(axis, ())) + list(
            suite.get("quick", {}).get(axis, ())
        )
        out.append((values.index(value) if value in values else len(values), str(value)))
    return tuple(out)


def _aggregates(
    report: Report, suite: Mapping[str, Any], done: Sequence[Mapping[str, Any]], metric: str
) -> None:
    """IQM over tasks with 95% intervals, overall and per number of demonstrations; P(X > Y)."""
    report.heading("Aggregates")
    scores = aggregate.matrices(done, metric)
    overall = aggregate.iqm_estimates(scores)
    demos = sorted({r["cell"]["demos"] for r in done if "demos" in r["cell"]})
    per_k = (
        {
            k: aggregate.iqm_estimates(aggregate.matrices(done, metric, where={"demos": k}))
            for k in demos
        }
        if len(demos) > 1
        else {}
    )
    header = ["method", f"IQM of {metric} [95% CI]", "tasks", "runs per task"]
    header += [f"{k} demo{'s' if k != 1 else ''}" for k in per_k]
    rows = []
    learners = list(suite.get("grid", {}).get("learner", ()))
    for name, est in sorted(overall.items(), key=lambda x: _method_order(learners, x[0])):
        row = [name, est.text(), str(est.tasks), str(est.runs)]
        row += [per_k[k][name].text() if name in per_k[k] else "" for k in per_k]
        rows.append(row)
    report.text(
        f"Interquartile mean (IQM: the mean of the middle half of all runs) of {metric} over "
        "the tasks each method ran, with 95% stratified bootstrap intervals (runs resampled "
        f"within each task, {aggregate.REPS} replications; rliable, Agarwal et al. 2021). "
        + (
            "A run is one seed at one number of demonstrations; the columns per number of "
            "demonstrations take its seeds alone."
            if demos
            else "A run is one seed."
        )
    )
    report.table(header, rows)
    names = sorted(
        (n for n in scores if " (" not in n),
        key=lambda n: _method_order(list(suite.get("grid", {}).get("learner", ())), n),
    )
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]
    pairs += [(n.split(" (")[0], n) for n in scores if " (" in n and n.split(" (")[0] in scores]
    poi = aggregate.improvement(scores, pairs)
    if poi:
        report.text(
            "Probability of improvement P(X > Y): the chance that a run of X scores above a run "
            "of Y on a task both ran (ties count half), averaged over tasks, with its 95% "
            "bootstrap interval; above 0.5 favours X."
        )
        report.table(
            ["X", "Y", "P(X > Y) [95% CI]"],
            [[x, y, est.text()] for (x, y), est in poi.items()],
        )


def _method_order(learners: Sequence[Any], name: str) -> tuple[int, int, str]:
    """Ours in the grid's order, each peer's after them."""
    base, peer = (name.split(" (")[0], 1) if " (" in name else (name, 0)
    return (peer, learners.index(base) if base in learners else len(learners), name)


def _png(fig: Any) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def _close(fig: Any) -> bytes:
    """No PNG of ``fig`` (closed)."""
    import matplotlib.pyplot as plt

    plt.close(fig)
    return b""


def _suptitle(fig: Any, text: str) -> None:
    """A figure title wrapped to the figure's width (a one-panel figure cut a long one off)."""
    chars = max(20, int(fig.get_figwidth() * 10))  # about 10 characters an inch at 10 pt
    fig.suptitle(textwrap.fill(text, chars), fontsize=10)


def _figures(
    report: Report,
    suite: Mapping[str, Any],
    done: Sequence[Mapping[str, Any]],
    metric: str,
    render: bool = True,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    report.heading("Figures")
    grid_tasks = list(suite.get("grid", {}).get("task", ()))
    tasks = sorted(
        {str(r["cell"].get("task", "")) for r in done},
        key=lambda t: (grid_tasks.index(t) if t in grid_tasks else len(grid_tasks), t),
    )
    learners = list(suite.get("grid", {}).get("learner", ()))
    methods = sorted({aggregate.method(r) for r in done}, key=lambda n: _method_order(learners, n))
    demos = sorted({r["cell"]["demos"] for r in done if "demos" in r["cell"]})
    width = min(len(tasks), 4)
    shape = (int(np.ceil(len(tasks) / width)), width)
    if len(demos) > 1:
        fig, axes = plt.subplots(*shape, figsize=(4.2 * width, 3.4 * shape[0]), squeeze=False)
        for ax, task in zip(axes.flat, tasks, strict=False):
            for name in methods:
                xs, mean, low, high = [], [], [], []
                for k in demos:
                    vals = [
                        float(r["result"][metric])
                        for r in done
                        if r["cell"].get("task") == task
                        and r["cell"].get("demos") == k
                        and aggregate.method(r) == name
                    ]
                    if vals:
                        xs.append(k)
                        mean.append(np.mean(vals))
                        sem = np.std(vals) / np.sqrt(len(vals))
                        low.append(mean[-1] - sem)
                        high.append(mean[-1] + sem)
                if xs:
                    style = "--" if " (" in name else "-"
                    ax.plot(xs, mean, style, marker="o", label=name)
                    ax.fill_between(xs, low, high, alpha=0.15)
            ax.set_title(task, fontsize=10)
            ax.set_xlabel("demonstrations (episodes)")
            ax.set_ylabel(metric)
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(tasks) :]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=7)
        _suptitle(fig, f"{metric} against the number of demonstrations (mean ± s.e. over seeds)")
        fig.tight_layout()
        report.figure(
            "score_vs_demos.png",
            _png(fig) if render else _close(fig),
            f"{metric} against the number of demonstrations per task, as in the GAIL paper's "
            "Figure 1 (mean over seeds, band: ± one standard error)",
        )
    curved = [r for r in done if r["result"].get("curve")]
    if curved:
        fig, axes = plt.subplots(*shape, figsize=(4.2 * width, 3.4 * shape[0]), squeeze=False)
        for ax, task in zip(axes.flat, tasks, strict=False):
            for name in methods:
                runs = [
                    np.asarray(r["result"]["curve"], dtype=float)
                    for r in curved
                    if r["cell"].get("task") == task and aggregate.method(r) == name
                ]
                if not runs:
                    continue
                n = min(len(c) for c in runs)
                if n == 0:
                    continue
                stack = np.stack([c[:n] for c in runs])
                steps, values = stack[0, :, 0], stack[:, :, 1]
                ax.plot(steps, values.mean(axis=0), label=name)
                ax.fill_between(steps, values.min(axis=0), values.max(axis=0), alpha=0.15)
            ax.set_title(task, fontsize=10)
            ax.set_xlabel("env steps")
            ax.set_ylabel(metric)
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(tasks) :]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=7)
        _suptitle(fig, "Learning curves (mean over runs; band: min to max)")
        fig.tight_layout()
        report.figure(
            "curves.png",
            _png(fig) if render else _close(fig),
            "Learning curves: 10 seeded episodes every few env steps, untimed (mean over "
            "seeds and numbers of demonstrations; band: min to max)",
        )
    scores = aggregate.matrices(done, metric)
    values = np.concatenate([v.ravel() for v in scores.values() if v.size])
    lo, hi = min(0.0, float(values.min())), max(1.0, float(values.max()))
    taus = np.linspace(lo - 0.05, hi + 0.05, 61)
    dist, cis = aggregate.profiles(scores, taus)
    if dist:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for name in sorted(dist, key=lambda n: _method_order(learners, n)):
            curve = dist[name]
            ax.plot(taus, curve, label=name, linestyle="--" if " (" in name else "-")
            ax.fill_between(taus, cis[name][0], cis[name][1], alpha=0.15)
        ax.set_xlabel(f"{metric} τ")
        ax.set_ylabel(f"fraction of runs with {metric} > τ")
        ax.set_title(f"Performance profiles over {len(tasks)} tasks (95% bootstrap bands)")
        ax.legend(fontsize=7, ncol=2)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        report.figure(
            "profiles.png",
            _png(fig) if render else _close(fig),
            "Performance profiles: the fraction of runs ("
            + (
                "every task, seed and number of demonstrations"
                if any("demos" in r["cell"] for r in done)
                else "every task and seed"
            )
            + ") above each score, with 95% stratified bootstrap bands",
        )


def _matrices(report: Report, done: Sequence[Mapping[str, Any]], render: bool) -> None:
    """The win-rate matrix of every cell that trained several rounds (the teams kind's)."""
    rounds = [r for r in done if len(r["result"].get("rounds", ())) > 1 and "matrix" in r["result"]]
    if not rounds:
        return
    import tempfile

    from apprentice.eval.plots import win_matrix

    report.heading("Win-rate matrices")
    report.text(
        "Every cell that trained rounds: Team Human's share of new games won, each human policy "
        "(rows) against each computer policy (columns); exploitability (where solved) is the "
        "exact best response's win rate against that computer policy, over the same starts."
    )
    for r in sorted(rounds, key=lambda r: (str(r["cell"].get("learner")), r["cell"].get("seed"))):
        m = r["result"]["matrix"]
        exploit = r["result"].get("exploitabilities", {})
        name = f"{r['cell'].get('learner')} seed {r['cell'].get('seed')}"
        header = ["Team Human \\ Team Computer", *m["computer"]]
        rows = [
            [h, *("-" if v is None else f"{100 * float(v):.1f}%" for v in won)]
            for h, won in zip(m["human"], m["won"], strict=True)
        ]
        if exploit:
            rows.append(
                [
                    "exploitability",
                    *(
                        f"{100 * float(exploit[c]):.1f}%" if c in exploit else "-"
                        for c in m["computer"]
                    ),
                ]
            )
        report.heading(f"{name}: {len(r['result']['rounds'])} rounds", 3)
        report.table(header, rows)
        won = np.array([[np.nan if v is None else float(v) for v in row] for row in m["won"]])
        png = b""
        if render:
            with tempfile.TemporaryDirectory() as tmp:
                path = win_matrix(
                    won, m["human"], m["computer"], Path(tmp) / "m.png", title=f"{name}"
                )
                png = path.read_bytes()
        safe = "".join(ch if ch.isalnum() else "-" for ch in name)
        report.figure(
            f"matrix-{safe}.png", png, f"Win-rate matrix of {name}: Team Human's share of games won"
        )


def _failures(report: Report, failed: Sequence[Mapping[str, Any]]) -> None:
    if not failed:
        return
    report.heading("Failed cells")
    report.text(
        "Each was retried as the suite's retries allow; rerunning the same command runs them again."
    )
    rows = [
        [Cell(r["suite"], r["kind"], r["cell"], r.get("settings", {})).label, str(r["error"])]
        for r in failed
    ]
    report.table(["cell", "error"], rows)
