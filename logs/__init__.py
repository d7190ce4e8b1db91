"""Flight logs: one MCAP file per flight, and replay against the planned path."""
