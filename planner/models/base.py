"""What every vehicle model offers: one set of CasADi equations for optimizer and simulator.

A model is written once with CasADi symbols. ``f(x, u, wind, smoothing)`` returns the
state derivative as a CasADi expression of whatever symbol type it is given (SX or MX;
numbers work too and give a DM). ``smoothing == 0`` is the exact model (``fabs``,
``fmax``, ``if_else`` as in the equations: the simulator and the RK validation use it);
``smoothing > 0`` swaps every non-smooth operation for a smooth stand-in of that width,
which is what the optimizer needs for exact second derivatives.

Frames: positions NED (m), body frame x forward, y right, z down; wind is NED (m/s).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Trim:
    """An equilibrium: f(state, control) = 0. Arrays in the model's name order."""

    state: FloatArray
    control: FloatArray
    residual: float  # max |f| at the returned point


@dataclass(frozen=True)
class Bounds:
    """Box bounds per name; a missing name is unbounded. Values (lower, upper)."""

    state: dict[str, tuple[float, float]]
    control: dict[str, tuple[float, float]]
    control_rate: dict[str, tuple[float, float]] = field(default_factory=dict)  # per second


# What a model plans with unless it says otherwise: its |V| is the norm of the body
# velocities (HeLion's u, v, w), and the self-refinement's first mesh has elements of
# degree 5, one per 1.6 s of the guess (planner.solve.initial_mesh)
BODY_VELOCITY_NAMES = ("u", "v", "w")
PLAN_DEGREE = 5
PLAN_SECONDS_PER_ELEMENT = 1.6


@runtime_checkable
class VehicleModel(Protocol):
    """A vehicle model: its names, equations, hover trim and bounds, and what the planner
    needs to know of it (each model class declares every attribute)."""

    name: str
    state_names: tuple[str, ...]
    control_names: tuple[str, ...]
    velocity_names: tuple[str, str, str]  # the states whose norm is |V|
    pin_trim_controls: bool  # a hover end holds the trim's controls, not only its states
    steers_heading: bool     # psi is the model's to change (else carried along, constant)
    plan_degree: int         # the self-refinement's first mesh: elements of this degree,
    plan_seconds_per_element: float  # ... one per this much of the guess's duration

    def f(self, x: Any, u: Any, wind_ned_m_s: Any = None, smoothing: float = 0.0) -> Any:
        """dx/dt as a CasADi expression (column vector of len(state_names))."""
        ...

    def hover_trim(self, position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   yaw_rad: float = 0.0) -> Trim:
        """Hover at ``position_ned_m`` with heading ``yaw_rad``: zero velocity and rates."""
        ...

    def default_bounds(self) -> Bounds:
        """The model's physical bounds (for HeLion: the seed's Table 3)."""
        ...


@runtime_checkable
class ImplicitModel(Protocol):
    """A model whose optimizer form carries algebraic unknowns z (HeLion's induced
    velocities): ``f_implicit`` gives (dx/dt, residual(z) = 0); ``inflow`` solves z."""

    algebraic_names: tuple[str, ...]

    def f_implicit(self, x: Any, u: Any, z: Any, wind_ned_m_s: Any,
                   smoothing: float) -> tuple[Any, Any]:
        ...

    def inflow(self, x: Any, u: Any, wind_ned_m_s: Any, smoothing: float) -> Any:
        ...


@runtime_checkable
class NumericModel(Protocol):
    """A model with a fast numpy right-hand side for integration (the exact model)."""

    def f_numeric(self, x: FloatArray, u: FloatArray, wind_ned_m_s: Any) -> FloatArray:
        ...


def velocity_names(model: VehicleModel | None) -> tuple[str, str, str]:
    """The three states whose norm is |V|: the model's (NED vx, vy, vz for the point mass),
    or, for a plan of a model mintraj does not have (None), body u, v, w."""
    return BODY_VELOCITY_NAMES if model is None else model.velocity_names
