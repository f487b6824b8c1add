"""Training scripts on the dgenv environments (see train/README.md).

Importing the package (``python -m train.<trainer>`` does, before the trainer imports torch) makes
OpenMP's waiting threads sleep instead of spin (``OMP_WAIT_POLICY=PASSIVE``, unless set): torch
starts the OpenMP runtime that numba's thread pool then shares, and with spinning threads the
vector environment's two threads ran about three times slower than one whenever the other core
was busy (``dgenv.sim.jit`` explains the measurement).
"""

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
