"""Campaigns: many plans flown in many conditions on Dask, and trajectory libraries.

The top floor of mintraj (it imports the one-flight runner, mintraj/runner.py, never the
other way). config.py reads the campaign file, planning.py is every call into the
planner, tasks.py and child.py are what workers run, engine.py the Dask task graph,
results.py and summary.py what is written, library.py the trajectory library.
"""
