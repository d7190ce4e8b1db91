"""Checks on a plan before anything is sent: converged, finite, inside the geofence, and
fit to fly by its validation's verdict (planner/verdict.py; ``check_verdict``).

A geofence here is in the *plan's* frame (NED metres, the frame of the plan file's
``px, py, pz``), so it can be checked before any vehicle is reached:

* ``box:N_MIN,N_MAX,E_MIN,E_MAX,D_MIN,D_MAX``
* ``cylinder:N,E,RADIUS,D_MIN,D_MAX`` (vertical axis through N, E)

Down is positive downwards: 5 m above the origin is ``D = -5``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from planner.plan import Plan
from planner.verdict import INVALID_PLAN_EXIT, Verdict, judge, verdict_of


class PlanRejected(ValueError):
    """The plan may not be flown; one line says why (exit code 2)."""

    exit_code = 2


class FenceSpecError(ValueError):
    exit_code = 2


class PlanInvalid(ValueError):
    """The plan's verdict is invalid and it was not to be flown anyway (exit code 4,
    ``planner.verdict.INVALID_PLAN_EXIT``, as ``mintraj plan`` exits on such a plan)."""

    exit_code = INVALID_PLAN_EXIT

    def __init__(self, message: str, verdict: Verdict) -> None:
        super().__init__(message)
        self.verdict = verdict


@dataclass(frozen=True)
class BoxFence:
    north_min_m: float
    north_max_m: float
    east_min_m: float
    east_max_m: float
    down_min_m: float
    down_max_m: float

    def excess_m(self, p: np.ndarray) -> np.ndarray:
        """How far each point (m, 3) lies outside, 0 inside."""
        lo = np.array([self.north_min_m, self.east_min_m, self.down_min_m])
        hi = np.array([self.north_max_m, self.east_max_m, self.down_max_m])
        out = np.maximum(lo[None, :] - p, 0.0) + np.maximum(p - hi[None, :], 0.0)
        return np.asarray(np.linalg.norm(out, axis=1))

    def __str__(self) -> str:
        return (f"box N [{self.north_min_m:g}, {self.north_max_m:g}] E [{self.east_min_m:g}, "
                f"{self.east_max_m:g}] D [{self.down_min_m:g}, {self.down_max_m:g}] m")


@dataclass(frozen=True)
class CylinderFence:
    north_m: float
    east_m: float
    radius_m: float
    down_min_m: float
    down_max_m: float

    def excess_m(self, p: np.ndarray) -> np.ndarray:
        r = np.hypot(p[:, 0] - self.north_m, p[:, 1] - self.east_m)
        radial = np.maximum(r - self.radius_m, 0.0)
        vertical = np.maximum(self.down_min_m - p[:, 2], 0.0) + np.maximum(
            p[:, 2] - self.down_max_m, 0.0)
        return np.asarray(np.hypot(radial, vertical))

    def __str__(self) -> str:
        return (f"cylinder centre N {self.north_m:g} E {self.east_m:g}, radius "
                f"{self.radius_m:g}, D [{self.down_min_m:g}, {self.down_max_m:g}] m")


Fence = BoxFence | CylinderFence


def parse_fence(text: str) -> Fence:
    expected = ("expected box:N_MIN,N_MAX,E_MIN,E_MAX,D_MIN,D_MAX or "
                "cylinder:N,E,RADIUS,D_MIN,D_MAX (metres, plan frame NED)")
    kind, _, rest = text.partition(":")
    try:
        values = [float(v) for v in rest.split(",")] if rest else []
    except ValueError:
        raise FenceSpecError(f"fence {text!r} has a non-number: {expected}") from None
    if not all(math.isfinite(v) for v in values):
        raise FenceSpecError(f"fence {text!r} must be finite numbers: {expected}")
    if kind == "box" and len(values) == 6:
        box = BoxFence(*values)
        if not (box.north_min_m < box.north_max_m and box.east_min_m < box.east_max_m
                and box.down_min_m < box.down_max_m):
            raise FenceSpecError(f"fence {text!r}: each minimum must be below its maximum")
        return box
    if kind == "cylinder" and len(values) == 5:
        cyl = CylinderFence(*values)
        if not (cyl.radius_m > 0 and cyl.down_min_m < cyl.down_max_m):
            raise FenceSpecError(f"fence {text!r}: radius must be > 0 and D_MIN < D_MAX")
        return cyl
    raise FenceSpecError(f"malformed fence {text!r}: {expected}")


def check_plan(plan: Plan, fence: Fence | None = None, samples_per_s: float = 100.0) -> None:
    """Raise PlanRejected unless the plan converged and stays inside ``fence``.

    The fence is checked on a dense sampling of the plan's polynomials (100 per second
    and every node), not only at the nodes: a polynomial can leave between them.
    """
    if not plan.converged:
        status = plan.solver.get("status", "unknown")
        raise PlanRejected(f"plan did not converge (solver status {status!r}); re-plan it "
                           "with 'mintraj plan' before flying")
    if not math.isfinite(plan.tf_s) or plan.tf_s <= 0:
        raise PlanRejected(f"plan duration must be positive, got {plan.tf_s} s")
    if fence is None:
        return
    t = np.union1d(np.linspace(0.0, plan.tf_s, max(int(plan.tf_s * samples_per_s), 2)),
                   plan.node_times_s())
    excess = fence.excess_m(plan.position_ned_m(t))
    k = int(np.argmax(excess))
    if excess[k] > 0:
        p = plan.position_ned_m(t[k])[0]
        raise PlanRejected(
            f"plan leaves the fence ({fence}) by {excess[k]:.2f} m at t = {t[k]:.2f} s, "
            f"NED ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m")


VerdictSource = Literal["stored", "judged", "validated"]
_SOURCE_WORDS: dict[VerdictSource, str] = {
    "stored": "", "judged": " (its validation, judged now: the file has no verdict)",
    "validated": " (validated now: the file has no validation)"}


@dataclass(frozen=True)
class JudgedPlan:
    """A plan's verdict and where it came from: ``stored`` (the plan file's own),
    ``judged`` (the file's validation, judged now: a file written before verdicts) or
    ``validated`` (no validation at all: planner.validate.validate_plan, then judged)."""

    verdict: Verdict
    source: VerdictSource


def judge_plan(plan: Plan) -> JudgedPlan:
    """The verdict of ``plan``: its own, else its validation's, else a validation's run
    now (about a second for a point-mass plan, ten for HeLion's). A plan the validator
    cannot validate has no verdict to fly on: it is invalid ("validation")."""
    stored = verdict_of(plan)
    if stored is not None:
        return JudgedPlan(stored, "stored")
    if plan.validation:
        return JudgedPlan(judge(plan.validation), "judged")
    from planner.validate import validate_plan

    try:
        validation = validate_plan(plan)
    except Exception as err:  # e.g. an obstacle of a kind the validator does not know
        line = (f"INVALID (validation): the validation itself failed: "
                f"{type(err).__name__}: {err}")
        return JudgedPlan(Verdict(False, ("validation",), line, {}), "validated")
    return JudgedPlan(judge(validation), "validated")


def check_verdict(plan: Plan, name: str, accept_invalid: bool,
                  say: Callable[[str], None]) -> Verdict:
    """The plan's verdict (judge_plan), or PlanInvalid (exit 4) when it is invalid and
    not ``accept_invalid``. ``say`` gets at most one line: that an invalid plan is flown
    anyway, or that a plan without validation was validated now."""
    judged = judge_plan(plan)
    verdict, where = judged.verdict, _SOURCE_WORDS[judged.source]
    if not verdict.valid:
        if not accept_invalid:
            raise PlanInvalid(f"{name} failed validation{where}: {verdict.line}; fly it "
                              "anyway with --accept-invalid", verdict)
        say(f"warning: {name} failed validation{where}: {verdict.line}; flying it anyway "
            "(--accept-invalid)")
    elif judged.source == "validated":
        say(f"{name} has no validation: validated it now: {verdict.line}")
    return verdict
