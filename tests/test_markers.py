"""Each test module says whether it is offline or real-time (tests/conftest.py), by marker."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.conftest import KINDS, unclassified

pytestmark = pytest.mark.offline

TESTS = Path(__file__).resolve().parent


def _module_marks(path: Path) -> dict[str, list[str]]:
    """A module's ``pytestmark`` (one mark or a list of them): name -> keyword names."""
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "pytestmark" for t in node.targets):
            values = node.value.elts if isinstance(node.value, ast.List) else [node.value]
            marks = {}
            for value in values:
                call = value if isinstance(value, ast.Call) else None
                name = ast.unparse(call.func if call else value).removeprefix("pytest.mark.")
                marks[name] = [str(k.arg) for k in call.keywords] if call else []
            return marks
    return {}


def test_every_test_module_is_offline_or_realtime_not_both():
    wrong = {}
    for path in sorted(TESTS.rglob("test_*.py")):
        kinds = [m for m in _module_marks(path) if m in KINDS]
        if len(kinds) != 1:
            wrong[path.relative_to(TESTS).as_posix()] = kinds
    assert not wrong, f"each needs pytestmark with exactly one of {KINDS}: {wrong}"


def test_only_offline_modules_are_slow_and_each_slow_one_has_a_rank():
    for path in sorted(TESTS.rglob("test_*.py")):
        marks = _module_marks(path)
        if "slow" in marks:
            assert "offline" in marks and marks["slow"] == ["rank"], (path, marks)


class _Item:
    def __init__(self, nodeid: str, *marks: str) -> None:
        self.nodeid = nodeid
        self._marks = {m: getattr(pytest.mark, m).mark for m in marks}

    def get_closest_marker(self, name: str) -> pytest.Mark | None:
        return self._marks.get(name)


def test_the_collection_names_a_test_of_neither_kind_or_of_both():
    items = [_Item("a.py::ok", "offline"), _Item("b.py::ok", "realtime", "timeout"),
             _Item("c.py::none", "slow"), _Item("d.py::both", "offline", "realtime")]
    assert unclassified(items) == ["c.py::none: neither", "d.py::both: offline and realtime"]  # type: ignore[arg-type]
