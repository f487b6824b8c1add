"""One BLAS thread for the simulator's network algebra.

numpy's OpenBLAS runs a dense solve of the power flow's size (the 77 x 77 Newton system of the
IEEE 37-node feeder) on all its threads, and its threads then spin for about 0.1 s before they
sleep (OpenBLAS's thread timeout). A compiled kernel started in that time loses a core to them:
a B = 64 batch run right after building its ``Simulator`` ran at 4,200-5,000 scenario-s/s, and
at 6,300-7,500 with the build on one BLAS thread (two cores, 2026-12-21; the trainer of an
environment loses the same core after every reset that builds a network). Matrices of a few
hundred rows gain nothing from threads, so the network functions run with one
(:func:`one_thread`), through threadpoolctl, which finds the BLAS library numpy loaded whatever
it is; the limit holds during the call only, and the user's own numpy keeps its threads.
"""

from __future__ import annotations

import functools

_controller = None


def _limits():
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()       # after numpy's import: it lists the loaded libraries
    return _controller.limit(limits=1, user_api="blas")


def one_thread(fn):
    """Decorator: run ``fn`` with the BLAS library on one thread (about 5 us per call)."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with _limits():
            return fn(*args, **kwargs)
    return wrapper
