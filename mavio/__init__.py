"""MAVLink I/O shared by the ground station (gcs/) and the simulated vehicle (sitl/).

The connection-string grammar, MAVLink 2 set-up and message signing live here once, so
that both ends of a link speak exactly the same dialect. Imports nothing of mintraj.
"""

import os

# pymavlink chooses MAVLink 1 or 2 when mavutil is first imported; every mintraj process
# speaks MAVLink 2 (MAVLink 1 frames carry no extension fields, which MAVSDK and PX4 use).
os.environ.setdefault("MAVLINK20", "1")
