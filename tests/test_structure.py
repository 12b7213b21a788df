"""The code's shape, read with ``ast`` (nothing imported or run): packages on floors that
import only downward, no import cycle between two packages or two files of the package or
the drivers, and no function longer than a reader can hold.

Every import counts, lazy ones inside functions and ``TYPE_CHECKING`` ones too: a cycle
that only works because one side imports late is still two files that each need the other.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("gnss_ins", "drivers")
MAX_FUNCTION_LINES = 120

# The house (README "Layout"): each package or top-level module imports only from its own
# floor or a lower one. A new package must be given a floor here.
FLOORS: dict[int, tuple[str, ...]] = {
    1: (
        "gnss_ins",
        "gnss_ins.conventions",
        "gnss_ins.errors",
        "gnss_ins.limits",
        "gnss_ins.series",
        "gnss_ins.recording",
        "gnss_ins.geo",
        "gnss_ins.geomag",
        "gnss_ins.hac",
        "gnss_ins.fixes",
        "gnss_ins.gaps",
        "gnss_ins.outage",
        "gnss_ins.glitches",
        "gnss_ins.heap",
        "gnss_ins.plausible",
        "gnss_ins.progress",
    ),
    2: ("gnss_ins.config", "gnss_ins.io", "gnss_ins.eval", "gnss_ins.stationary"),
    3: ("gnss_ins.calib", "gnss_ins.allan", "gnss_ins.sim", "drivers"),
    4: ("gnss_ins.factors", "gnss_ins.baseline"),
    5: ("gnss_ins.smoother",),
    6: ("gnss_ins.report",),
    7: ("gnss_ins.runs", "gnss_ins.study", "gnss_ins.tune"),
    8: ("gnss_ins.commands", "gnss_ins.cli", "drivers.cli"),
}


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(p.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


def _imports(name: str, path: Path, known: set[str]) -> Iterator[str]:
    """The package's own modules that ``name`` imports (a name imported from a package is
    the submodule when there is one, else the package)."""
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = name.split(".")[: len(name.split(".")) - node.level + (1 if is_pkg else 0)]
                base = ".".join([*up, base] if base else up)
            targets = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names
            ]
        else:
            continue
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name and not name.startswith(t + "."):  # not a package of its own
                yield t


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def _floor_of(module: str) -> tuple[str, int] | None:
    """The floor's entry (the longest one naming the module or a package of it) and floor."""
    best: tuple[str, int] | None = None
    for floor, names in FLOORS.items():
        for n in names:
            if (module == n or module.startswith(n + ".")) and (
                best is None or len(n) > len(best[0])
            ):
                best = (n, floor)
    return best


def _upward(graph: dict[str, set[str]]) -> list[str]:
    """Imports from a lower floor to a higher one, and modules on no floor."""
    out = []
    for m, targets in sorted(graph.items()):
        here = _floor_of(m)
        if here is None:
            out.append(f"{m}: on no floor (give its package one in FLOORS)")
            continue
        for t in sorted(targets):
            there = _floor_of(t)
            if there is not None and there[1] > here[1]:
                out.append(f"{m} (floor {here[1]}) imports {t} (floor {there[1]})")
    return out


def _package_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The floors' entries (packages, top-level modules) and which others each imports."""
    out: dict[str, set[str]] = {}
    for m, targets in graph.items():
        a = (_floor_of(m) or (m, 0))[0]
        out.setdefault(a, set())
        for t in targets:
            b = (_floor_of(t) or (t, 0))[0]
            if b != a:
                out[a].add(b)
                out.setdefault(b, set())
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: set(_imports(m, p, set(mods))) for m, p in mods.items()}


def test_every_import_points_down_a_floor() -> None:
    assert _upward(_graph()) == []


def test_the_floor_check_finds_an_upward_import() -> None:
    graph = {"gnss_ins.io.load": {"gnss_ins.smoother.solve", "gnss_ins.errors"}, "x.y": set()}
    assert _upward(graph) == [
        "gnss_ins.io.load (floor 2) imports gnss_ins.smoother.solve (floor 5)",
        "x.y: on no floor (give its package one in FLOORS)",
    ]
    assert _floor_of("drivers.cli") == ("drivers.cli", 8)
    assert _floor_of("drivers.recorder") == ("drivers", 3)


def test_no_import_cycle_between_packages() -> None:
    assert _cycles(_package_graph(_graph())) == []


def test_every_package_is_in_the_readme_layout() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    layout = readme[readme.index("## Layout") :].split("\n## ", 1)[0]
    for names in FLOORS.values():
        for n in names:
            shown = n.replace(".", "/")
            short = shown.rpartition("/")[2]
            assert f"{shown}/" in layout or f"{short}.py" in layout or n == "gnss_ins", n


def test_no_import_cycle_between_files() -> None:
    assert _cycles(_graph()) == []


def test_the_cycle_finder_finds_one() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_function_is_longer_than_a_reader_can_hold() -> None:
    long = []
    for p in _modules().values():
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = (node.end_lineno or node.lineno) - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert long == []
