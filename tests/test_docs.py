"""The front door and the pages behind it: README under 10 KB, every link resolves, no
comment sends a reader to a file the repository does not have."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.offline

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
# where a comment or docstring may name a file: the project's own top-level folders
CITED = re.compile(r"(?<![\w/.])((?:docs|tests|bench|planner|gcs|sitl|logs|mavio|mintraj|campaign|"
                   r"examples|reference|shared)/[\w./*-]+\.(?:md|py|toml|json))")
# the planner's files are another engineer's room (issue 19) and are checked there
NOT_MINE = ("planner/", "tests/planner/", "bench/planner_", "bench/refine_bench.py",
            "bench/rockit_peer.py", "tests/test_rockit_peer.py")


def test_the_readme_is_a_front_door_under_10_kb():
    assert (ROOT / "README.md").stat().st_size < 10 * 1024


def broken_links(page: Path) -> list[str]:
    """The link targets of ``page`` that name no file (web addresses and anchors aside)."""
    return [target for target in LINK.findall(page.read_text())
            if not re.match(r"[a-z]+:|#", target)
            and not (page.parent / target.split("#", 1)[0]).exists()]


def test_every_link_of_the_readme_and_the_docs_resolves():
    assert len(PAGES) > 5
    broken = [f"{page.relative_to(ROOT)}: {t}" for page in PAGES for t in broken_links(page)]
    assert not broken, "links to nothing:\n" + "\n".join(broken)


def test_a_broken_link_is_found(tmp_path):
    page = tmp_path / "page.md"
    (tmp_path / "real.md").write_text("")
    page.write_text("[there](no-such.md) [web](https://example.org) [here](#top) "
                    "[real](real.md#part)")
    assert broken_links(page) == ["no-such.md"]


def cited_but_missing(path: Path) -> list[str]:
    text = path.read_text()
    out = []
    for cited in CITED.findall(text):
        exists = any(ROOT.glob(cited)) if "*" in cited else (ROOT / cited).exists()
        if not exists:
            out.append(f"{path.relative_to(ROOT)}: {cited}")
    return out


def test_no_comment_cites_a_file_the_repository_does_not_have():
    files = [p for pattern in ("**/*.py", "Makefile", "*.toml") for p in ROOT.glob(pattern)
             if ".venv" not in p.parts and not p.relative_to(ROOT).as_posix().startswith(NOT_MINE)]
    missing = [m for p in files for m in cited_but_missing(p)]
    assert not missing, "cited, not in the repository:\n" + "\n".join(missing)
