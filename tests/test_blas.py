"""The network algebra runs on one BLAS thread (``dgenv.sim.blas``), and only while it runs."""

import numpy as np
from threadpoolctl import ThreadpoolController

from dgenv.sim.blas import one_thread


def _blas_threads() -> list:
    return [lib["num_threads"] for lib in ThreadpoolController().info() if lib["user_api"] == "blas"]


def test_one_thread_inside_the_call_and_the_callers_count_after():
    seen = []

    @one_thread
    def solve(a, b):
        seen.extend(_blas_threads())
        return np.linalg.solve(a, b)

    controller = ThreadpoolController()
    with controller.limit(limits=2, user_api="blas"):
        outside = _blas_threads()
        x = solve(np.eye(3) * 2.0, np.ones(3))
        assert _blas_threads() == outside            # the caller's count is back
    assert np.allclose(x, 0.5)
    assert seen and set(seen) == {1}


def test_the_power_flow_runs_on_one_thread(cases, monkeypatch):
    """``solve_power_flow`` solves its Newton system with one BLAS thread."""
    from dgenv.sim import powerflow

    seen = []
    real = np.linalg.solve

    def spy(a, b):
        seen.extend(_blas_threads())
        return real(a, b)

    monkeypatch.setattr(powerflow.np.linalg, "solve", spy)
    powerflow.solve_power_flow(cases("ieee37_3mt"))
    assert seen and set(seen) == {1}
