"""One task's work in a process of its own: ``python -m campaign.child plan|fly WORKDIR``.

A worker runs each solve and each flight in such a child (campaign/tasks.py) so that a
crash, a hang or a leak ends with the child, never with the worker, and a timeout can
end it for sure. The child reads ``WORKDIR/spec.json``, leaves its files in WORKDIR and
``WORKDIR/result.json`` last (its presence says the child finished its work).

Exit codes: 0 done (the result says how the run went), 2 bad input, 3 a solve that did
not converge, 4 a plan whose verdict is invalid (planner/verdict.py; its status
``invalid: <the verdict's line>``, and it is not flown), each with a result saying so;
anything else is a crash.
"""

from __future__ import annotations

import json
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from campaign import planning
from campaign.config import RunSpec
from planner.verdict import INVALID_PLAN_EXIT


def _write(workdir: Path, result: dict[str, Any]) -> None:
    tmp = workdir / "result.json.tmp"
    tmp.write_text(json.dumps(result, allow_nan=False, default=str))
    os.replace(tmp, workdir / "result.json")


def plan(workdir: Path, spec: dict[str, Any]) -> int:
    started = time.perf_counter()
    try:
        solved = planning.solve_plan(spec.get("example"), spec.get("problem"),
                                     dict(spec.get("method") or {}))
    except Exception as err:
        if planning.is_solve_error(err):
            _write(workdir, {"status": f"did not converge: {err}",
                             "wall_s": time.perf_counter() - started})
            return 3
        raise
    (workdir / "plan.json").write_text(solved.plan_json)
    valid = solved.verdict.valid
    _write(workdir, {"status": "ok" if valid else f"invalid: {solved.verdict.line}",
                     "tf_s": solved.tf_s, "iterations": solved.iterations,
                     "solve_time_s": solved.solve_time_s,
                     "rk_max_position_deviation_m": solved.rk_max_position_deviation_m,
                     "verdict": solved.verdict.to_dict(),
                     "wall_s": time.perf_counter() - started})
    return 0 if valid else INVALID_PLAN_EXIT


def fly(workdir: Path, spec: dict[str, Any]) -> int:
    from mavio.relay import Faults
    from mintraj.runner import FlightSpec, LinkFaults, fly

    run = RunSpec.from_dict({"plan": spec["plan"], "flight": spec["flight"]})
    f = run.flight
    faults = None
    if not f.faults.none:
        each_way = Faults(loss=f.faults.loss, delay_s=f.faults.delay_s,
                          jitter_s=f.faults.jitter_s)
        faults = LinkFaults(to_vehicle=each_way, to_gcs=each_way, cut_at_s=f.faults.cut_at_s,
                            cut_duration_s=f.faults.cut_s, seed=f.seed)
    lockstep = f.pacing == "lockstep"
    flight = FlightSpec(vehicle=f.vehicle, autopilot=f.autopilot, backend=f.backend,
                        wind_m_s=f.wind_m_s, gust_m_s=f.gust_m_s, seed=f.seed,
                        clock_factor=1.0 if lockstep else float(f.pacing), lockstep=lockstep,
                        abort_error_m=f.abort_error_m, rate_hz=f.rate_hz, land=f.land,
                        link_faults=faults)
    plan_path = workdir / "plan.json"
    the_plan = planning.load(plan_path.read_text())
    started = time.perf_counter()
    out = fly(the_plan, plan_path, flight, workdir, plan_source=f"campaign plan {run.plan.name}",
              plots=bool(spec.get("plots", True)))
    wall = time.perf_counter() - started
    result = out.flight
    _write(workdir, {
        "status": "ok", "completed": out.completed, "aborted": out.aborted,
        "reason": out.reason, "rms_position_error_m": out.rms_position_error_m,
        "max_position_error_m": out.max_position_error_m,
        "failsafe": bool(out.aborted and "left" in out.reason),
        "final_mode": getattr(result, "final_mode", ""), "notes": list(out.notes),
        "flight_wall_s": wall})
    return 0


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2 or args[0] not in ("plan", "fly"):
        print("usage: python -m campaign.child plan|fly WORKDIR", file=sys.stderr)
        return 2
    workdir = Path(args[1])
    spec = json.loads((workdir / "spec.json").read_text())
    try:
        return plan(workdir, spec) if args[0] == "plan" else fly(workdir, spec)
    except Exception as err:
        code = getattr(err, "exit_code", None)
        if code is None:
            traceback.print_exc()
            raise
        _write(workdir, {"status": f"failed: {err}"})
        print(f"campaign child: {err}", file=sys.stderr)
        return int(code)


if __name__ == "__main__":
    sys.exit(main())
