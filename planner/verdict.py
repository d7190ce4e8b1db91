"""Is a plan fit to fly? The verdict of its validation against stated tolerances.

A plan is valid when every criterion holds:

* ``dense``: no bound (box, control rate, |V|, a, J) exceeded by more than
  ``dense_excess`` (relative, 1 %) anywhere on the validation's dense grid;
* ``rk``: the exact model, integrated open loop under the plan's controls, stays within
  ``rk_m`` (5 cm) of the planned path;
* ``clearance``: every obstacle cleared by its margin (less ``clearance_slack_m``);
* ``waypoints``: every pass-through and stop reached within ``waypoint_m`` (1 cm),
  every gate within its radius (and, with a normal, within ``waypoint_m`` of its plane,
  crossed along the normal); a waypoint's heading, where it has one, within
  ``pointing_rad``;
* ``pointing``: with a point of interest, the heading within ``pointing_rad`` (2 deg) of
  the line of sight to it everywhere on the dense grid;
* ``mesh``: when the planner refined its mesh, t_f moved by at most ``tf_change``
  (0.05 %) between the last two meshes; NaN (no finer mesh solved) fails (a pinned mesh
  is not judged here).

The verdict is stored in the plan file (``validation.verdict``); ``mintraj plan`` exits
4 on an invalid plan and writes it only with ``--accept-invalid``; ``mintraj upload``
and ``mintraj flight-test`` refuse it unless forced (docs/planner.md, "Exit codes").
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

INVALID_PLAN_EXIT = 4


@dataclass(frozen=True)
class Tolerances:
    """What a plan must meet to be called valid."""

    dense_excess: float = 0.01       # relative excess of any bound between nodes
    rk_m: float = 0.05               # open-loop exact-model deviation from the path
    clearance_slack_m: float = 0.005  # an obstacle margin may be missed by this much
    tf_change: float = 5e-4          # relative change of t_f between the last two meshes
    waypoint_m: float = 0.01         # a pass-through or stop may be missed by this much
    pointing_rad: float = math.radians(2.0)  # heading off the line of sight to the target

    def to_dict(self) -> dict[str, float]:
        return {"dense_excess": self.dense_excess, "rk_m": self.rk_m,
                "clearance_slack_m": self.clearance_slack_m, "tf_change": self.tf_change,
                "waypoint_m": self.waypoint_m, "pointing_rad": self.pointing_rad}


@dataclass(frozen=True)
class Verdict:
    """Each criterion's figure and whether it held; ``failed`` names those that did not."""

    valid: bool
    failed: tuple[str, ...]
    line: str
    figures: Mapping[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"valid": self.valid, "failed": list(self.failed), "line": self.line,
                "figures": dict(self.figures)}

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> Verdict:
        return Verdict(bool(data.get("valid", False)), tuple(data.get("failed", ())),
                       str(data.get("line", "")), dict(data.get("figures", {})))


def judge(validation: Mapping[str, Any], tolerances: Tolerances | None = None,
          tf_change: float | None = None) -> Verdict:
    """The verdict of a validation dict (planner.validate.validate_plan's)."""
    tol = tolerances or Tolerances()
    failed: list[str] = []
    parts: list[str] = []
    figures: dict[str, Any] = {}

    dense = dict(validation.get("dense_excess") or {})
    bounds = {k: v for k, v in dense.items() if not k.startswith("obstacle_")}
    worst_name, worst = max(bounds.items(), key=lambda kv: kv[1], default=("-", 0.0))
    figures["dense_excess"] = {"worst": worst, "bound": worst_name}
    if not worst <= tol.dense_excess:
        failed.append("dense")
        parts.append(f"dense: {worst_name} exceeded by {100 * worst:.2f} % "
                     f"(> {100 * tol.dense_excess:g} %)")
    else:
        parts.append(f"dense {100 * worst:.2f} % ({worst_name})")

    rk = validation.get("rk_max_position_deviation_m")
    figures["rk_m"] = rk
    if rk is None:
        parts.append("rk not run (no model)")
    elif not (math.isfinite(float(rk)) and float(rk) <= tol.rk_m):
        failed.append("rk")
        parts.append(f"RK: exact model {100 * float(rk):.1f} cm off the path "
                     f"(> {100 * tol.rk_m:g} cm)")
    else:
        parts.append(f"RK {100 * float(rk):.1f} cm")

    worst_clear: tuple[str, float] | None = None
    for item in validation.get("clearances") or []:
        short = float(item["margin_m"]) - float(item["clearance_m"])
        if worst_clear is None or short > worst_clear[1]:
            worst_clear = (str(item["obstacle"]), short)
    figures["clearance_shortfall_m"] = None if worst_clear is None else worst_clear[1]
    if worst_clear is not None:
        name, short = worst_clear
        if short > tol.clearance_slack_m:
            failed.append("clearance")
            parts.append(f"clearance: {name} {100 * short:.1f} cm inside its margin")
        else:
            parts.append("clearance ok")

    missed = []
    for item in validation.get("waypoints") or []:
        allowed = float(item["allowed_m"]) + (tol.waypoint_m if item["kind"] != "gate"
                                              else 1e-6)
        if not (float(item["miss_m"]) <= allowed
                and float(item.get("plane_offset_m", 0.0)) <= tol.waypoint_m
                and float(item.get("normal_speed_m_s", 1.0)) > 0.0
                and float(item.get("yaw_error_rad", 0.0)) <= tol.pointing_rad):
            missed.append(item)
    if validation.get("waypoints"):
        worst_wp = max(float(item["miss_m"]) - float(item["allowed_m"])
                       for item in validation["waypoints"])
        figures["waypoint_worst_miss_m"] = worst_wp
        if missed:
            failed.append("waypoints")
            first = missed[0]
            parts.append(f"waypoints: {len(missed)} missed (waypoint {first['index']}, "
                         f"{first['kind']}, {100 * float(first['miss_m']):.1f} cm off)")
        else:
            parts.append(f"waypoints ok ({len(validation['waypoints'])})")

    pointing = validation.get("pointing")
    if pointing is not None:
        err = float(pointing["max_error_rad"])
        figures["pointing_max_error_rad"] = err
        if not err <= tol.pointing_rad:
            failed.append("pointing")
            parts.append(f"pointing: {math.degrees(err):.1f} deg off the target at "
                         f"t = {float(pointing['max_error_t_s']):.2f} s "
                         f"(> {math.degrees(tol.pointing_rad):g} deg)")
        else:
            parts.append(f"pointing {math.degrees(err):.2f} deg")

    figures["tf_change"] = tf_change
    if tf_change is not None:
        if math.isnan(tf_change):
            failed.append("mesh")
            parts.append("mesh: no finer mesh solved to compare t_f with")
        elif not abs(tf_change) <= tol.tf_change:
            failed.append("mesh")
            parts.append(f"mesh: t_f moved {100 * abs(tf_change):.3f} % on the last "
                         f"refinement (> {100 * tol.tf_change:g} %)")
        else:
            parts.append(f"mesh converged (t_f moved {100 * abs(tf_change):.3f} %)")

    valid = not failed
    head = "VALID" if valid else "INVALID (" + ", ".join(failed) + ")"
    return Verdict(valid, tuple(failed), f"{head}: " + "; ".join(parts), figures)


def verdict_of(plan: Any) -> Verdict | None:
    """The verdict stored in a plan's validation, or None when it has none (a plan file
    written before verdicts, or never validated)."""
    data = (plan.validation or {}).get("verdict")
    return None if data is None else Verdict.from_dict(data)
