"""The compiled kernel for a model set: what a system runs on.

``dgenv/sim/kernel.py`` compiled with the device dispatch of every registered model is most of
a cold start's compile time (its network-and-device function alone took 14 s of 42 s to a first
environment step, 2026-12-21). A system needs only the models in its rows, so it runs on a copy
of that module made for its set (:func:`for_system`): the same text with two lines set, its
model set (``MODELS``, the dispatch generated for those models only) and whether it solves ZIP
loads (``ZIP_LOADS``, a compile-time constant that leaves the load solver's code out of a case
without them). Each copy is a module of its own, written once per content into numba's cache
directory (``dispatch.load_generated``), so numba caches each set's compiled code apart, and
sets never mix: the same equations, the same results to the bit (``tests/test_kernels.py``).
"""

from __future__ import annotations

import functools
import inspect

from . import dispatch, kernel, tiers

_MODELS_LINE = "MODELS = None  # model set of this kernel: None, every registered model; a tuple in a per-set copy"
_ZIP_LINE = "ZIP_LOADS = True  # whether this kernel solves ZIP loads (False in a per-set copy for a case without)"


def source(models, zip_loads: bool) -> str:
    """The text of the kernel for ``models`` (model names) and ``zip_loads``."""
    text = inspect.getsource(kernel)
    for line in (_MODELS_LINE, _ZIP_LINE):
        if text.count(line) != 1:
            raise RuntimeError(f"dgenv.sim.kernel: the line {line!r} must appear once")
    names = tuple(sorted(dispatch.checked_models(models)))     # a clear error before any file is written
    text = text.replace(_MODELS_LINE, f"MODELS = {names!r}  # the model set of this copy (dgenv.sim.kernels)")
    return text.replace(_ZIP_LINE, f"ZIP_LOADS = {bool(zip_loads)!r}  # whether this copy solves ZIP loads")


def for_set(models, zip_loads: bool):
    """The kernel module for ``models`` and ``zip_loads`` (made and imported once per process)."""
    return _module(frozenset(models), bool(zip_loads))


@functools.lru_cache(maxsize=None)
def _module(models: frozenset, zip_loads: bool):
    module = dispatch.load_generated("kernel", source(models, zip_loads))
    tiers.note_part(dispatch.generated_key(module))     # a first run switches once this set is compiled
    return module


def model_set(system) -> tuple:
    """``(models, zip_loads)`` of a :class:`~dgenv.sim.system.DynamicSystem`: the models its rows
    name (``dispatch.models_of``) and whether it has ZIP loads."""
    rows = {"mach": system.mach, "exc": system.exc, "gov": system.gov}
    return dispatch.models_of(rows), bool(system.zip_si.shape[0] > 0)


def for_system(system):
    """The kernel module a system runs on (:func:`for_set` of its :func:`model_set`)."""
    return for_set(*model_set(system))
