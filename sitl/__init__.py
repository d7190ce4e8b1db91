"""A simulated vehicle that speaks MAVLink over UDP like a PX4 (or ArduPilot) autopilot."""
