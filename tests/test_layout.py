"""The house's shape: imports run one way, files and functions stay readable.

Read from the source (ast), not by importing it: every import of a project module counts,
lazy ones inside functions too (a lazy import that closes a circle is still a circle),
except those under ``if TYPE_CHECKING:``, which never run.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.offline

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("planner", "gcs", "sitl", "logs", "mavio", "mintraj", "campaign")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _type_checking_only(tree: ast.Module) -> set[int]:
    """ids of the import nodes under ``if TYPE_CHECKING:``."""
    out: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            out |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return out


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The project module ``name`` is, or is in (a class or function imported from it)."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def imports(module: str, modules: dict[str, Path]) -> set[str]:
    path = modules[module]
    tree = ast.parse(path.read_text())
    skip = _type_checking_only(tree)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            names = [f"{base}.{alias.name}" for alias in node.names] + [base]
        else:
            continue
        found |= {m for n in names if (m := _resolve(n, modules)) is not None and m != module}
    return found


def import_cycles() -> list[list[str]]:
    """Strongly connected groups of more than one module (Tarjan)."""
    modules = _modules()
    graph = {m: imports(m, modules) for m in modules}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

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
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                cycles.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def test_the_scan_sees_a_lazy_circle(tmp_path, monkeypatch):
    pkg = tmp_path / "gcs"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    # a -> b at the top, b -> a lazily: a circle; a -> c for type checking only: none
    (pkg / "a.py").write_text("from typing import TYPE_CHECKING\nfrom gcs.b import f\n"
                              "if TYPE_CHECKING:\n    from gcs.c import h\n")
    (pkg / "b.py").write_text("def f():\n    from gcs.a import g\n")
    (pkg / "c.py").write_text("from gcs import a\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    monkeypatch.setattr(sys.modules[__name__], "PACKAGES", ("gcs",))
    assert import_cycles() == [["gcs.a", "gcs.b"]]


def test_no_module_imports_itself_back():
    assert import_cycles() == []


# ---- files small enough to read in one sitting --------------------------------------------

SIZED = ("gcs", "sitl", "mavio", "logs", "mintraj")
FILE_LINES = 450      # issue 21's "about 450"
FUNCTION_LINES = 80
# The files over FILE_LINES when it was set, each held to its size then: one class of
# one job each (a backend's steps, the recorder's channels), a few lines over, not split
# for them. Growing fails; an entry whose file has come under FILE_LINES is to be dropped.
LONG_FILES = {
    "gcs/mavsdk_backend.py": 453,
    "gcs/pymavlink_backend.py": 451,
    "logs/recorder.py": 459,
}


def oversized(roots: tuple[str, ...] = SIZED) -> list[str]:
    """Files over FILE_LINES lines (or over their LONG_FILES size) and functions over
    FUNCTION_LINES, "path: what"."""
    out = []
    for root in roots:
        for path in sorted((ROOT / root).rglob("*.py")):
            source = path.read_text()
            rel = path.relative_to(ROOT).as_posix()
            lines = len(source.splitlines())
            allowed = LONG_FILES.get(rel, FILE_LINES)
            if lines > allowed:
                out.append(f"{rel}: {lines} lines" + (f" (held to {allowed})"
                                                      if rel in LONG_FILES else ""))
            for node in ast.walk(ast.parse(source)):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    length = (node.end_lineno or node.lineno) - node.lineno + 1
                    if length > FUNCTION_LINES:
                        out.append(f"{rel}: {node.name}() {length} lines")
    return out


def test_files_and_functions_stay_readable():
    found = oversized()
    assert not found, "too long to read in one sitting:\n" + "\n".join(found)


def test_every_long_file_allowed_is_still_over_the_limit():
    sizes = {rel: len((ROOT / rel).read_text().splitlines()) for rel in LONG_FILES}
    stale = {rel: n for rel, n in sizes.items() if n <= FILE_LINES}
    assert not stale, f"under {FILE_LINES} lines now, drop from LONG_FILES: {stale}"


def test_the_size_check_holds_a_long_file_to_its_size(tmp_path, monkeypatch):
    (tmp_path / "gcs").mkdir()
    where = "/".join(("gcs", "big.py"))  # files of the sample, not of the repository
    other = "/".join(("gcs", "other.py"))
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    monkeypatch.setattr(sys.modules[__name__], "LONG_FILES", {where: FILE_LINES + 3})
    for rel, lines in ((where, FILE_LINES + 3), (other, FILE_LINES)):
        (tmp_path / rel).write_text("x = 1\n" * lines)
    assert oversized(("gcs",)) == []
    (tmp_path / where).write_text("x = 1\n" * (FILE_LINES + 4))
    (tmp_path / other).write_text("x = 1\n" * (FILE_LINES + 1))
    assert oversized(("gcs",)) == [f"{where}: {FILE_LINES + 4} lines (held to {FILE_LINES + 3})",
                                   f"{other}: {FILE_LINES + 1} lines"]


def test_the_size_check_sees_a_long_function(tmp_path, monkeypatch):
    (tmp_path / "gcs").mkdir()
    body = "".join(f"    x{i} = {i}\n" for i in range(FUNCTION_LINES))
    (tmp_path / "gcs" / "long.py").write_text("def long():\n" + body)
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    where = "/".join(("gcs", "long.py"))  # a file of the sample, not of the repository
    assert oversized(("gcs",)) == [f"{where}: long() {FUNCTION_LINES + 1} lines"]
