"""MAVLink I/O shared by the ground station (gcs/) and the simulated vehicle (sitl/).

The connection-string grammar, MAVLink 2 set-up and message signing live here once, so
that both ends of a link speak exactly the same dialect. Imports nothing of mintraj.
"""

import os

# pymavlink chooses MAVLink 1 or 2 when mavutil is first imported; every mintraj process
# speaks MAVLink 2 (reference/mavlink-notes.md: without it the newer fields fail).
os.environ.setdefault("MAVLINK20", "1")
