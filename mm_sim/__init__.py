"""The plant: the emulated hardware of one macro-micro joint.

Rooms: ``model`` (the ROS-free physics: parameters, dynamics, integrator, amplifiers, sensors,
faults, the plant) and ``node`` (the ``mm_plant`` ROS node that runs the model on the graph).
"""

import os

# One BLAS thread unless the user says otherwise, set before numpy loads: the model's only
# BLAS work is a few small expm() calls (per payload), and on a busy 2-core machine an
# OpenBLAS thread pool turns each into ~4 ms and then spins for ~0.1 s against the 1 kHz
# loop (measured: a ROS-free case at 26x real time with the pool, 50x without; results are
# bit-identical either way).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
