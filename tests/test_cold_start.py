"""``dgenv bench --cold-start``: its child-process records (measured warm here, with the cache
this machine already has; the cold figures come from the benchmark itself)."""

import numba

import dgenv.sim.jit  # noqa: F401  (sets numba's cache directory)
from dgenv.speed import cold_start


def test_the_environment_record_is_cumulative_and_complete():
    rec = cold_start._child_env("ieee37_2mt_v0", numba.config.CACHE_DIR, mode="inline")
    keys = ("import_s", "make_s", "first_reset_s", "first_step_s", "process_s")
    assert set(rec) == set(keys)
    assert all(rec[a] <= rec[b] for a, b in zip(keys, keys[1:]))
    assert rec["import_s"] > 0


def test_the_simulate_record_runs_the_cli_to_its_verdict():
    rec = cold_start._child_simulate("ieee37_3mt", numba.config.CACHE_DIR, mode="inline")
    assert rec["exit"] in (0, 3) and rec["wall_s"] > 0


def test_a_first_run_says_that_it_compiles(tmp_path):
    import os
    import subprocess
    import sys

    def stderr(cache):
        return subprocess.run([sys.executable, "-c", "import dgenv.sim.jit"], capture_output=True, text=True,
                              env={**os.environ, "NUMBA_CACHE_DIR": str(cache)}, check=True).stderr

    assert "compiling the simulator's kernels" in stderr(tmp_path / "new")
    (tmp_path / "old").mkdir()
    assert stderr(tmp_path / "old") == ""


def test_warmup_compiles_in_two_processes_and_reports_each():
    from dgenv.warmup import PARTS, warmup

    res = warmup(progress=False)
    assert set(res["parts"]) == set(PARTS) and all(t > 0 for t in res["parts"].values())
    assert res["wall_s"] >= max(res["parts"].values()) - 0.1
    assert res["cache"] == numba.config.CACHE_DIR
    from dgenv.sim import tiers

    assert tiers.compiled_here()                   # later processes start compiled
    from dgenv.cases import load_case
    from dgenv.envs.core_kernels import COMPILE_PART
    from dgenv.sim.dispatch import generated_key
    from dgenv.sim.kernels import for_system
    from dgenv.sim.system import DynamicSystem

    for name, _ in PARTS["environments"] + PARTS["other cases"]:    # and a first run switches per part
        assert tiers.compiled_here(generated_key(for_system(DynamicSystem(load_case(name))))), name
    assert tiers.compiled_here(COMPILE_PART)


def test_waiting_for_a_background_compile_that_stopped_unmarked_fails(tmp_path):
    import subprocess
    import sys
    import time

    import pytest

    from dgenv.sim import tiers

    done = subprocess.Popen([sys.executable, "-c", "pass"])
    done.wait()
    (tmp_path / tiers.PID).write_text(f"{done.pid}\n")
    with pytest.raises(RuntimeError, match="did not finish"):
        cold_start._wait_for_background(str(tmp_path), time.perf_counter())
