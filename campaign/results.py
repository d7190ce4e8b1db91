"""A campaign's output folder: one folder per run, the solved plans, results.parquet.

    OUT/runs/RUN_ID/      plan.json, flight.mcap, metrics.json, report.md, plots, run.json
    OUT/plans/PLAN_ID.json  a solved plan (reused by a rerun; the plan file itself)
    OUT/results.parquet   one row per run, rewritten as runs finish

Nothing half-written is ever read as complete: a run's folder is written under a
temporary name and renamed into place, and only then does its row go into the table,
which is itself written to a temporary file and renamed over the old one (a rename is
atomic on one file system). A folder without a row is not a result; leftovers of an
interrupted write are removed when the folder is opened again. Rows are keyed by run_id:
a run that comes back twice (a task retried after its worker died) replaces its row.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from campaign.config import RunSpec

TABLE = "results.parquet"
SCHEMA = pa.schema([
    ("run_id", pa.string()), ("status", pa.string()),
    ("plan_id", pa.string()), ("plan_name", pa.string()), ("plan_group", pa.string()),
    ("example", pa.string()), ("displacement_north_m", pa.float64()),
    ("displacement_east_m", pa.float64()), ("displacement_down_m", pa.float64()),
    ("limits", pa.string()), ("vehicle", pa.string()), ("autopilot", pa.string()),
    ("backend", pa.string()), ("wind_m_s", pa.float64()), ("gust_m_s", pa.float64()),
    ("seed", pa.int64()), ("link_faults", pa.string()), ("pacing", pa.string()),
    ("tf_s", pa.float64()), ("solve_time_s", pa.float64()),
    ("plan_iterations", pa.int64()), ("rms_error_m", pa.float64()),
    ("max_error_m", pa.float64()), ("completed", pa.bool_()), ("aborted", pa.bool_()),
    ("failsafe", pa.bool_()), ("reason", pa.string()), ("wall_time_s", pa.float64()),
    ("flight_wall_s", pa.float64()), ("worker", pa.string()),
    ("finished_unix_s", pa.float64()),
])


def _finite(value: Any) -> float | None:
    if value is None:
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def make_row(run: RunSpec, outcome: dict[str, Any], solved: dict[str, Any]) -> dict[str, Any]:
    """The results row of one run from its task's outcome and its plan's."""
    p, f = run.plan, run.flight
    d = p.displacement_ned_m or (None, None, None)
    started, ended = outcome.get("started_unix_s"), outcome.get("ended_unix_s")
    return {
        "run_id": run.run_id, "status": str(outcome.get("status", "failed: no result")),
        "plan_id": p.plan_id, "plan_name": p.name, "plan_group": p.group,
        "example": p.example, "displacement_north_m": d[0], "displacement_east_m": d[1],
        "displacement_down_m": d[2], "limits": p.limits, "vehicle": f.vehicle,
        "autopilot": f.autopilot, "backend": f.backend, "wind_m_s": f.wind_m_s,
        "gust_m_s": f.gust_m_s, "seed": f.seed, "link_faults": f.faults.name,
        "pacing": f.pacing, "tf_s": _finite(solved.get("tf_s")),
        "solve_time_s": _finite(solved.get("solve_time_s")),
        "plan_iterations": solved.get("iterations"),
        "rms_error_m": _finite(outcome.get("rms_position_error_m")),
        "max_error_m": _finite(outcome.get("max_position_error_m")),
        "completed": outcome.get("completed"), "aborted": outcome.get("aborted"),
        "failsafe": outcome.get("failsafe"), "reason": outcome.get("reason"),
        "wall_time_s": None if started is None or ended is None else float(ended - started),
        "flight_wall_s": _finite(outcome.get("flight_wall_s")),
        "worker": outcome.get("worker"), "finished_unix_s": _finite(ended),
    }


class ResultStore:
    """The output folder of one campaign (see above)."""

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self.runs_dir = self.out / "runs"
        self.plans_dir = self.out / "plans"
        for d in (self.runs_dir, self.plans_dir):
            d.mkdir(parents=True, exist_ok=True)
        self._clean_leftovers()
        self.rows: dict[str, dict[str, Any]] = {}
        table = self.out / TABLE
        if table.exists():
            for row in pq.read_table(table).to_pylist():
                self.rows[row["run_id"]] = row

    def _clean_leftovers(self) -> None:
        for d in (self.out, self.runs_dir, self.plans_dir):
            for p in d.iterdir():
                if p.name.startswith(".tmp-"):
                    if p.is_dir():
                        shutil.rmtree(p, ignore_errors=True)
                    else:
                        p.unlink(missing_ok=True)

    # ---- what exists ----------------------------------------------------------------
    def finished(self, run_id: str, rerun_failed: bool) -> bool:
        row = self.rows.get(run_id)
        if row is None or not (self.runs_dir / run_id).is_dir():
            return False
        return row["status"] == "ok" or not rerun_failed

    def solved_plan(self, plan_id: str) -> dict[str, Any] | None:
        """A plan solved by an earlier run of this campaign (its task outcome), if any."""
        path = self.plans_dir / f"{plan_id}.outcome.json"
        if not path.exists():
            return None
        outcome: dict[str, Any] = json.loads(path.read_text())
        plan_file = self.plans_dir / f"{plan_id}.json"
        if outcome.get("status") != "ok" or not plan_file.exists():
            return None
        outcome["plan_json"] = plan_file.read_text()
        return outcome

    # ---- writing ---------------------------------------------------------------------
    def _atomic_text(self, path: Path, text: str) -> None:
        tmp = path.parent / f".tmp-{path.name}"
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)

    def put_plan(self, plan_id: str, outcome: dict[str, Any]) -> None:
        if outcome.get("status") == "ok" and outcome.get("plan_json"):
            self._atomic_text(self.plans_dir / f"{plan_id}.json", outcome["plan_json"])
        meta = {k: v for k, v in outcome.items() if k != "plan_json"}
        self._atomic_text(self.plans_dir / f"{plan_id}.outcome.json",
                          json.dumps(meta, default=str, indent=1))

    def put_run(self, run: RunSpec, outcome: dict[str, Any], solved: dict[str, Any]
                ) -> dict[str, Any]:
        """The run's folder, then its row; returns the row."""
        row = make_row(run, outcome, solved)
        tmp = self.runs_dir / f".tmp-{run.run_id}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        files: dict[str, bytes] = dict(outcome.get("files") or {})
        if "plan.json" not in files and solved.get("plan_json"):
            files["plan.json"] = solved["plan_json"].encode()
        for name, data in files.items():
            (tmp / Path(name).name).write_bytes(data)
        (tmp / "run.json").write_text(json.dumps(
            {"row": row, "run": run.to_dict(),
             "outcome": {k: v for k, v in outcome.items() if k != "files"}},
            indent=1, default=str))
        final = self.runs_dir / run.run_id
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
        self.rows[run.run_id] = row
        self.flush()
        return row

    def flush(self) -> None:
        rows = sorted(self.rows.values(), key=lambda r: (r["finished_unix_s"] or 0.0,
                                                         r["run_id"]))
        table = pa.Table.from_pylist(rows, schema=SCHEMA)
        path = self.out / TABLE
        tmp = self.out / f".tmp-{TABLE}"
        pq.write_table(table, tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        with contextlib.suppress(FileNotFoundError):
            os.replace(tmp, path)
