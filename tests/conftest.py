import os

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
