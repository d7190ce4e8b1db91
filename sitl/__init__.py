"""A simulated vehicle that speaks MAVLink over UDP like a PX4 (or ArduPilot) autopilot.

Rooms: ``vehicles`` (models + generated step), ``control`` (RPT outer loop, attitude
loops), ``environment`` (wind, gusts, GPS noise), ``autopilot`` (the MAVLink face),
``mission``, ``params``, ``modes``, ``guidance``, ``link`` (UDP), ``runner`` (clock and
the in-process API), ``tracking`` (fly a plan in-process, no link), ``cli``.
"""
import os

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from sitl.runner import Sitl, SitlConfig, SitlConfigError, TruthSample

__all__ = ["Sitl", "SitlConfig", "SitlConfigError", "TruthSample"]
