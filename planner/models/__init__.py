"""The vehicle models mintraj plans for, by the name a problem file and a plan file use.

One place: the problem file's ``model`` key, the validation's exact model and the CLI's
choices all come from :data:`MODEL_NAMES` and :func:`model_named`.
"""

from __future__ import annotations

from typing import Any

MODEL_NAMES = ("helion", "quadrotor", "point-mass")


def model_named(name: str) -> Any:
    """A fresh model of that name; KeyError naming the choices for any other."""
    if name == "helion":
        from planner.models.helion import HelionModel

        return HelionModel()
    if name == "quadrotor":
        from planner.models.quadrotor import QuadrotorModel

        return QuadrotorModel()
    if name == "point-mass":
        from planner.models.point_mass import PointMassModel

        return PointMassModel()
    raise KeyError(f"no model {name!r}; expected one of {', '.join(MODEL_NAMES)}")
