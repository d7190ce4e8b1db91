"""Fly a plan on a PX4 or ArduPilot vehicle over MAVLink: the library call.

``fly_plan(plan, FlightConfig(...)) -> FlightResult`` checks the plan (converged, inside
the fence) before anything is sent, opens the flight log the config asks for, and runs
the one flight procedure (gcs/procedure.py) on the configured backend: pymavlink
(gcs/pymavlink_backend.py, our own link) or MAVSDK (gcs/mavsdk_backend.py). The
``mintraj upload`` command, the flight test and the campaign runner wrap it. Errors
carry ``exit_code`` 2 (bad input, refusals); the vehicle is left holding if it was
flying. The value types are gcs/flight_types.py's.
"""

from __future__ import annotations

from gcs.checks import check_plan
from gcs.flight_types import FlightConfig, FlightResult
from gcs.procedure import FlightProcedure
from gcs.recording import FlightLog, open_log
from planner.plan import Plan


def fly_plan(plan: Plan, config: FlightConfig, log: FlightLog | None = None) -> FlightResult:
    """Fly ``plan`` with the configured backend; ``log``: a flight log of the caller's
    (else the one ``config.log_path`` / ``config.log_sinks`` ask for, or none)."""
    check_plan(plan, config.fence)
    with open_log(config, plan, log) as flight_log:
        if config.backend == "mavsdk":
            from gcs.mavsdk_backend import MavsdkBackend  # MAVSDK loads only when asked for

            with MavsdkBackend(config, flight_log) as backend:
                return FlightProcedure(plan, config, backend, flight_log).run()
        from gcs.pymavlink_backend import fly_on_link

        return fly_on_link(config, flight_log, lambda backend: FlightProcedure(
            plan, config, backend, flight_log).run())
