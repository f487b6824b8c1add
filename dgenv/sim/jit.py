"""Compilation settings shared by every compiled function of the simulator.

``error_model="numpy"``: a division by zero gives inf/NaN (caught by the engine's
divergence check) instead of a Python exception, which also removes a branch from every
division in the inner loop. ``cache=True`` keeps the compiled code between runs.

No ``fastmath``: IEEE 754 arithmetic as written, so a result depends on the inputs only. With
any of its value-changing flags (contraction into FMA instructions, reassociation, reciprocal
approximations) the rounding depends on how LLVM inlined and scheduled the code, and that
differs between code a process compiles for itself (where a caller may call a callee compiled
separately in the same process) and the same code loaded from numba's cache (where each entry
point carries its own copy of its callees): a first run from an empty cache and every later run
differed in the last bits (8.5e-14 rad of rotor angle after 1.5 s on ``aens``, and an episode's
verdict where a threshold was grazed). ``tests/test_sim_fingerprint.py`` checks that the two
now give the same bits. The price is about 10 % of the kernel's speed (measured on the
development machine, 2026-12-21, noisy).

Numba's cache is keyed by the file of each compiled function only, not by the files of the
functions it inlines: an edit to a device model would leave the engine's cached kernel stale.
The cache therefore lives in a directory named after a hash of every simulator source file
(``$NUMBA_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/dgenv-numba/<hash>`` or ``~/.cache/...``);
the environments' compiled bookkeeping is cached there too. When that directory does not exist
yet, importing this module says on stderr that the kernels are being compiled.

Functions called only from compiled code (``internal=True``) are compiled without numba's
reference counting (``_nrt=False``): they allocate nothing, and every array they get lives in
the caller. With it, each array argument and each view (``x[b]``, ``w[0]``) cost an atomic
increment and decrement of its parent's count: 40 % of the batched kernel's time on one thread,
and worse on two, whose threads increment the same parents' counts. Without it the batched
simulator ran 1.6-1.8 times faster (B = 1024 on two threads: 8,500 against 4,800 scenario-s/s,
``ieee37_3mt`` without prime movers, 2026-12-21, load about 1), with the same bits
(``tests/test_sim_fingerprint.py``). A function that needs to allocate fails to compile
internal, so the rule cannot be broken silently.
"""

import hashlib
import os
from pathlib import Path

import numba as nb

from . import tiers


def _cache_dir() -> str:
    src = Path(__file__).parent
    digest = hashlib.sha256()
    for path in sorted(src.rglob("*.py")):
        digest.update(path.relative_to(src).as_posix().encode())
        digest.update(path.read_bytes())
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "dgenv-numba", digest.hexdigest()[:16])


if not os.environ.get("NUMBA_CACHE_DIR"):
    nb.config.CACHE_DIR = _cache_dir()

# OpenMP threads that wait sleep instead of spinning, unless the user chose: with spinning, numba's
# thread pool on a 2-core machine whose other core is busy ran a batch 2.6 times slower than one
# thread; sleeping, it stays at least as fast as one thread and keeps most of the gain on a quiet
# machine (vector env, N = 64, 2026-12-21: 78,600 env-steps/s with one thread, 115,000 spinning and
# 105,000 sleeping with two; with the other core busy 77,100, 29,500 and 81,600). A bounded spin
# (GOMP_SPINCOUNT 30,000-1,000,000) lost 1.6-4.6 times against sleeping beside a busy process
# (docs/ROADMAP.md). Read when the OpenMP runtime starts, so it is set here, before any parallel
# kernel runs.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

tiers.begin()

# A first run of this source on this machine, compiling in the process (``DGENV_JIT=inline``),
# compiles every kernel it uses (15-30 s for one case on two cores, ``dgenv bench --cold-start``);
# say so once, before the wait, on stderr. (In the default mode the kernels run uncompiled while
# a background process compiles them: ``dgenv.sim.tiers`` says so when it starts it.)
if tiers.tier() == "compiled" and not os.path.isdir(nb.config.CACHE_DIR):
    import sys

    print(f"dgenv: first run of this version here: compiling the simulator's kernels into "
          f"{nb.config.CACHE_DIR} (about 20 s for one case, once)", file=sys.stderr)


def jit(fn=None, *, inline: str = "never", parallel: bool = False, internal: bool = False, part: str | None = None):
    """``numba.njit`` with the project's settings. ``internal=True``: a function called from
    compiled code only, compiled without the wrappers that let Python (and C) call it and
    without reference counting (it may not allocate arrays: see the module docstring). In the
    uncompiled tier (``dgenv.sim.tiers``) Python calls run the function's Python code; ``part``:
    the warmup's marker that covers the function (``tiers.PART_MARKER``)."""
    def wrap(f):
        extra = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True, "_nrt": False} if internal else {}
        compiled = nb.njit(cache=True, error_model="numpy", inline=inline, parallel=parallel, **extra)(f)
        return tiers.tiered(compiled, internal, part)
    return wrap(fn) if fn is not None else wrap
