"""Minimum-time trajectories by the continuous Galerkin method on LGL nodes.

Knows nothing of MAVLink, sockets or files other than its own plan format (DESIGN.md).
"""
