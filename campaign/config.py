"""The campaign file (TOML): plans x flights, checked whole before anything runs.

    [campaign]
    name = "smoke"
    run_timeout_s = 600        # wall seconds one flight may take, then it failed: timeout
    plan_timeout_s = 1800      # wall seconds one solve may take
    plots = true               # each run's replay plots (PNG) beside its report

    [[plans]]                  # a named example of the planner
    example = "paper-2"
    method = { segments = 6 }  # optional overrides of its mesh and method

    [[plans]]                  # a problem file (the planner's format), beside this file
    problem = "problems/lab.toml"

    [[plans]]                  # a grid: every displacement with every limit set
    name = "hops"
    model = "point-mass"       # or "helion"
    start_ned_m = [0.0, 0.0, -5.0]
    displacements_ned_m = [[20.0, 0.0, 0.0], [0.0, 20.0, 0.0]]
    limits = ["brisk", "gentle"]
    method = { segments = 6, degree = 5 }

    [limits.brisk]             # speed_max_m_s, accel_max_m_s2, jerk_max_m_s3
    speed_max_m_s = 3.8

    [flights]                  # every plan flown in every combination of these
    vehicles = ["quadrotor"]   # quadrotor, helion
    autopilots = ["px4"]       # px4, ardupilot
    backends = ["pymavlink"]   # pymavlink (mavsdk only with a wall-clock pacing)
    wind_m_s = [0.0]
    gust_m_s = [0.0, 2.0]
    seeds = 4                  # 0..3, or a list
    link_faults = ["none"]     # "none" or names of [link_faults.NAME]
    pacing = "lockstep"        # or a speed factor (wall clock, as flight-test)
    abort_error_m = 2.0
    land = true

    [link_faults.lossy]        # loss (each way), cut_at_s (plan time) and cut_s; delay_s
    loss = 0.1                 # and jitter_s with a wall-clock pacing only

Every key is known and every value checked; the first problem is one line naming the
file and the key (CampaignError, exit 2). A plan's identity (``plan_id``) is the hash of
what defines it (the example's name and overrides, or the problem itself, a problem
file's content included, never its path); a run's (``run_id``) the hash of its plan's
definition and its whole flight: the campaign's results are keyed by them.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from campaign import planning

VEHICLES = ("quadrotor", "helion")
AUTOPILOTS = ("px4", "ardupilot")
BACKENDS = ("pymavlink", "mavsdk")
LIMIT_KEYS = ("speed_max_m_s", "accel_max_m_s2", "jerk_max_m_s3")
TOP_KEYS = {"campaign", "plans", "limits", "flights", "link_faults"}
CAMPAIGN_KEYS = {"name", "run_timeout_s", "plan_timeout_s", "plots"}
FLIGHT_KEYS = {"vehicles", "autopilots", "backends", "wind_m_s", "gust_m_s", "seeds",
               "link_faults", "pacing", "abort_error_m", "land", "rate_hz"}
FAULT_KEYS = {"loss", "delay_s", "jitter_s", "cut_at_s", "cut_s"}
GRID_KEYS = {"name", "model", "start_ned_m", "displacements_ned_m", "limits", "yaw_rad",
             "method", "state_bounds", "control_bounds", "control_rate_bounds", "obstacles"}


class CampaignError(ValueError):
    """A campaign file that cannot run as written (exit 2)."""

    exit_code = 2


def _hash(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class PlanSpec:
    """One plan to solve: a named example (with method overrides) or a problem (the
    planner's problem-file table). ``group`` is the [[plans]] entry it came from;
    ``grid`` the displacement (NED, m) and limit set of a grid's point."""

    name: str
    group: str
    example: str | None = None
    problem: dict[str, Any] | None = None
    method: dict[str, Any] = field(default_factory=dict)
    displacement_ned_m: tuple[float, float, float] | None = None
    limits: str | None = None

    def definition(self) -> dict[str, Any]:
        """What the plan is a function of (its hash is the plan's identity)."""
        return {"example": self.example, "problem": self.problem, "method": self.method}

    @property
    def plan_id(self) -> str:
        return _hash(self.definition())

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "group": self.group, "example": self.example,
                "problem": self.problem, "method": self.method,
                "displacement_ned_m": self.displacement_ned_m, "limits": self.limits}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> PlanSpec:
        disp = d.get("displacement_ned_m")
        return PlanSpec(name=d["name"], group=d["group"], example=d.get("example"),
                        problem=d.get("problem"), method=dict(d.get("method") or {}),
                        displacement_ned_m=tuple(disp) if disp else None,
                        limits=d.get("limits"))


@dataclass(frozen=True)
class Faults:
    """Link faults of a flight (see mintraj.runner.LinkFaults): loss each way, a cut."""

    name: str = "none"
    loss: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    cut_at_s: float | None = None
    cut_s: float = 0.0

    @property
    def none(self) -> bool:
        return self.loss == 0 and self.delay_s == 0 and self.jitter_s == 0 and \
            self.cut_at_s is None


@dataclass(frozen=True)
class FlightSettings:
    """One flight's conditions (what mintraj.runner.FlightSpec is built from)."""

    vehicle: str
    autopilot: str
    backend: str
    wind_m_s: float
    gust_m_s: float
    seed: int
    faults: Faults
    pacing: str  # "lockstep" or a speed factor as text ("4")
    abort_error_m: float
    land: bool
    rate_hz: float

    def to_dict(self) -> dict[str, Any]:
        return {"vehicle": self.vehicle, "autopilot": self.autopilot, "backend": self.backend,
                "wind_m_s": self.wind_m_s, "gust_m_s": self.gust_m_s, "seed": self.seed,
                "faults": self.faults.__dict__ | {}, "pacing": self.pacing,
                "abort_error_m": self.abort_error_m, "land": self.land,
                "rate_hz": self.rate_hz}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> FlightSettings:
        return FlightSettings(**{**d, "faults": Faults(**d["faults"])})


@dataclass(frozen=True)
class RunSpec:
    """One run: a plan flown once. ``run_id`` is the hash of both definitions."""

    plan: PlanSpec
    flight: FlightSettings

    @property
    def run_id(self) -> str:
        return _hash({"plan": self.plan.definition(), "flight": self.flight.to_dict()})

    def to_dict(self) -> dict[str, Any]:
        return {"run_id": self.run_id, "plan": self.plan.to_dict(),
                "flight": self.flight.to_dict()}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> RunSpec:
        return RunSpec(PlanSpec.from_dict(d["plan"]), FlightSettings.from_dict(d["flight"]))


@dataclass(frozen=True)
class Campaign:
    name: str
    source: Path
    plans: tuple[PlanSpec, ...]
    runs: tuple[RunSpec, ...]
    run_timeout_s: float = 600.0
    plan_timeout_s: float = 1800.0
    plots: bool = True  # not part of any identity: the figures do not change a result


# ---- reading ------------------------------------------------------------------------
class _Reader:
    """Checks values and names the offending key in every error."""

    def __init__(self, source: Path) -> None:
        self.source = source

    def fail(self, where: str, what: str) -> CampaignError:
        return CampaignError(f"{self.source}: {where}: {what}")

    def table(self, where: str, value: Any, keys: set[str]) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a table, got {value!r}")
        unknown = sorted(set(value) - keys)
        if unknown:
            raise self.fail(where, f"unknown key {unknown[0]!r}; expected one of "
                                   f"{', '.join(sorted(keys))}")
        return value

    def number(self, where: str, value: Any, low: float = -math.inf, positive: bool = False
               ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or \
                not math.isfinite(value):
            raise self.fail(where, f"expected a number, got {value!r}")
        if positive and value <= 0:
            raise self.fail(where, f"expected a positive number, got {value!r}")
        if value < low:
            raise self.fail(where, f"expected a number >= {low:g}, got {value!r}")
        return float(value)

    def vector(self, where: str, value: Any) -> tuple[float, float, float]:
        if not (isinstance(value, list) and len(value) == 3):
            raise self.fail(where, f"expected [north, east, down] in m, got {value!r}")
        n, e, d = (self.number(where, v) for v in value)
        return (n, e, d)

    def names(self, where: str, value: Any, allowed: tuple[str, ...] | None = None
              ) -> list[str]:
        items = value if isinstance(value, list) else [value]
        if not items or not all(isinstance(v, str) for v in items):
            raise self.fail(where, f"expected a name or a list of names, got {value!r}")
        if allowed is not None:
            for v in items:
                if v not in allowed:
                    raise self.fail(where, f"unknown {v!r}; expected one of "
                                           f"{', '.join(allowed)}")
        return list(items)

    def numbers(self, where: str, value: Any, low: float = -math.inf) -> list[float]:
        items = value if isinstance(value, list) else [value]
        if not items:
            raise self.fail(where, "expected at least one number")
        return [self.number(where, v, low) for v in items]


def load_campaign(path: str | Path) -> Campaign:
    """Read and check the campaign file; CampaignError (one line) at the first problem."""
    source = Path(path)
    try:
        data = tomllib.loads(source.read_text())
    except OSError as err:
        raise CampaignError(f"cannot read campaign file {source}: {err.strerror or err}"
                            ) from None
    except tomllib.TOMLDecodeError as err:
        raise CampaignError(f"{source} is not valid TOML: {err}") from None
    r = _Reader(source)
    r.table("top level", data, TOP_KEYS)
    head = r.table("[campaign]", data.get("campaign", {}), CAMPAIGN_KEYS)
    name = head.get("name", source.stem)
    if not isinstance(name, str) or not name:
        raise r.fail("campaign.name", f"expected a name, got {name!r}")
    limits = _limit_sets(r, data.get("limits", {}))
    faults = _fault_sets(r, data.get("link_faults", {}))
    raw_plans = data.get("plans")
    if not isinstance(raw_plans, list) or not raw_plans:
        raise r.fail("plans", "expected one or more [[plans]] tables")
    plans: list[PlanSpec] = []
    for i, entry in enumerate(raw_plans):
        plans += _plans(r, f"plans[{i}]", entry, limits, source.parent)
    seen: dict[str, str] = {}
    for p in plans:
        if p.name in seen:
            raise r.fail("plans", f"two plans are named {p.name!r}; name them apart")
        seen[p.name] = p.plan_id
    flights = _flights(r, data.get("flights", {}), faults)
    plots = head.get("plots", True)
    if not isinstance(plots, bool):
        raise r.fail("campaign.plots", f"expected true or false, got {plots!r}")
    runs = tuple(RunSpec(p, f) for p in plans for f in flights)
    return Campaign(name=name, source=source, plans=tuple(plans), runs=runs, plots=plots,
                    run_timeout_s=r.number("campaign.run_timeout_s",
                                           head.get("run_timeout_s", 600.0), positive=True),
                    plan_timeout_s=r.number("campaign.plan_timeout_s",
                                            head.get("plan_timeout_s", 1800.0), positive=True))


def _limit_sets(r: _Reader, raw: Any) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for name, table in r.table("[limits]", raw, set(raw) if isinstance(raw, dict) else
                               set()).items():
        t = r.table(f"limits.{name}", table, set(LIMIT_KEYS))
        out[name] = {k: r.number(f"limits.{name}.{k}", v, positive=True) for k, v in t.items()}
    return out


def _fault_sets(r: _Reader, raw: Any) -> dict[str, Faults]:
    out = {"none": Faults()}
    for name, table in r.table("[link_faults]", raw, set(raw) if isinstance(raw, dict)
                               else set()).items():
        if name == "none":
            raise r.fail("link_faults.none", "'none' is the name of no faults; rename it")
        t = r.table(f"link_faults.{name}", table, FAULT_KEYS)
        w = f"link_faults.{name}"
        loss = r.number(f"{w}.loss", t.get("loss", 0.0), 0.0)
        if loss > 1:
            raise r.fail(f"{w}.loss", f"expected a probability in [0, 1], got {loss}")
        cut_at = t.get("cut_at_s")
        out[name] = Faults(name=name, loss=loss,
                           delay_s=r.number(f"{w}.delay_s", t.get("delay_s", 0.0), 0.0),
                           jitter_s=r.number(f"{w}.jitter_s", t.get("jitter_s", 0.0), 0.0),
                           cut_at_s=None if cut_at is None else r.number(f"{w}.cut_at_s",
                                                                         cut_at, 0.0),
                           cut_s=r.number(f"{w}.cut_s", t.get("cut_s", 3.0), 0.0))
    return out


def _plans(r: _Reader, where: str, entry: Any, limits: dict[str, dict[str, float]],
           base: Path) -> list[PlanSpec]:
    if not isinstance(entry, dict):
        raise r.fail(where, f"expected a table, got {entry!r}")
    method = entry.get("method", {})
    if not isinstance(method, dict):
        raise r.fail(f"{where}.method", f"expected a table, got {method!r}")
    if "example" in entry:
        r.table(where, entry, {"name", "example", "method"})
        example = entry["example"]
        name = entry.get("name", example)
        spec = PlanSpec(name=str(name), group=str(name), example=str(example),
                        method=dict(method))
        _check_plan(r, where, spec)
        return [spec]
    if "problem" in entry:
        r.table(where, entry, {"name", "problem", "method"})
        path = base / str(entry["problem"])
        try:
            problem = planning.read_problem_file(path)
        except planning.PlanningInputError as err:
            raise r.fail(f"{where}.problem", str(err)) from None
        if method:
            problem = {**problem, "method": {**problem.get("method", {}), **method}}
        name = str(entry.get("name", path.stem))
        spec = PlanSpec(name=name, group=name, problem=problem)
        _check_plan(r, where, spec)
        return [spec]
    if "displacements_ned_m" not in entry:
        raise r.fail(where, "expected example = NAME, problem = FILE, or a grid "
                            "(start_ned_m, displacements_ned_m, limits)")
    r.table(where, entry, GRID_KEYS)
    group = entry.get("name")
    if not isinstance(group, str) or not group:
        raise r.fail(f"{where}.name", "a grid needs a name")
    start = r.vector(f"{where}.start_ned_m", entry.get("start_ned_m", [0.0, 0.0, -5.0]))
    raw_disp = entry["displacements_ned_m"]
    if not isinstance(raw_disp, list) or not raw_disp:
        raise r.fail(f"{where}.displacements_ned_m", "expected a list of [north, east, down]")
    displacements = [r.vector(f"{where}.displacements_ned_m[{k}]", d)
                     for k, d in enumerate(raw_disp)]
    set_names = r.names(f"{where}.limits", entry.get("limits", []), tuple(limits) or ("",))
    extra = {k: v for k, v in entry.items()
             if k in ("model", "yaw_rad", "state_bounds", "control_bounds",
                      "control_rate_bounds", "obstacles")}
    out = []
    for d, set_name in itertools.product(displacements, set_names):
        goal = [start[0] + d[0], start[1] + d[1], start[2] + d[2]]
        label = f"{group}[{d[0]:+g}n{d[1]:+g}e{d[2]:+g}d,{set_name}]"
        problem = {**extra, "name": label, "start_ned_m": list(start), "goal_ned_m": goal,
                   **limits[set_name]}
        if method:
            problem["method"] = dict(method)
        spec = PlanSpec(name=label, group=group, problem=problem, displacement_ned_m=d,
                        limits=set_name)
        _check_plan(r, f"{where} ({label})", spec)
        out.append(spec)
    return out


def _check_plan(r: _Reader, where: str, spec: PlanSpec) -> None:
    try:
        planning.check(spec.example, spec.problem, spec.method)
    except planning.PlanningInputError as err:
        raise r.fail(where, str(err)) from None


def _flights(r: _Reader, raw: Any, faults: dict[str, Faults]) -> list[FlightSettings]:
    t = r.table("[flights]", raw, FLIGHT_KEYS)
    vehicles = r.names("flights.vehicles", t.get("vehicles", ["quadrotor"]), VEHICLES)
    autopilots = r.names("flights.autopilots", t.get("autopilots", ["px4"]), AUTOPILOTS)
    backends = r.names("flights.backends", t.get("backends", ["pymavlink"]), BACKENDS)
    winds = r.numbers("flights.wind_m_s", t.get("wind_m_s", [0.0]), 0.0)
    gusts = r.numbers("flights.gust_m_s", t.get("gust_m_s", [0.0]), 0.0)
    seeds_raw = t.get("seeds", 1)
    if isinstance(seeds_raw, int) and not isinstance(seeds_raw, bool) and seeds_raw > 0:
        seeds = list(range(seeds_raw))
    elif isinstance(seeds_raw, list) and seeds_raw and all(
            isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds_raw):
        seeds = list(seeds_raw)
    else:
        raise r.fail("flights.seeds", f"expected a count > 0 or a list of seeds >= 0, got "
                                      f"{seeds_raw!r}")
    fault_names = r.names("flights.link_faults", t.get("link_faults", ["none"]),
                          tuple(faults))
    pacing_raw = t.get("pacing", "lockstep")
    if pacing_raw == "lockstep":
        pacing = "lockstep"
    else:
        pacing = f"{r.number('flights.pacing', pacing_raw, positive=True):g}"
    abort = r.number("flights.abort_error_m", t.get("abort_error_m", 2.0), positive=True)
    rate = r.number("flights.rate_hz", t.get("rate_hz", 50.0), positive=True)
    land = t.get("land", True)
    if not isinstance(land, bool):
        raise r.fail("flights.land", f"expected true or false, got {land!r}")
    if pacing == "lockstep":
        if "mavsdk" in backends:
            raise r.fail("flights.backends", "mavsdk paces its offboard stream on the wall "
                                             "clock: give pacing = a speed factor for it")
        for name in fault_names:
            f = faults[name]
            if f.delay_s or f.jitter_s:
                raise r.fail(f"link_faults.{name}", "delay and jitter are wall-clock "
                                                    "faults: give pacing = a speed factor")
    out = []
    for v, a, b, w, g, s, fname in itertools.product(vehicles, autopilots, backends, winds,
                                                     gusts, seeds, fault_names):
        out.append(FlightSettings(vehicle=v, autopilot=a, backend=b, wind_m_s=w, gust_m_s=g,
                                  seed=s, faults=faults[fname], pacing=pacing,
                                  abort_error_m=abort, land=land, rate_hz=rate))
    return out
