"""The kernel compiled per model set (``dgenv/sim/kernels.py``): which set a case needs, the
generated dispatch and kernel texts, module reuse, and that a case's results do not depend on
the set its kernel was compiled for."""

import inspect
import os
import subprocess
import sys

import numpy as np
import pytest

from dgenv.cases import load_case
from dgenv.sim import dispatch, kernel, kernels
from dgenv.sim.engine import Simulator
from dgenv.sim.events import line_fault
from dgenv.sim.models import REGISTRY
from dgenv.sim.system import DynamicSystem

UNTYPED = {n for n, s in REGISTRY.items() if not s.typed}


@pytest.mark.parametrize("case, typed, zip_loads", [
    ("ieee37_3mt", {"GENROU", "SEXS", "ROWEN"}, False),
    ("ieee37_mt_sofc", {"GENROU", "SOFC", "SEXS", "ROWEN"}, False),
    ("aens", {"GENROU", "Motor3", "SEXS", "ROWEN"}, True),
    ("wscc9", {"GENROU", "EXST1"}, False),
    ("wscc9_gencls", {"GENCLS"}, False),
])
def test_model_set_is_the_models_in_the_rows(case, typed, zip_loads):
    models, zips = kernels.model_set(DynamicSystem(load_case(case)))
    assert models == frozenset(typed | UNTYPED)
    assert zips is zip_loads


def test_dispatch_for_a_subset_calls_only_its_models():
    text = dispatch.source({"GENCLS"} | UNTYPED)
    body = text.split("def derivatives(")[1].split("\n\n\n")[0]
    assert "_genrou.derivatives(" in body                 # GENCLS runs on GENROU's functions
    for absent in ("_sexs", "_exst1", "_rowen", "_gast", "_tgov1", "_sofc", "_motor3"):
        assert absent not in text, absent
    assert f"vf = ep[g, {kernel.L.E_VF0}]" in body        # no exciter model: the initial field voltage
    assert "kind == 2" in text.split("def speed_guarded(")[1]
    compile(text, "device_dispatch.py", "exec")


def test_unknown_model_name_is_refused_before_anything_is_written():
    with pytest.raises(ValueError, match="NOSUCH"):
        kernels.source({"GENROU", "NOSUCH"}, False)
    with pytest.raises(ValueError, match="NOSUCH"):
        dispatch.source({"NOSUCH"})


def test_kernel_copy_sets_its_model_set_and_load_solver():
    text = kernels.source({"GENROU", "SEXS"}, zip_loads=False)
    assert "MODELS = ('GENROU', 'SEXS')" in text
    assert "ZIP_LOADS = False" in text
    assert text.count("\n") == inspect.getsource(kernel).count("\n")     # two lines changed, no more
    mod = kernels.for_set({"GENROU", "SEXS"}, zip_loads=False)
    assert mod.MODELS == ("GENROU", "SEXS") and mod.ZIP_LOADS is False
    assert mod.D.__file__ != dispatch.compiled.__file__
    assert kernels.for_set({"SEXS", "GENROU"}, zip_loads=False) is mod        # one module per set and process
    assert kernels.for_set({"GENROU", "SEXS"}, zip_loads=True) is not mod


def test_simulators_of_one_case_share_a_kernel_and_other_cases_get_their_own():
    a = Simulator(load_case("ieee37_3mt"), record="none", parallel=False)
    b = Simulator(load_case("ieee37_3mt_ends"), record="none", parallel=False)
    c = Simulator(load_case("wscc9"), record="none", parallel=False)
    assert a._kernel is b._kernel
    assert c._kernel is not a._kernel
    assert a._kernel.ZIP_LOADS is False


@pytest.mark.slow
def test_a_case_gives_the_same_bits_on_a_kernel_of_more_models():
    """The feeder's fault run on its own set's kernel and on one compiled for more models of
    every family and with the ZIP solver: identical records (the other models' branches and the
    load solver, unused, change nothing)."""
    def run(kern):
        sim = Simulator(load_case("ieee37_3mt"), record="gens", parallel=False)
        if kern is not None:
            sim._kernel, sim._run = kern, kern.run_serial
        sim.add_events(line_fault(sim.system.net, 8, 9, 0.3, 0.42, "trip"))
        return sim.run(1.0)
    own = kernels.model_set(DynamicSystem(load_case("ieee37_3mt")))[0]
    more = kernels.for_set(own | {"GENCLS", "EXST1", "TGOV1"}, zip_loads=True)
    a, b = run(None), run(more)
    for name in ("delta", "omega", "vt", "pe"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_warmup_covers_the_model_set_of_every_shipped_case():
    """Every case's set is warmed, with the thread-pool kernel for the cases with environments."""
    from dgenv.cases import list_cases
    from dgenv.cases.profiles import PROFILES
    from dgenv.warmup import PARTS

    warmed = {}
    for part in PARTS.values():
        for name, pool in part:
            key = kernels.model_set(DynamicSystem(load_case(name)))
            warmed[key] = warmed.get(key, False) or pool
    for name in list_cases():
        key = kernels.model_set(DynamicSystem(load_case(name)))
        assert key in warmed, name
        assert warmed[key] or name not in PROFILES, name


@pytest.mark.slow
def test_thread_pool_and_serial_kernels_share_the_scenario_body(tmp_path):
    """From an empty cache, the serial and the thread-pool kernel compile one scenario body
    (the parallel loop passes the serial loop's int64 index; prange's uint64 would compile the
    scenario body and everything below it a second time)."""
    code = ("from dgenv.cases import load_case; from dgenv.sim.engine import Simulator\n"
            "a = Simulator(load_case('wscc9_gencls'), batch=2, record='gens', parallel=False); a.advance(0.02)\n"
            "b = Simulator(load_case('wscc9_gencls'), batch=2, record='gens', parallel=True); b.advance(0.02)\n"
            "print(len(a._kernel._advance_scenario.signatures), len(a._kernel._rk4.signatures))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")})
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["1", "1"]


def test_an_internal_function_may_not_allocate():
    """``jit(internal=True)`` compiles without reference counting (``dgenv.sim.jit``): a function
    that allocates an array cannot be compiled so, and says so when its caller compiles."""
    import numba

    from dgenv.sim.jit import jit

    @jit(internal=True)
    def scratch(n):
        return np.zeros(n)

    @jit
    def first_of_scratch(n):
        return scratch(n)[0]

    with pytest.raises(numba.core.errors.TypingError, match="zeros"):
        first_of_scratch(3)
