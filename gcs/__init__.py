"""The ground station: plan -> setpoints, the MAVLink link, the flight procedure, missions."""
