"""The layers of ``src/apprentice`` and the rule of which may import which (README, Development).

Base modules know no algorithm; foundations (envs, data, nn, rewards) know no algorithm either;
algorithms (rl, experts, eval, il, irl) know no run, CLI or benchmark; the run layer composes
them; the CLI and the package's facade sit on top. Within a layer, only the imports listed in
``SIDEWAYS`` are allowed. Imports under ``if TYPE_CHECKING:`` are annotations, not dependencies,
and are not counted.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "apprentice"

LAYERS: dict[str, int] = {
    **dict.fromkeys(("errors", "_fs", "saved", "spaces", "progress", "runlog"), 0),
    **dict.fromkeys(("config", "registry"), 0),
    **dict.fromkeys(("envs", "nn", "data", "rewards"), 1),
    **dict.fromkeys(("rl", "experts", "eval", "il", "irl"), 2),
    **dict.fromkeys(("runs", "bench"), 3),
    **dict.fromkeys(("cli", "__init__", "__main__"), 4),
}
"""Package (or top-level module) -> layer; a module imports from its layer and those below."""
SIDEWAYS: dict[str, set[str]] = {
    "envs": {"nn"},  # a saved policy can play a team of the pursuit game
    "nn": set(),
    "data": {"envs"},
    "rewards": {"nn", "data"},
    "rl": set(),
    "experts": {"rl"},
    "eval": {"rl"},
    "il": {"rl"},
    "irl": {"rl", "il"},
}
"""Imports allowed within a layer (base modules may import each other, runs and the CLI too)."""


def _package(path: Path) -> str:
    parts = path.relative_to(SRC).parts
    return parts[0] if len(parts) > 1 else path.stem


def _imports(tree: ast.Module) -> list[tuple[int, str]]:
    """``(line, package)`` of each ``apprentice.*`` import, type-checking blocks skipped."""
    out: list[tuple[int, str]] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name.split(".")[1]) for a in node.names if _ours(a.name))
        elif isinstance(node, ast.ImportFrom) and node.module and _ours(node.module):
            parts = node.module.split(".")
            if len(parts) > 1:
                out.append((node.lineno, parts[1]))
            else:  # from apprentice import registry, __version__
                out.extend(
                    (node.lineno, a.name if a.name in LAYERS else "__init__") for a in node.names
                )
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return out


def _ours(module: str) -> bool:
    return module == "apprentice" or module.startswith("apprentice.")


def _allowed(source: str, target: str) -> bool:
    if source == target:
        return True
    low, high = LAYERS[target], LAYERS[source]
    if low < high:
        return True
    if low > high:
        return False
    return source not in SIDEWAYS or target in SIDEWAYS[source]


def test_every_package_has_a_layer() -> None:
    found = {_package(p) for p in SRC.rglob("*.py")}
    assert found <= set(LAYERS), f"give these a layer: {sorted(found - set(LAYERS))}"


def test_imports_point_down_the_layers() -> None:
    wrong = []
    for path in sorted(SRC.rglob("*.py")):
        source = _package(path)
        for line, target in _imports(ast.parse(path.read_text())):
            if not _allowed(source, target):
                wrong.append(f"{path.relative_to(SRC)}:{line} imports apprentice.{target}")
    assert not wrong, "imports that run up or sideways through the layers:\n" + "\n".join(wrong)


def test_the_rule_catches_what_it_forbids() -> None:
    assert not _allowed("il", "irl") and not _allowed("rl", "il") and not _allowed("rl", "eval")
    assert not _allowed("irl", "runs") and not _allowed("data", "rl") and not _allowed("nn", "data")
    assert _allowed("irl", "il") and _allowed("runs", "irl") and _allowed("cli", "runs")
    tree = ast.parse(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from apprentice.rl import X\n"
        "import apprentice.runs\nfrom apprentice import registry\n"
    )
    assert _imports(tree) == [(4, "runs"), (5, "registry")]


@pytest.mark.parametrize(
    ("package", "never"),
    [
        ("apprentice.rl", ("apprentice.il", "apprentice.irl", "apprentice.runs", "apprentice.cli")),
        ("apprentice.il", ("apprentice.irl", "apprentice.runs", "apprentice.cli")),
        ("apprentice.irl", ("apprentice.runs", "apprentice.cli")),
        ("apprentice.cli", ("torch", "apprentice.runs", "apprentice.il", "apprentice.rl")),
    ],
)
def test_importing_a_package_loads_nothing_above_it(package: str, never: tuple[str, ...]) -> None:
    code = (
        f"import sys, {package}\n"
        f"print(sorted({{m.split('.')[0] if m == 'torch' else m for m in sys.modules}}"
        f" & set({never!r})))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", f"importing {package} loaded {out.stdout.strip()}"


def _module(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _module_graph() -> dict[str, set[str]]:
    """Module -> the modules of ours it imports, annotations included (a package's own children
    and parents left out: a package importing what it holds is no circle)."""
    modules = {_module(p): p for p in SRC.rglob("*.py")}

    def resolve(name: str) -> str:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name

    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found.update(resolve(a.name) for a in node.names if _ours(a.name))
            elif isinstance(node, ast.ImportFrom) and node.module and _ours(node.module):
                for a in node.names:
                    full = f"{node.module}.{a.name}"
                    found.add(full if full in modules else resolve(node.module))
        graph[name] = {
            m
            for m in found
            if m and m != name and not name.startswith(m + ".") and not m.startswith(name + ".")
        }
    return graph


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_two_modules_import_each_other() -> None:
    circles = _circles(_module_graph())
    assert not circles, "modules that import each other (type-checking imports too):\n" + "\n".join(
        " <-> ".join(c) for c in circles
    )


def test_the_circle_finder_finds_a_circle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _circles(graph) == [["a", "b", "c"]]
