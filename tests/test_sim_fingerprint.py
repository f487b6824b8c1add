"""The simulator's behaviour lock: ``scripts/sim_fingerprint.py`` rerun against the stored
``tests/data/sim_fingerprint.json``.

Every recorded array, the speed integral, the linearisation's state matrix and state names
and the ANDES export must be bit-identical (equal SHA-256); the eigenvalues, whose last bits
LAPACK may vary, agree to 1e-9 of the largest. On a CPU other than the one the file was made on
(compiled code may round differently there) the hashes are not compared; the statuses, steps
and largest values must still agree (to 1e-6). A deliberate change of behaviour regenerates
the file: ``python scripts/sim_fingerprint.py tests/data/sim_fingerprint.json``.

The fingerprint is taken twice in subprocesses that share an empty numba cache: the first time
two processes at once compile every kernel (each for its half of the cases), the second time one
process loads them from the cache. Both must equal the stored file:
the simulator's results may not depend on where its machine code came from (``dgenv.sim.jit``
explains why the kernels are compiled without ``fastmath``).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
STORED = ROOT / "tests" / "data" / "sim_fingerprint.json"


def _fingerprint(out: Path, cache: Path, parts: int = 1) -> dict:
    """The fingerprint script in ``parts`` processes at once (each its share of the cases, the
    same cache), merged."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    script = str(ROOT / "scripts" / "sim_fingerprint.py")
    files = [out.with_suffix(f".{k}.json") for k in range(parts)]
    procs = [subprocess.Popen([sys.executable, script, str(f), "--part", f"{k}/{parts}"], cwd=ROOT, env=env)
             for k, f in enumerate(files)]
    assert all(p.wait() == 0 for p in procs), "a fingerprint process failed"
    merged = json.loads(files[0].read_text())
    for f in files[1:]:
        part = json.loads(f.read_text())
        assert part["cpu"] == merged["cpu"]
        merged["cases"].update(part["cases"])
    return merged


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fp")
    compiled = _fingerprint(tmp / "compiled.json", tmp / "cache", parts=2)     # each model set compiled once
    assert any((tmp / "cache").rglob("*.nbi")), "the first run wrote no cache"
    return compiled, _fingerprint(tmp / "cached.json", tmp / "cache")


@pytest.fixture(scope="module")
def both(runs):
    return json.loads(STORED.read_text()), runs[1]


def test_compiled_and_cached_kernels_give_the_same_bits(runs):
    compiled, cached = runs
    assert compiled == cached


def test_same_cases(both):
    old, new = both
    assert sorted(new["cases"]) == sorted(old["cases"])


@pytest.mark.parametrize("name", sorted(json.loads(STORED.read_text())["cases"]))
def test_case_unchanged(both, name):
    old, new = both
    a, b = old["cases"][name], new["cases"][name]
    for key in ("dt", "fault", "set_param", "status", "t_stop"):
        assert b[key] == a[key], key
    assert b["step_limit"][1] == a["step_limit"][1]
    lam_a, lam_b = np.array(a["eigenvalues"]), np.array(b["eigenvalues"])
    assert lam_a.shape == lam_b.shape
    assert np.abs(lam_a - lam_b).max() <= 1e-9 * max(1.0, np.abs(lam_a).max())
    same_cpu = new["cpu"] == old["cpu"]
    for arr in a["arrays"]:
        assert b["arrays"][arr]["shape"] == a["arrays"][arr]["shape"], arr
        if same_cpu:
            assert b["arrays"][arr]["sha256"] == a["arrays"][arr]["sha256"], f"{name}: {arr} changed"
        else:
            assert np.isclose(b["arrays"][arr]["max_abs"], a["arrays"][arr]["max_abs"], rtol=1e-6, atol=1e-9), arr
    if same_cpu:
        for key in ("j_speed", "t", "A", "states", "andes_export"):
            assert b[key] == a[key], f"{name}: {key} changed"
        assert b["step_limit"] == a["step_limit"]
        assert b["dxdt0_max"] == a["dxdt0_max"]
    else:
        for key in ("t", "states", "andes_export"):
            assert b[key] == a[key], f"{name}: {key} changed"
