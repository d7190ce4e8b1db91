"""The trajectory library: built on a real embedded Dask cluster from a grid, queried for
the nearest plan (by displacement), or a warm solve from it when none is near enough."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from planner.plan import load_plan
from tests.campaign.conftest import campaign_file, hop, run_mintraj

pytestmark = pytest.mark.offline


@pytest.mark.timeout(900)
def test_build_then_query_the_nearest_plan_or_a_warm_solve_from_it(tmp_path: Path) -> None:
    grid = campaign_file(tmp_path, plans=hop("lib", "[[12.0, 0.0, 0.0], [0.0, 12.0, 0.0]]"))
    lib = tmp_path / "lib"
    built = run_mintraj("library", "build", str(grid), "--out", str(lib), "--workers", "2")
    assert built.returncode == 0, built.stderr[-3000:]
    index = json.loads((lib / "library.json").read_text())
    assert len(index["entries"]) == 2 and "displacement" in index["metric"]
    # Somewhere else, the same hop north, 0.2 m longer: the stored plan is the answer.
    near = run_mintraj("library", "query", str(lib), "--start", "100,50,-8",
                       "--goal", "112.2,50,-8", "--out", str(tmp_path / "near.json"))
    assert near.returncode == 0, near.stderr
    assert near.stdout.startswith("stored plan lib[+12n+0e+0d,brisk]")
    stored = next(e for e in index["entries"] if e["name"] == "lib[+12n+0e+0d,brisk]")
    assert (tmp_path / "near.json").read_text() == (lib / stored["file"]).read_text()
    # 2 m further east than the east hop: solved, warm from it.
    far = run_mintraj("library", "query", str(lib), "--start", "0,0,-5", "--goal", "0,14,-5",
                      "--out", str(tmp_path / "far.json"))
    assert far.returncode == 0, far.stderr
    assert "solved warm from lib[+0n+12e+0d,brisk]" in far.stdout, far.stdout
    plan = load_plan(tmp_path / "far.json")
    end = plan.position_ned_m(plan.tf_s)[0]
    assert abs(end[1] - 14.0) < 1e-3 and plan.tf_s > stored["tf_s"]
    # Bad input: one line, exit 2.
    bad = run_mintraj("library", "query", str(lib), "--start", "0,0", "--goal", "1,2,3")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "--start" in bad.stderr
