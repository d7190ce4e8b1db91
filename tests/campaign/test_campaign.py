"""A campaign on a real embedded Dask cluster (2 process workers), real solves, real
lockstep flights, a real parquet table read back."""

from __future__ import annotations

import json
import time
from collections import defaultdict
from pathlib import Path

import pytest

from tests.campaign.conftest import campaign_file, hop, rows, run_mintraj

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=8)]

SAME_M = 1e-3


@pytest.mark.timeout(900)
def test_two_workers_fly_3_plans_x_4_seeds_x_2_gust_levels_and_a_rerun_skips_them(
        tmp_path: Path) -> None:
    path = campaign_file(tmp_path, plans=hop(
        "hops", "[[6.0, 0.0, 0.0], [0.0, 6.0, 0.0], [-6.0, 0.0, 0.0]]"), seeds=4,
        gusts="[0.0, 2.0]")
    out = tmp_path / "out"
    done = run_mintraj("campaign", str(path), "--out", str(out), "--workers", "2")
    assert done.returncode == 0, done.stderr[-3000:]
    table = rows(out)
    assert len(table) == 3 * 4 * 2 and len({r["run_id"] for r in table}) == len(table)
    assert all(r["status"] == "ok" and r["completed"] and not r["aborted"] for r in table), \
        [r["status"] for r in table if r["status"] != "ok"]
    assert len({r["worker"] for r in table}) == 2  # both workers flew
    assert len({r["plan_id"] for r in table}) == 3
    for r in table:
        folder = out / "runs" / r["run_id"]
        for name in ("plan.json", "flight.mcap", "metrics.json", "report.md", "run.json"):
            assert (folder / name).stat().st_size > 0, (r["run_id"], name)
        metrics = json.loads((folder / "metrics.json").read_text())
        assert abs(metrics["rms_position_error_m"] - r["rms_error_m"]) < 1e-12
        assert r["tf_s"] > 0 and r["solve_time_s"] > 0 and r["wall_time_s"] > 0
    # In calm air the seed changes nothing: the four flights of a plan agree to 1 mm,
    # whichever worker flew them, whatever else ran beside them. Gusts do differ.
    calm: dict[str, list[float]] = defaultdict(list)
    gusty: dict[str, list[float]] = defaultdict(list)
    for r in table:
        (calm if r["gust_m_s"] == 0 else gusty)[r["plan_id"]].append(r["rms_error_m"])
    for values in calm.values():
        assert max(values) - min(values) <= SAME_M, values
    assert any(max(v) - min(v) > SAME_M for v in gusty.values())
    summary = (out / "summary.md").read_text()
    assert "24 runs: 24 ok, 0 failed" in summary and "errors.png" in summary
    assert (out / "errors.png").stat().st_size > 0 and (out / "tf_grid.png").exists()
    assert "Dask" in done.stderr and "runs done" in done.stderr
    # Again: nothing to do, nothing rewritten.
    before = {r["run_id"]: r["finished_unix_s"] for r in table}
    started = time.monotonic()
    again = run_mintraj("campaign", str(path), "--out", str(out), "--workers", "2")
    assert again.returncode == 0, again.stderr[-2000:]
    assert "24 of 24 runs already" in again.stderr
    assert time.monotonic() - started < 60
    assert {r["run_id"]: r["finished_unix_s"] for r in rows(out)} == before
