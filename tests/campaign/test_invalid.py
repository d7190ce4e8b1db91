"""A campaign does not fly a plan whose validation verdict is invalid: its runs' status is
``invalid: <the verdict's line>``, apart from a solve that did not converge, and no
flight process starts for them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.campaign.conftest import campaign_file, rows, run_mintraj

pytestmark = pytest.mark.offline

# Solved (IPOPT converges in about 20 iterations), but on 2 elements without dense bound
# rows (and no bound exchange to add them) its acceleration exceeds 0.8 m/s^2 by about
# 9 % between the nodes.
COARSE = """
[[plans]]
name = "coarse"
model = "point-mass"
start_ned_m = [0.0, 0.0, -5.0]
displacements_ned_m = [[12.0, 0.0, 0.0]]
limits = ["brisk"]
method = { segments = 2, degree = 5, dense_points = 0, exchange_rounds = 0 }
"""


@pytest.mark.timeout(300)
def test_an_invalid_plan_is_solved_judged_and_never_flown(tmp_path: Path) -> None:
    path = campaign_file(tmp_path, plans=COARSE, seeds=2)
    out = tmp_path / "out"
    done = run_mintraj("campaign", str(path), "--out", str(out), "--workers", "1")
    assert done.returncode == 1, done.stderr[-3000:]  # runs that failed: exit 1
    table = rows(out)
    assert len(table) == 2
    for row in table:
        assert row["status"].startswith("invalid: INVALID (dense): dense: a exceeded by "), \
            row["status"]
        assert row["completed"] is None and row["rms_error_m"] is None  # not flown
        run_dir = out / "runs" / row["run_id"]
        assert sorted(p.name for p in run_dir.iterdir()) == ["plan.json", "run.json"]
        verdict = json.loads((run_dir / "plan.json").read_text())["validation"]["verdict"]
        assert not verdict["valid"] and verdict["failed"] == ["dense"]
        assert row["status"] == f"invalid: {verdict['line']}"
    assert "invalid: INVALID (dense)" in (out / "summary.md").read_text()
    # not a solved plan a rerun would fly: it is solved (and judged) again
    assert not (out / "plans" / f"{table[0]['plan_id']}.json").exists()
