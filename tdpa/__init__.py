"""Orchestration above the four packages: the ``tdpa`` CLI, the lockstep simulator and the launcher."""

import os

# One BLAS thread: every matrix here is 7x7 or smaller, and a worker thread that must run for a real-time
# loop's small solve is a priority inversion (a SCHED_OTHER helper blocking a SCHED_FIFO loop for tens
# of ms). Set before numpy loads; a user's own setting wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
