"""Minimum-time trajectories by the continuous Galerkin method on LGL nodes.

Knows nothing of MAVLink, sockets or files other than its own plan format (DESIGN.md).
"""

import os

# One BLAS thread for IPOPT's MUMPS (CasADi loads its own OpenBLAS with the IPOPT
# plugin, after this): on paper-2's 12 x 5 two threads took the same wall time for twice
# the CPU (4 of 6 s in the kernel), and the thread count changes the iterates, so a plan
# would depend on the machine's cores (2026-12-25). A user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
