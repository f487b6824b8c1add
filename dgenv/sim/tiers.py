"""Two tiers for every compiled function: run uncompiled until this machine's compile is done.

Compiling the kernels of one case takes numba 15-30 s on two cores; the same Python code run
uncompiled reaches a first environment step in about a second and simulates 5 s of a feeder
in about one (about 30 times slower per environment step than compiled code, and hundreds of
times slower per scenario in a large batch). So a process that finds no finished compile for
this source (the marker :data:`MARKER` in numba's cache directory, ``dgenv.sim.jit``) starts in
the **uncompiled tier**: a Python call into a compiled function runs its Python code
(``py_func``), and every call it makes to other compiled functions does the same. On its first
such call the process starts ``dgenv warmup`` in the background (a detached process on the
other core, under the lock :data:`LOCK`, log in :data:`LOG`); once the warmup writes the marker,
or has marked the parts this process uses (its model sets' kernels and, if it called them, the
environments' bookkeeping, :data:`PART_MARKER`), the next call from Python switches the process
to the **compiled tier** for good, loading the compiled code from the cache. The switch happens
between calls from Python, and it changes the class of each function object (to ``numba``'s
``CPUDispatcher``), so code that holds a function keeps working and a compiled process pays
nothing for the tiers.

Both tiers give the same bits: the kernels use IEEE arithmetic as written (no ``fastmath``),
Python's ``math`` calls the same C library as numba's compiled code, and where NumPy scalars
round differently from numba (complex division) the kernels divide part by part
(``tests/test_tiers.py`` compares the tiers on every shipped case). Where uncompiled Python
raises (``math.sqrt`` of a negative number, an overflow, a division of Python floats by zero)
and compiled code gives NaN or inf, the call's array arguments are restored from a copy taken
before it, the process switches to the compiled tier (compiling here what it lacks), and the
call runs again compiled.

The process also switches, compiling what it needs itself, when one call would be long
uncompiled (a batched run of more than :data:`PYTHON_TIER_MAX_STEPS` scenario-steps, see
:func:`expect_steps`) or when the background compile stopped without writing the marker.

``DGENV_JIT`` chooses: ``auto`` (the default, as above), ``inline`` (always compiled: a cold
process compiles what it calls, and waits for it) or ``python`` (uncompiled, no background
compile, until :func:`use_compiled`; for debugging a model in Python). Without ``fcntl`` (no
file locks) ``auto`` behaves as ``inline``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

import numba as nb
import numpy as np
from numba.core.registry import CPUDispatcher

MODES = ("auto", "inline", "python")
MARKER = "compiled.json"
"""File written (atomically) in the cache directory by ``dgenv warmup`` once every kernel is
compiled: ``{"schema": 1, "numba": ..., "written": ...}``."""
PART_MARKER = "compiled-{}.json"
"""The same for one part of the warmup, written as soon as it is compiled: ``kernel_<hash>`` (a
model set's kernel, ``dgenv.sim.kernels``, with the system set-up and linearisation that go
with it) or the name given to ``jit(part=...)`` (the environments' bookkeeping)."""
MARKER_SCHEMA = 1
LOCK = "warmup.lock"
"""The lock (``flock``) held by the process that compiles for this cache directory."""
LOG = "warmup.log"
"""The background warmup's output."""
PID = "warmup.pid"
"""The process id of the last background warmup started (also its process group)."""
PYTHON_TIER_MAX_STEPS = 20_000
"""Scenario-steps (``batch x steps``) above which one simulator call switches to the compiled
tier rather than run uncompiled (20,000 steps: about 20 s uncompiled on the development
machine, about the compile time of one case)."""
_POLL_S = 1.0                       # the marker and the lock are looked at most once a second
FIRST_VARIABLE = "DGENV_WARMUP_FIRST"
"""The environment variable in which a first run hands its background warmup the parts it has
used so far (:data:`PART_MARKER` names, comma-separated): the warmup compiles their cases first."""

try:
    import fcntl
except ImportError:                 # pragma: no cover - no file locks (Windows)
    fcntl = None


def mode() -> str:
    """``DGENV_JIT`` (``ValueError`` naming it when it is not one of :data:`MODES`)."""
    value = os.environ.get("DGENV_JIT", "auto")
    if value not in MODES:
        raise ValueError(f"DGENV_JIT must be one of {', '.join(MODES)}, got {value!r}")
    return "inline" if value == "auto" and fcntl is None else value


def cache_path(name: str) -> str:
    """``name`` in numba's cache directory (set by ``dgenv.sim.jit``)."""
    return os.path.join(nb.config.CACHE_DIR, name)


def _marker(part: str | None) -> str:
    return MARKER if part is None else PART_MARKER.format(part)


def compiled_here(part: str | None = None) -> bool:
    """Whether the marker of a finished compile (of ``part``, :data:`PART_MARKER`; None: of
    everything) exists for this cache directory."""
    return os.path.isfile(cache_path(_marker(part)))


def write_marker(part: str | None = None) -> None:
    """Write the marker of ``part`` (None: :data:`MARKER`) atomically (a temporary file renamed
    over it)."""
    os.makedirs(nb.config.CACHE_DIR, exist_ok=True)
    name = _marker(part)
    tmp = cache_path(f".{name}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        json.dump({"schema": MARKER_SCHEMA, "numba": nb.__version__, "written": time.time()}, f)
    os.replace(tmp, cache_path(name))


def note_part(part: str) -> None:
    """Record that this process uses ``part`` (:data:`PART_MARKER`): a model-set kernel it
    loaded, or the part of a function it called."""
    _State.parts.add(part)


def _needs_compiled() -> bool:
    """Whether every part this process has used so far is marked compiled."""
    return bool(_State.parts) and all(compiled_here(p) for p in _State.parts)


def open_lock() -> int:
    """A descriptor of :data:`LOCK` (created if missing)."""
    os.makedirs(nb.config.CACHE_DIR, exist_ok=True)
    return os.open(cache_path(LOCK), os.O_RDWR | os.O_CREAT, 0o644)


def try_lock() -> int | None:
    """A descriptor holding :data:`LOCK` (closing it releases the lock), or None when another
    process holds it."""
    fd = open_lock()
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    return fd


def compile_running() -> bool:
    """Whether some process holds :data:`LOCK` (a warmup compiling for this cache directory)."""
    if fcntl is None:
        return False
    fd = try_lock()
    if fd is None:
        return True
    os.close(fd)
    return False


def start_background(command=None) -> bool:
    """Start ``command`` (default: ``python -m dgenv warmup --background``) detached, holding
    :data:`LOCK` for as long as it runs (the descriptor passed in ``DGENV_WARMUP_LOCK_FD``),
    output to :data:`LOG`. Returns False, starting nothing, when another process holds the lock."""
    fd = try_lock()
    if fd is None:
        return False
    command = command or [sys.executable, "-m", "dgenv", "warmup", "--background"]
    env = {**os.environ, "DGENV_JIT": "inline", "DGENV_WARMUP_LOCK_FD": str(fd),
           FIRST_VARIABLE: ",".join(sorted(_State.parts))}
    try:
        with open(cache_path(LOG), "w") as log:
            child = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=log, stderr=log, env=env,
                                     pass_fds=(fd,), start_new_session=True)
        with open(cache_path(PID), "w") as f:
            f.write(f"{child.pid}\n")
    finally:
        os.close(fd)                # the child's copy keeps the lock
    return True


class _State:
    tier = "compiled"               # "python" or "compiled"
    calls = threading.local()       # .depth: this thread's calls into the uncompiled tier now running
    started = False                 # whether this process started the background compile
    checked = 0.0                   # time.monotonic() of the last look at the marker and lock
    functions: list = []            # the functions in the uncompiled tier
    parts: set = set()              # the parts (PART_MARKER) this process has used


def tier() -> str:
    """``"python"`` (uncompiled) or ``"compiled"``: the tier of this process."""
    return _State.tier


def begin() -> None:
    """Choose the process's first tier (called once, by ``dgenv.sim.jit`` at import): uncompiled
    in ``python`` mode, and in ``auto`` mode when no finished compile is marked."""
    if nb.config.DISABLE_JIT:
        return
    m = mode()
    if m == "python" or (m == "auto" and not compiled_here()):
        _State.tier = "python"


def tiered(dispatcher, internal: bool, part: str | None = None):
    """Register ``dispatcher`` (just made by ``numba.njit``) with the uncompiled tier while the
    process is in it; a function ``internal`` to compiled code stays uncompiled when called
    from Python even after the switch (compiled, it has no wrapper that Python could call).
    Calling it from Python records ``part`` (the warmup's marker that covers it) as used."""
    if _State.tier == "python":
        dispatcher.__class__ = Uncompiled
        dispatcher._dgenv_internal = internal
        dispatcher._dgenv_part = part
        _State.functions.append(dispatcher)
    return dispatcher


def use_compiled(reason: str | None = None) -> None:
    """Switch this process to the compiled tier (``reason``, when given, printed on stderr: the
    compile it causes here). No effect when already compiled."""
    if _State.tier == "compiled":
        return
    _State.tier = "compiled"
    for d in _State.functions:
        if not d._dgenv_internal:
            d.__class__ = CPUDispatcher
    if reason:
        print(f"dgenv: compiling the kernels in this process ({reason}; about 20 s for one case)",
              file=sys.stderr)


def expect_steps(steps: int) -> None:
    """Called before a simulator call of ``steps`` scenario-steps: switch to the compiled tier
    when the call would be long uncompiled (:data:`PYTHON_TIER_MAX_STEPS`)."""
    if _State.tier == "python" and steps > PYTHON_TIER_MAX_STEPS and mode() == "auto":
        use_compiled(f"a run of {steps:,} scenario-steps")


def _poll() -> None:
    """Between calls from Python: switch when the compile is marked done; start the background
    compile when none runs; compile here when the one this process started stopped unfinished."""
    now = time.monotonic()
    if mode() != "auto" or now - _State.checked < _POLL_S:
        return
    _State.checked = now
    if compiled_here() or _needs_compiled():
        use_compiled()
        return
    try:
        if compile_running():
            return
        if compiled_here():         # finished between the two looks
            use_compiled()
        elif _State.started:
            use_compiled(f"the background compile stopped unfinished; see {cache_path(LOG)}")
        else:
            _State.started = start_background()
            if _State.started:
                print(f"dgenv: first run of this version here: the kernels compile in the background "
                      f"(dgenv warmup, about a minute on two cores, once; log: {cache_path(LOG)}); until "
                      f"then they run uncompiled, slower", file=sys.stderr)
    except OSError as exc:          # no usable cache directory: nothing to compile into
        use_compiled(f"no background compile: {exc}")


def _arrays(args, out):
    for a in args:
        if isinstance(a, np.ndarray):
            if a.flags.writeable:
                out.append(a)
        elif isinstance(a, (tuple, list)):
            _arrays(a, out)
    return out


class Uncompiled(CPUDispatcher):
    """A compiled function in the uncompiled tier: called from Python, it runs its Python code
    (see the module docstring). Compiled callers call it compiled, as any numba function.

    A call made while another call of the same thread runs uncompiled is part of that call and
    runs its Python code directly. Another thread may switch the process meanwhile: the calls
    still running then call the switched functions compiled, with the same bits."""

    _dgenv_internal = False
    _dgenv_part = None

    def __call__(self, *args, **kws):
        calls = _State.calls
        depth = getattr(calls, "depth", 0)
        if depth:
            return self.py_func(*args, **kws)
        if _State.tier == "python":
            if self._dgenv_part is not None:
                _State.parts.add(self._dgenv_part)
            _poll()
        elif not self._dgenv_internal:              # e.g. unpickled after the switch
            self.__class__ = CPUDispatcher
        if self.__class__ is not Uncompiled:        # switched
            return self(*args, **kws)
        rerun = _State.tier == "python" and not self._dgenv_internal
        saved = [(a, a.copy()) for a in _arrays(args, [])] if rerun else []
        calls.depth = 1
        try:
            with np.errstate(all="ignore"):
                return self.py_func(*args, **kws)
        except (ArithmeticError, ValueError):
            if not rerun:
                raise
        finally:
            calls.depth = 0
        for a, copy in saved:
            np.copyto(a, copy)
        use_compiled(f"{self.py_func.__name__} raised uncompiled where compiled code gives inf or NaN")
        return self(*args, **kws)
