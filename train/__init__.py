"""Training scripts on the dgenv environments (see train/README.md).

Importing the package (``python -m train.<trainer>`` does, before the trainer imports torch) makes
OpenMP's waiting threads sleep instead of spin (``OMP_WAIT_POLICY=PASSIVE``, unless set): torch
starts the OpenMP runtime that numba's thread pool then shares, and with spinning threads the
vector environment's two threads ran about three times slower than one whenever the other core
was busy (``dgenv.sim.jit`` explains the measurement).

Training is a long job on compiled kernels: on a machine without a finished compile a trainer
compiles what it uses in its own process (``DGENV_JIT=inline``, unless set) rather than start
uncompiled while a background process compiles (``dgenv.sim.tiers``).
"""

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
os.environ.setdefault("DGENV_JIT", "inline")
