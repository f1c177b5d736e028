"""The controllers and everything that runs, records and analyses the joint.

Rooms, each importing only from the rooms before it (and from ``mm_msgs_py``, ``mm_sim``):
``laws`` (ROS-free control laws, estimators, supervisor, planner) <- ``nodes`` (the
controller and planner nodes) <- ``runs`` (scenarios, the ROS-free loop, the lockstep graph,
the real-time runner) <- ``bags`` (recorder node, writer, reader, repair, synthesis) <-
``analysis`` (ROS-free: run data to metrics, reports and plots) <- ``cli`` (``mm_arm``).
"""

import os

# One BLAS thread unless the user says otherwise, set before numpy loads: the model's only
# BLAS work is a few small expm() calls (per payload), and on a busy 2-core machine an
# OpenBLAS thread pool turns each into ~4 ms and then spins for ~0.1 s against the 1 kHz
# loop (measured: a ROS-free case at 26x real time with the pool, 50x without; results are
# bit-identical either way).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
