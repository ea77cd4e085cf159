"""The documentation is tested: the site builds strictly, its examples run, its commands parse.

- ``mkdocs build --strict`` succeeds (a missing mkdocs fails, it does not skip), and the
  reference pages hold the API the docstrings document.
- Every ```python block of ``docs/`` runs: a page's blocks in order, in one namespace, in a
  fresh folder (their budgets are small, so all of them take seconds). A block that must not
  run is written as ```py or ```text.
- Every ``apprentice ...`` command the pages and the README show, in a shell block or inline,
  names a real verb and real options of it, as the CLI's own click commands define them;
  complete commands in shell blocks are also parsed in full (types, required options).
"""

from __future__ import annotations

import functools
import os
import re
import shlex
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import typer

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.rglob("*.md"))
FENCE = re.compile(
    r"^(?P<indent>[ ]*)(?P<fence>`{3,})(?P<lang>[\w+-]*)[^\n]*\n(?P<body>.*?)^[ ]*(?P=fence)[ ]*$",
    flags=re.MULTILINE | re.DOTALL,
)
SHELLS = ("bash", "sh", "shell", "console")
INLINE = re.compile(r"(?<!`)`(apprentice\s[^`]+)`(?!`)")
PLACEHOLDER = re.compile(r"[A-Z][A-Z_]*")
"""A word written in capitals (``ALGO``, ``ENV``, ``SUITE``) stands for a value the reader picks."""


@dataclass(frozen=True)
class Block:
    path: Path
    line: int
    lang: str
    body: str

    def __str__(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def blocks(path: Path) -> list[Block]:
    """The fenced blocks of a Markdown file, their indentation (inside a list item) removed."""
    text = path.read_text()
    out = []
    for m in FENCE.finditer(text):
        indent = len(m["indent"])
        body = "\n".join(line[indent:] for line in m["body"].split("\n"))
        out.append(Block(path, text.count("\n", 0, m.start()) + 1, m["lang"], body))
    return out


def prose(path: Path) -> str:
    """A Markdown file without its fenced blocks."""
    return FENCE.sub("", path.read_text())


# -- (a) the site: built beside the other tests, checked by the last one ------------------------


@dataclass
class SiteBuild:
    """``mkdocs build --strict`` into a temporary folder, in a subprocess."""

    folder: Path
    process: subprocess.Popen[bytes] | None = None

    @property
    def site(self) -> Path:
        return self.folder / "site"

    @property
    def log(self) -> Path:
        return self.folder / "mkdocs.log"

    def start(self) -> None:
        env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
        command = [
            sys.executable,
            "-m",
            "mkdocs",
            "build",
            "--strict",
            "--site-dir",
            str(self.site),
        ]
        with self.log.open("w") as out:
            self.process = subprocess.Popen(
                command, cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT
            )


@pytest.fixture(scope="module", autouse=True)
def site_build(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SiteBuild]:
    """The site's build, started with the module's first test when the tests run in one process.

    The build takes seconds on one core; started first, it runs beside the examples on the
    other, and its test, the module's last, waits for it. Under pytest-xdist the workers keep
    the cores busy already, so the build starts in the site's test alone.
    """
    build = SiteBuild(tmp_path_factory.mktemp("docs"))
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        build.start()
    yield build
    if build.process is not None and build.process.poll() is None:
        build.process.kill()
        build.process.wait()


# -- (b) the Python examples ---------------------------------------------------------------------

EXAMPLES = [page for page in PAGES if any(b.lang == "python" for b in blocks(page))]


@pytest.mark.parametrize("page", EXAMPLES, ids=[str(p.relative_to(DOCS)) for p in EXAMPLES])
def test_python_examples_run(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("APPRENTICE_QUIET", "1")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict[str, Any] = {"__name__": "__docs__"}
    for block in (b for b in blocks(page) if b.lang == "python"):
        code = compile("\n" * block.line + block.body, str(block.path), "exec")
        exec(code, namespace)


# -- (c) the commands ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Shown:
    where: str
    argv: tuple[str, ...]
    complete: bool
    """A command of a shell block, meant to be typed as it is (an inline one may be a part)."""

    def __str__(self) -> str:
        return f"{self.where}: {shlex.join(self.argv)}"


def _commands(text: str) -> list[list[str]]:
    """The ``apprentice`` commands of shell text (continuations joined, comments dropped)."""
    out = []
    for line in text.replace("\\\n", " ").split("\n"):
        words = shlex.split(line, comments=True)
        command: list[str] = []
        for word in [*words, "&&"]:
            if word in ("&&", "||", ";", "|"):
                if command and command[0] == "apprentice":
                    out.append(command[1:])
                command = []
            else:
                command.append(word)
    return out


def shown_commands() -> list[Shown]:
    found = []
    for path in [*PAGES, ROOT / "README.md"]:
        name = str(path.relative_to(ROOT))
        for block in blocks(path):
            if block.lang in SHELLS:
                found += [Shown(str(block), tuple(c), True) for c in _commands(block.body)]
        for m in INLINE.finditer(prose(path)):
            for argv in _commands(" ".join(m[1].split())):
                found.append(Shown(name, tuple(argv), False))
    return found


SHOWN = shown_commands()


def _options(command: Any, ctx: Any) -> dict[str, Any]:
    """Every option spelling of a click command (``--help`` too) -> its parameter."""
    out = {}
    for param in command.get_params(ctx):
        for opt in [*param.opts, *param.secondary_opts]:
            if opt.startswith("-"):
                out[opt] = param
    return out


def _problems(command: Any, args: list[str], ctx: Any) -> list[str]:
    """What in ``args`` a leaf command does not take: unknown options, too many arguments."""
    options = _options(command, ctx)
    arguments = [p for p in command.get_params(ctx) if not p.opts[0].startswith("-")]
    room = float("inf") if any(p.nargs < 0 for p in arguments) else sum(p.nargs for p in arguments)
    problems, positional, words = [], 0, iter(args)
    for word in words:
        if word == "...":
            break
        if word.startswith("-") and not re.fullmatch(r"-\d[\d.e]*", word):
            name, eq, _ = word.partition("=")
            param = options.get(name)
            if param is None:
                problems.append(f"no option {name}")
            elif not (param.is_flag or param.count or eq):
                next(words, None)  # its value
        else:
            positional += 1
    if positional > room:
        problems.append(f"{positional} arguments, it takes {room}")
    return problems


def resolve(argv: tuple[str, ...]) -> tuple[list[str], list[tuple[Any, list[str]]]]:
    """Walk the CLI's groups along ``argv``: (problems, [(leaf command, its args), ...]).

    A group reads its own options, then its sub-command; ``bench`` takes a suite's name for
    ``bench run NAME``, as its group does; a placeholder (``train ALGO``) stands for every
    sub-command of the group.
    """
    root, ctx = _cli()
    todo: list[tuple[Any, list[str], str]] = [(root, list(argv), "apprentice")]
    leaves, problems = [], []
    while todo:
        command, args, path = todo.pop()
        if not hasattr(command, "list_commands"):
            leaves.append((command, args))
            continue
        options = _options(command, ctx)
        while args and args[0].startswith("-"):
            if args[0] not in options:
                problems.append(f"{path}: no option {args[0]}")
            args = args[1:]
        if not args or args[0] == "...":  # `apprentice ...`: any command
            continue
        names = command.list_commands(ctx)
        if args[0] in names:
            todo.append((command.get_command(ctx, args[0]), args[1:], f"{path} {args[0]}"))
        elif path == "apprentice bench":  # `bench SUITE ...` is `bench run SUITE ...`
            todo.append((command.get_command(ctx, "run"), args, f"{path} run"))
        elif PLACEHOLDER.fullmatch(args[0]):
            todo += [(command.get_command(ctx, n), args[1:], f"{path} {n}") for n in names]
        else:
            problems.append(f"{path} has no verb {args[0]!r} (it has {', '.join(names)})")
    return problems, leaves


@functools.cache
def _cli() -> tuple[Any, Any]:
    """The ``apprentice`` click command and a context to look its sub-commands up in."""
    from apprentice.cli import app

    root = typer.main.get_command(app)
    return root, root.make_context("apprentice", [], resilient_parsing=True)


def test_the_check_catches_what_it_should() -> None:
    assert resolve(("train", "bcc"))[0] and resolve(("bench", "--fast"))[0]
    problems, leaves = resolve(("train", "bc", "CartPole-v1", "--stepz", "--steps=5"))
    assert not problems and _problems(*leaves[0], _cli()[1]) == [
        "no option --stepz",
        "no option --steps",
    ]
    assert _problems(*resolve(("eval", "a", "b", "c"))[1][0], _cli()[1]) == [
        "3 arguments, it takes 2"
    ]
    problems, leaves = resolve(("train", "ALGO", "--steps", "5"))  # gail takes it, bc does not
    assert len(leaves) > 10 and any(not _problems(c, a, _cli()[1]) for c, a in leaves)
    assert resolve(("bench", "classic-imitation", "--quick"))[1][0][0].name == "run"
    ((command, args),) = resolve(
        ("expert", "train", "CartPole-v1", "--out", "x", "--steps", "many")
    )[1]
    with pytest.raises(Exception, match="integer"):  # typer checks the types
        command.make_context(command.name, args)


def test_commands_were_found() -> None:
    assert len([s for s in SHOWN if s.complete]) > 80, "the shell blocks' commands went missing"
    assert any(s.argv[:2] == ("train", "ALGO") for s in SHOWN), "inline commands went missing"


@pytest.mark.parametrize("shown", SHOWN, ids=str)
def test_shown_commands_name_real_verbs_and_options(shown: Shown) -> None:
    problems, leaves = resolve(shown.argv)
    assert not problems, f"{shown}: {'; '.join(problems)}"
    if not leaves:
        return
    found = [_problems(command, args, _cli()[1]) for command, args in leaves]
    assert any(not p for p in found), f"{shown}: {'; '.join(found[0])}"
    if shown.complete and len(leaves) == 1 and "--help" not in shown.argv:
        command, args = leaves[0]
        try:  # types, choices and required options, as the CLI would parse them
            command.make_context(command.name, list(args))
        except Exception as exc:
            pytest.fail(f"{shown}: {type(exc).__name__}: {exc}")


# -- (a) the site, last: its build ran beside the tests above -------------------------------


def test_the_site_builds_strictly(site_build: SiteBuild) -> None:
    if site_build.process is None:
        site_build.start()
    assert site_build.process is not None
    code = site_build.process.wait(timeout=180)
    assert code == 0, f"mkdocs build --strict failed:\n{site_build.log.read_text()}"
    site = site_build.site
    reference = (site / "reference" / "rl" / "index.html").read_text()
    assert 'id="apprentice.rl.ppo.PPO"' in reference, "the RL reference lost its classes"
    assert ":class:`" not in reference and ":func:`" not in reference, "Sphinx roles left as text"
    facade = (site / "reference" / "apprentice" / "index.html").read_text()
    assert 'id="apprentice.load_policy"' in facade
    benchmark = (site / "benchmarks" / "continuous-control" / "index.html").read_text()
    assert "{{ record(" not in benchmark and "Every cell" in benchmark, "a record was not included"
    assert (site / "records" / "imitation-mujoco" / "curves.png").is_file()
