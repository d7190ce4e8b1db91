"""`mintraj`'s sub-commands: every one in the README's table and in docs/cli.md's, no
other; the benchmarks are not one (``make bench`` runs them from a checkout)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from mintraj.cli import build_parser, main

pytestmark = pytest.mark.offline

ROOT = Path(__file__).resolve().parents[2]


def commands() -> set[str]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return set(sub.choices)


def documented(page: Path) -> set[str]:
    """The sub-commands a page's command table names (rows that open with `mintraj X`)."""
    return set(re.findall(r"^\| `mintraj ([a-z][a-z-]*)", page.read_text(), re.M))


@pytest.mark.parametrize("page", ["README.md", "docs/cli.md"])
def test_the_command_tables_name_every_command_and_no_other(page):
    assert documented(ROOT / page) == commands()


def test_bench_is_not_a_command(capsys):
    assert "bench" not in commands()
    with pytest.raises(SystemExit) as exit_:
        main(["bench"])
    assert exit_.value.code == 2
    assert "invalid choice: 'bench'" in capsys.readouterr().err
