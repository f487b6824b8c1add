"""The uncompiled and compiled tiers (``dgenv.sim.tiers``): the same bits, the switch between
them, the fallback where uncompiled Python raises, and the background compile's lock and marker.

Each uncompiled run is a child process (``DGENV_JIT=python``), compared with this process,
which runs compiled (``tests/conftest.py``)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np
import pytest

import dgenv.sim.jit  # noqa: F401  (sets numba's cache directory)
from dgenv.sim import tiers

ROOT = Path(__file__).resolve().parents[1]

RECORD = """
import sys
import numpy as np
from dgenv.cases import load_case
from dgenv.cases.profiles import PROFILES
from dgenv.envs import make_parallel
from dgenv.sim import tiers
from dgenv.sim.engine import Simulator
from dgenv.sim.events import line_fault

SWITCH_AT = int(sys.argv[2])      # env steps before the switch to the compiled tier (-1: never)
out = {}
for name in ("ieee37_3mt", "ieee37_mt_sofc", "aens"):
    sim = Simulator(load_case(name), batch=2, record="all")
    a, b = PROFILES[name].sim_bench_line
    sim.add_events(line_fault(sim.system.net, a, b, 1.0, 1.1, "keep"), scenarios=[0])
    sim.add_events(line_fault(sim.system.net, a, b, 1.0, 1.6, "trip"), scenarios=[1])
    tr = sim.run(2.0)
    for k in ("delta", "omega", "vt", "pe", "qe", "vbus"):
        out[f"{name}.{k}"] = getattr(tr, k)
    out[f"{name}.x"] = sim.x.copy()
    out[f"{name}.status"] = sim.status.copy()
k = 0
for task in ("ieee37_3mt_v0", "ieee37_3mt_v1", "aens_v0"):
    env = make_parallel(task)
    for i, ag in enumerate(env.possible_agents):
        env.action_space(ag).seed(i)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(60):
        if k == SWITCH_AT:
            tiers.use_compiled()
        k += 1
        act = {ag: env.action_space(ag).sample() for ag in env.agents}
        obs, rew, term, trunc, _ = env.step(act)
        rows.append(np.concatenate([np.concatenate([np.ravel(obs[ag]), [rew[ag]]]) for ag in sorted(obs)]))
        if not env.agents:
            obs, _ = env.reset(seed=int(rng.integers(1000)))
    out[task] = np.concatenate(rows)
out["tier"] = np.array(tiers.tier())
np.savez(sys.argv[1], **out)
"""


def _record(path, mode, switch_at=-1):
    env = {**os.environ, "DGENV_JIT": mode}
    subprocess.run([sys.executable, "-c", RECORD, str(path), str(switch_at)], check=True, env=env, cwd=ROOT,
                   timeout=900)
    return np.load(path)


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    return _record(tmp_path_factory.mktemp("compiled") / "c.npz", "inline")


def _same_bits(a, b):
    keys = [k for k in a.files if k != "tier"]
    assert set(keys) == {k for k in b.files if k != "tier"}
    differ = [k for k in keys if not np.array_equal(a[k], b[k], equal_nan=True)]
    assert not differ, f"the tiers differ in {differ}"


@pytest.mark.slow
def test_uncompiled_tier_gives_the_compiled_bits(compiled, tmp_path):
    """Three shipped cases simulated (a fault cleared with the line kept, one with it tripped) and
    three environments stepped with random actions: every record, state, observation and reward
    the same in both tiers."""
    uncompiled = _record(tmp_path / "u.npz", "python")
    assert str(uncompiled["tier"]) == "python" and str(compiled["tier"]) == "compiled"
    _same_bits(uncompiled, compiled)


@pytest.mark.slow
def test_switching_tiers_inside_an_episode_gives_the_compiled_bits(compiled, tmp_path):
    switched = _record(tmp_path / "s.npz", "python", switch_at=90)
    assert str(switched["tier"]) == "compiled"
    _same_bits(switched, compiled)


FALLBACK = """
import math
import numpy as np
from dgenv.sim import tiers
from dgenv.sim.jit import jit

@jit
def root_after_count(a):
    a[0] += 1.0                 # written before the square root raises uncompiled
    a[1] = math.sqrt(a[1])
    return a[0]

a = np.array([0.0, -4.0])
r = root_after_count(a)
print(tiers.tier(), r, a[0], np.isnan(a[1]), len(root_after_count.signatures))
"""


def test_a_call_that_raises_uncompiled_runs_again_compiled_from_its_inputs(tmp_path):
    """Uncompiled, ``math.sqrt(-4.0)`` raises where compiled code gives NaN: the arguments are
    restored (the counter is incremented once, not twice) and the call runs compiled."""
    env = {**os.environ, "DGENV_JIT": "python", "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    script = tmp_path / "fallback.py"             # a file: numba caches functions of files only
    script.write_text(FALLBACK)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, cwd=ROOT,
                         timeout=300, check=True)
    assert out.stdout.split() == ["compiled", "1.0", "1.0", "True", "1"]
    assert "raised uncompiled" in out.stderr


COLD = """
import json, time
t0 = time.perf_counter()
from dgenv.envs import make_parallel
from dgenv.sim import tiers
env = make_parallel("ieee37_3mt_v0")
env.reset(seed=0)
env.step({a: env.action_space(a).sample() for a in env.agents})
print(json.dumps({"tier": tiers.tier(), "started": tiers._State.started, "s": time.perf_counter() - t0}))
"""


@pytest.mark.slow
def test_a_cold_process_steps_uncompiled_and_starts_one_background_compile(tmp_path):
    """An empty cache in the default mode: the first step runs uncompiled, the process starts the
    background warmup (which holds the lock and writes its pid), and a second cold process does
    not start another. The warmup is stopped here, before it finishes."""
    cache = tmp_path / "cache"
    env = {**os.environ, "DGENV_JIT": "auto", "NUMBA_CACHE_DIR": str(cache)}
    try:
        first = subprocess.run([sys.executable, "-c", COLD], capture_output=True, text=True, env=env, cwd=ROOT,
                               timeout=300, check=True)
        rec = json.loads(first.stdout.splitlines()[-1])
        assert rec["tier"] == "python" and rec["started"] is True
        assert "compile in the background" in first.stderr
        second = subprocess.run([sys.executable, "-c", COLD], capture_output=True, text=True, env=env, cwd=ROOT,
                                timeout=300, check=True)
        rec2 = json.loads(second.stdout.splitlines()[-1])
        assert rec2["tier"] == "python" and rec2["started"] is False
        numba.config.CACHE_DIR, saved = str(cache), numba.config.CACHE_DIR
        try:
            assert tiers.compile_running() and not tiers.compiled_here()
        finally:
            numba.config.CACHE_DIR = saved
    finally:
        pid = int((cache / tiers.PID).read_text())
        os.killpg(pid, signal.SIGKILL)


@pytest.fixture
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_the_lock_admits_one_background_compile_and_the_marker_is_versioned(own_cache):
    sleeper = [sys.executable, "-c", "import time; time.sleep(1.5)"]
    assert not tiers.compile_running()
    assert tiers.start_background(sleeper)
    assert tiers.compile_running()
    assert not tiers.start_background(sleeper)     # the lock is held by the first
    deadline = time.monotonic() + 30
    while tiers.compile_running() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not tiers.compile_running()            # released when the child exits
    assert not tiers.compiled_here()
    tiers.write_marker()
    assert tiers.compiled_here()
    assert json.loads((own_cache / tiers.MARKER).read_text())["schema"] == tiers.MARKER_SCHEMA
    assert [p.name for p in own_cache.iterdir() if p.name.endswith(".tmp")] == []


def test_the_background_warmup_compiles_the_waiting_process_s_kernels_first(own_cache, monkeypatch):
    """The parts a first run has used go to its background warmup (``tiers.FIRST_VARIABLE``),
    which puts the cases of those kernels first in each of its processes."""
    from dgenv import warmup

    monkeypatch.setattr(tiers._State, "parts", {"kernel_00000000000000bb", "environments"})
    probe = [sys.executable, "-c", f"import os; print(os.environ[{tiers.FIRST_VARIABLE!r}])"]
    assert tiers.start_background(probe)
    deadline = time.monotonic() + 30
    while tiers.compile_running() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert (own_cache / tiers.LOG).read_text().strip() == "environments,kernel_00000000000000bb"
    cases = (("a", True), ("b", False), ("c", True))
    part_of = {"a": "kernel_00000000000000aa", "b": "kernel_00000000000000bb", "c": "kernel_00000000000000bb"}.get
    assert warmup.first_used(cases, {"kernel_00000000000000bb", "environments"}, part_of) == (
        ("b", False), ("c", True), ("a", True))
    assert warmup.first_used(cases, set(), part_of) == cases
    assert warmup.kernel_part("ieee37_2mt") == warmup.kernel_part("ieee37_3mt") != warmup.kernel_part("aens")


def test_a_long_run_switches_to_the_compiled_tier(monkeypatch):
    monkeypatch.setenv("DGENV_JIT", "auto")
    monkeypatch.setattr(tiers._State, "tier", "python")
    monkeypatch.setattr(tiers._State, "functions", [])
    tiers.expect_steps(tiers.PYTHON_TIER_MAX_STEPS)
    assert tiers.tier() == "python"
    tiers.expect_steps(tiers.PYTHON_TIER_MAX_STEPS + 1)
    assert tiers.tier() == "compiled"


def test_an_unknown_mode_is_named(monkeypatch):
    monkeypatch.setenv("DGENV_JIT", "fast")
    with pytest.raises(ValueError, match="DGENV_JIT.*'fast'"):
        tiers.mode()


def test_long_commands_run_compiled_from_the_start(monkeypatch):
    """``dgenv reproduce``, ``bench``, ``study`` and the other long commands compile in their
    own process (and their children's) instead of starting uncompiled."""
    from dgenv import cli

    monkeypatch.delenv("DGENV_JIT", raising=False)
    monkeypatch.setattr(tiers._State, "tier", "python")
    monkeypatch.setattr(tiers._State, "functions", [])
    assert {"reproduce", "bench", "study"} <= cli.LONG_COMMANDS and "simulate" not in cli.LONG_COMMANDS
    cli._compiled_from_the_start()
    assert tiers.tier() == "compiled" and os.environ["DGENV_JIT"] == "inline"


@pytest.fixture
def uncompiled_process(own_cache, monkeypatch):
    """This process's tier state as a cold process has it, with one uncompiled function."""
    from numba.core.registry import CPUDispatcher

    monkeypatch.setenv("DGENV_JIT", "auto")
    fn = numba.njit(lambda x: x + 1.0)
    monkeypatch.setattr(tiers._State, "tier", "python")
    monkeypatch.setattr(tiers._State, "functions", [])
    monkeypatch.setattr(tiers._State, "started", False)
    monkeypatch.setattr(tiers._State, "checked", time.monotonic())  # no look at the cache on the first call
    monkeypatch.setattr(tiers, "start_background", lambda: pytest.fail("no background compile here"))
    tiers.tiered(fn, internal=False)
    assert type(fn) is tiers.Uncompiled and fn(1.0) == 2.0 and fn.signatures == []
    return fn, CPUDispatcher


def test_the_marker_switches_a_running_process_at_its_next_call(uncompiled_process, monkeypatch):
    fn, compiled_class = uncompiled_process
    monkeypatch.setattr(tiers, "compile_running", lambda: True)   # a background compile is running
    tiers._State.checked = 0.0
    assert fn(1.0) == 2.0 and tiers.tier() == "python"
    tiers.write_marker()
    tiers._State.checked = 0.0
    assert fn(2.0) == 3.0
    assert tiers.tier() == "compiled" and type(fn) is compiled_class and len(fn.signatures) == 1


def test_a_background_compile_that_stopped_unmarked_makes_the_process_compile(uncompiled_process, capsys):
    fn, compiled_class = uncompiled_process
    tiers._State.started = True                   # this process started one; no lock held, no marker
    tiers._State.checked = 0.0
    assert fn(1.0) == 2.0
    assert tiers.tier() == "compiled" and type(fn) is compiled_class
    assert "stopped unfinished" in capsys.readouterr().err


def test_the_parts_a_process_uses_switch_it_before_the_whole_warmup_ends(uncompiled_process, monkeypatch):
    """Its model set's kernel marked, and the environments' bookkeeping once it has called it:
    the process switches without waiting for the other parts."""
    fn, compiled_class = uncompiled_process
    monkeypatch.setattr(tiers, "compile_running", lambda: True)
    monkeypatch.setattr(tiers._State, "parts", set())
    tiers.note_part("kernel_0123456789abcdef")    # as dgenv.sim.kernels does for a set it loads
    bookkeeping = tiers.tiered(numba.njit(lambda x: x * 2.0), internal=False, part="environments")
    assert bookkeeping(1.0) == 2.0 and tiers._State.parts == {"kernel_0123456789abcdef", "environments"}
    tiers.write_marker("kernel_0123456789abcdef")
    tiers._State.checked = 0.0
    fn(1.0)
    assert tiers.tier() == "python"               # the environments are not marked yet
    tiers.write_marker("environments")
    tiers._State.checked = 0.0
    fn(1.0)
    assert tiers.tier() == "compiled" and type(fn) is compiled_class and not tiers.compiled_here()
