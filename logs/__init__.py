"""Flight logs: one MCAP file per flight, and replay against the planned path.

``logs.recorder.FlightRecorder`` writes a flight; ``logs.reader`` reads one back (MCAP,
finished or cut short, or a MAVLink ``.tlog``); ``logs.replay`` compares it with its plan.
Topics and schemas are defined once, in ``logs.topics``.
"""

import os

# pymavlink picks MAVLink 1 or 2 when mavutil is first imported: MAVLink 2 here too,
# as in mavio/ (logs/ reads logs without a link, so it sets it itself).
os.environ.setdefault("MAVLINK20", "1")
