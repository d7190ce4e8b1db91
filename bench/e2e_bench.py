"""End-to-end tracking figures: the whole chain (plan -> SITL process -> UDP -> MCAP -> replay).

The issue's goals: paper-2 on the quadrotor with 2 m/s gusts over 5 seeds, RMS <= 0.15 m
and max <= 0.4 m; calm air RMS <= 0.05 m; HeLion on its own plan RMS <= 0.10 m. Each run
is a real `run_flight_test` (the SITL at the default speed factor, the ground station on
the same time base); one calm run is repeated in real time to show the figures do not
depend on the speed factor.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from mavio.relay import Faults
from mintraj.flight_test import DEFAULT_SPEED, FlightTestConfig, LinkFaults, run_flight_test
from planner.examples import example
from planner.problem import Method
from planner.solve import solve

SEEDS = (1, 2, 3, 4, 5)
LOSSY_SEEDS = (1, 2, 3)


def _fly(plan_path: Path, out: Path, **kw: object) -> tuple[float, float, bool, float]:
    return _fly_lead(plan_path, out, **kw)[:4]


def _fly_lead(plan_path: Path, out: Path, **kw: object
              ) -> tuple[float, float, bool, float, float]:
    t0 = time.perf_counter()
    res = run_flight_test(FlightTestConfig(plan_path=plan_path, out_dir=out, quiet=True,
                                           **kw))  # type: ignore[arg-type]
    rms = res.rms_position_error_m if res.rms_position_error_m is not None else float("nan")
    mx = res.max_position_error_m if res.max_position_error_m is not None else float("nan")
    return rms, mx, res.passed, time.perf_counter() - t0, res.lead_s


def _lossy(plan_path: Path, root: Path) -> list[str]:
    """20 % loss and 50 ms jitter each way against the clean link, same seed, 2 m/s gusts;
    and once with the setpoint lead off, to show what it is worth."""
    each_way = Faults(loss=0.2, jitter_s=0.05)
    rows, ratios = [], []
    for seed in LOSSY_SEEDS:
        faults = LinkFaults(to_vehicle=each_way, to_gcs=each_way, seed=seed)
        clean = _fly_lead(plan_path, root / f"clean-{seed}", seed=seed)
        lossy = _fly_lead(plan_path, root / f"lossy-{seed}", seed=seed, link_faults=faults)
        ratios.append(lossy[0] / clean[0])
        rows.append(f"| {seed} | measured, {1000 * lossy[4]:.1f} ms | {clean[0]:.3f} | "
                    f"{lossy[0]:.3f} | {lossy[1]:.3f} | {ratios[-1]:.2f} |")
        if seed == LOSSY_SEEDS[0]:
            off = _fly_lead(plan_path, root / f"lossy-nolead-{seed}", seed=seed,
                            link_faults=faults, lead_s=0.0)
            rows.append(f"| {seed} | off | {clean[0]:.3f} | {off[0]:.3f} | {off[1]:.3f} | "
                        f"{off[0] / clean[0]:.2f} |")
    return [
        "",
        "### Lossy link: 20 % loss and 50 ms jitter each way (fault relay), 2 m/s gusts",
        "",
        f"Each seed flown clean and lossy at x{DEFAULT_SPEED:g}; the ground station leads its",
        "setpoints by the TIMESYNC-measured one-way delay (`lead`; docs/ground-station.md, "
        "Setpoint lead).",
        "",
        "| seed | setpoint lead | clean RMS (m) | lossy RMS (m) | lossy max (m) | lossy / clean |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        f"- Lossy / clean RMS with the measured lead, seeds {', '.join(map(str, LOSSY_SEEDS))}: "
        f"worst {max(ratios):.2f} (goal <= 1.5).",
    ]


def run() -> str:
    root = Path(tempfile.mkdtemp(prefix="mintraj-e2e-bench-"))
    ex = example("paper-2")
    plan = solve(ex.build(), Method(mesh=ex.mesh, **ex.method))
    plan_path = plan.save(root / "paper-2.json")
    rows = []
    gusty = []
    for seed in SEEDS:
        rms, mx, ok, wall = _fly(plan_path, root / f"gust-{seed}", gust_m_s=2.0, seed=seed)
        gusty.append((rms, mx))
        rows.append(f"| quadrotor | 2 m/s gusts | {seed} | x{DEFAULT_SPEED:g} | {rms:.3f} | "
                    f"{mx:.3f} | {'yes' if ok else 'NO'} | {wall:.1f} |")
    calm = _fly(plan_path, root / "calm", gust_m_s=0.0, seed=0)
    rows.append(f"| quadrotor | calm | 0 | x{DEFAULT_SPEED:g} | {calm[0]:.3f} | {calm[1]:.3f} | "
                f"{'yes' if calm[2] else 'NO'} | {calm[3]:.1f} |")
    real = _fly(plan_path, root / "calm-rt", gust_m_s=0.0, seed=0, clock_factor=1.0)
    rows.append(f"| quadrotor | calm | 0 | x1 (real time) | {real[0]:.3f} | {real[1]:.3f} | "
                f"{'yes' if real[2] else 'NO'} | {real[3]:.1f} |")
    heli = _fly(plan_path, root / "helion", vehicle="helion", gust_m_s=0.0, seed=0)
    rows.append(f"| helion | calm | 0 | x{DEFAULT_SPEED:g} | {heli[0]:.3f} | {heli[1]:.3f} | "
                f"{'yes' if heli[2] else 'NO'} | {heli[3]:.1f} |")
    mean_rms = statistics.fmean(r for r, _ in gusty)
    worst_rms = max(r for r, _ in gusty)
    worst_max = max(m for _, m in gusty)
    lines = [
        "## End to end: paper-2 flown through the whole chain",
        "",
        f"Plan: paper-2 as `mintraj plan` solves it (t_f {plan.tf_s:.4f} s). Each row is one",
        "`run_flight_test`: SITL process, ground station over UDP MAVLink, MCAP recording,",
        "replay against the plan. Errors are flown minus planned, vehicle frame.",
        "",
        "| vehicle | air | seed | speed | RMS (m) | max (m) | completed | wall (s) |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"- Gusts, 5 seeds: mean RMS {mean_rms:.3f} m, worst RMS {worst_rms:.3f} m "
        f"(goal <= 0.15), worst max {worst_max:.3f} m (goal <= 0.4).",
        f"- Calm: RMS {calm[0]:.3f} m (goal <= 0.05); HeLion on its own plan: RMS "
        f"{heli[0]:.3f} m (goal <= 0.10).",
        f"- Speed factor: calm RMS at x{DEFAULT_SPEED:g} / real time = "
        f"{calm[0] / real[0]:.3f} (the figures should not depend on it beyond noise).",
        *_lossy(plan_path, root),
    ]
    return "\n".join(lines)
