"""The kernel's device dispatch, generated from the model registry.

The compiled kernel (``kernel.py``) names no device model: it calls the functions of a module
generated here from ``models.REGISTRY``, which choose a model by the type code in its row
(``layout.TYPE_COLUMN``) and call the model module's compiled functions. A model module
provides, by family, functions with one signature each (units: per unit on the system base,
rad, s):

- machine (``"mach"``): ``internal_emf(x, g, mp) -> (E, rot)``, the EMF behind ``ra + j*xd2``
  in the network frame and the rotation from the network to the d-q frame; ``derivatives(x,
  dx, g, mp, id_, iq, te, pe, vt, online, vf, tm)``, which writes the machine's state
  derivatives (``vf``, ``tm``: the field voltage and the mechanical torque from the slot's
  controllers, for the machine models they drive: ``models.controlled_machines``). A model may
  run on another model's functions: ``KERNEL = <module>`` (GENCLS on GENROU's);
- stabiliser (``"pss"``): ``derivatives(x, dx, g, pp, omega, vt) -> vs``;
- exciter (``"exc"``): ``derivatives(x, dx, g, ep, mp, vt, vs, id_) -> vf``;
- governor (``"gov"``): ``derivatives(x, dx, g, gp, omega, pe, online) -> tm`` (system base);
- any family, optionally: ``clamp(x, g, row)``, the limits of anti-windup states after a step;
- a governor, optionally: ``exponential_rate(gp, g) -> float``, the linear decay rate (1/s,
  negative: none) of state ``EXPONENTIAL_STATE`` (index within the block), which the RK4 step
  integrates exponentially (``kernel._rk4``).

States a model leaves below its block's length get zero derivatives from the dispatch. A slot
whose exciter or governor row carries no type code gets the constant field voltage
``E_VF0`` or torque ``G_TM0`` its machine was initialised with.

The model calls of ``derivatives`` are written out in place, one loop over the slots, not calls
of per-family functions: each further level of inlined functions with array arguments costs
about 10 % of the kernel's speed (measured: 1.54 ms for a 5 s run of ``ieee37_3mt`` without
prime movers with the chains in place, 1.74-1.91 ms with per-family or per-slot functions).

The source is written once per content into numba's cache directory (the name carries a hash
of the text, so two versions never share a file) and imported from there, so that numba can
cache what it compiles from it. :func:`source` returns it for reading.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile

import numba as nb

from . import layout as L
from .models import (
    BLOCKS,
    REGISTRY,
    by_family,
    controlled_machines,
    kernel_module,
    of_code,
    slot_layout,
    state_count,
)

OUT_COLUMNS = 7
"""Columns of the per-slot network solution ``out`` the kernel fills and the device equations
read: terminal voltage, electrical power, speed, reactive power, d- and q-axis current and
electrical torque (pu, system base)."""
_MACHINE_ARGS = "x, dx, g, mp, id_, iq, te, pe, vt, online, vf, tm"


def _alias(mod) -> str:
    return "_" + mod.__name__.rsplit(".", 1)[-1]


def _codes_by_kernel(family: str, models) -> list:
    """``[(kernel module, [model names]), ...]`` of the typed models of ``family`` among
    ``models``, in registration order of the first model of each kernel."""
    out = []
    for name in by_family(family):
        s = REGISTRY[name]
        if not (s.typed and name in _dynamic(family, models)):
            continue
        mod = kernel_module(name)
        for entry in out:
            if entry[0] is mod:
                entry[1].append(name)
                break
        else:
            out.append((mod, [name]))
    return out


def _dynamic(family: str, models) -> tuple:
    """The models of ``family`` among ``models`` with compiled equations (a row builder's
    ``derivatives``)."""
    return tuple(n for n in by_family(family) if n in models and hasattr(kernel_module(n), "derivatives"))


def _test(var: str, names) -> str:
    return " or ".join(f"{var} == {REGISTRY[n].code}" for n in names)


def _zero_tail(indent: str, start: str, used: int, length: int) -> list:
    if used >= length:
        return []
    return [f"{indent}for k in range({used}, {length}):", f"{indent}    dx[g, {start} + k] = 0.0"]


def _machines(lay, models) -> list:
    ctrl = set(controlled_machines())
    lines = ["@jit(inline='always')", "def machine_emf(x, g, mp):",
             '    """The EMF and frame rotation of the machine in slot ``g``."""',
             f"    kind = mp[g, {L.M_KIND}]"]
    groups = _codes_by_kernel("mach", models)
    for i, (mod, names) in enumerate(groups[:-1]):
        lines += [f"    {'if' if i == 0 else 'elif'} {_test('kind', names)}:",
                  f"        e, rot = {_alias(mod)}.internal_emf(x, g, mp)"]
    lines += ["    else:" if len(groups) > 1 else "    if True:",
              f"        e, rot = {_alias(groups[-1][0])}.internal_emf(x, g, mp)", "    return e, rot", "", ""]
    lines += ["@jit(inline='always')",
              "def derivatives(x, dx, mp, ep, pp, gp, gon, out):",
              '    """State derivatives of every slot: its machine and, for a machine they drive, its'
              ' controllers, from the network solution in ``out``."""',
              "    for g in range(x.shape[0]):",
              "        vt, pe, omega, id_, iq, te = out[g, 0], out[g, 1], out[g, 2], out[g, 4], out[g, 5], out[g, 6]",
              "        online = gon[g] > 0.0",
              f"        kind = mp[g, {L.M_KIND}]"]
    for i, (mod, names) in enumerate(groups):
        last = i == len(groups) - 1
        ind = "            "
        lines.append("        else:" if last and i else f"        {'if' if i == 0 else 'elif'} {_test('kind', names)}:")
        if all(n in ctrl for n in names):
            where = (lay, models)
            lines += _controller("pss", "vs", "x, dx, g, pp, omega, vt", "0.0", where, ind)
            lines += _controller("exc", "vf", "x, dx, g, ep, mp, vt, vs, id_", f"ep[g, {L.E_VF0}]", where, ind)
            lines += _controller("gov", "tm", "x, dx, g, gp, omega, pe, online", f"gp[g, {L.G_TM0}]", where, ind)
            lines.append(f"{ind}{_alias(mod)}.derivatives({_MACHINE_ARGS})")
            lines += _zero_tail(ind, "0", max(state_count(n) for n in names), lay["BLOCK_LENGTH"]["mach"])
        elif not any(n in ctrl for n in names):
            lines += [f"{ind}vf = 0.0", f"{ind}tm = 0.0", f"{ind}{_alias(mod)}.derivatives({_MACHINE_ARGS})"]
            lines += _zero_tail(ind, "0", max(state_count(n) for n in names), lay["NSTATE"])
        else:
            raise ValueError(f"models {names} share compiled functions but not their controllers")
    lines += ["", ""]
    guarded = [n for n in by_family("mach") if n in models and REGISTRY[n].group == "synchronous"]
    lines += ["@jit(inline='always')", "def speed_guarded(mp, g):",
              '    """Whether the machine in slot ``g`` is synchronous (its speed is guarded)."""',
              f"    kind = mp[g, {L.M_KIND}]",
              f"    return {_test('kind', guarded) if guarded else 'False'}",
              "", ""]
    return lines


def _controller(family: str, target: str, args: str, none: str, layout_and_models, ind: str) -> list:
    """The lines, at indent ``ind``, that compute ``target`` (the family's output) and write its
    state derivatives for slot ``g``: an ``if``/``elif`` chain over the type codes of the
    family's models in the set (written out, not a function call: a chain in place compiles to
    faster code than a call to an inlined function with several returns), ``none`` where the
    row has no model."""
    lay, models = layout_and_models
    start = {"exc": "L.X_EXC", "pss": "L.X_PSS", "gov": "L.X_GOV"}[family]
    length = lay["BLOCK_LENGTH"][family]
    names = _dynamic(family, models)
    if names and not any(REGISTRY[n].typed for n in names):
        if len(names) > 1:
            raise ValueError(f"{family} models {names} need type codes (typed=True) to be told apart")
        lines = [f"{ind}{target} = {_alias(kernel_module(names[0]))}.derivatives({args})"]
        return lines + _zero_tail(ind, start, state_count(names[0]), length)
    groups = _codes_by_kernel(family, models)
    if not groups:
        return [f"{ind}{target} = {none}"] + _zero_tail(ind, start, 0, length)
    row = args.split(", ")[3]
    lines = [f"{ind}code = {row}[g, {L.TYPE_COLUMN[family]}]"]
    for i, (mod, group) in enumerate(groups):
        lines += [f"{ind}{'if' if i == 0 else 'elif'} {_test('code', group)}:",
                  f"{ind}    {target} = {_alias(mod)}.derivatives({args})"]
        lines += _zero_tail(ind + "    ", start, max(state_count(n) for n in group), length)
    lines += [f"{ind}else:", f"{ind}    {target} = {none}"]
    return lines + _zero_tail(ind + "    ", start, 0, length)


def _clamp_and_rates(models) -> list:
    lines = ["@jit(inline='always')", "def clamp(x, g, ep, gp):",
             '    """Hold the anti-windup states of slot ``g`` inside their limits (after a step)."""']
    body = []
    for family, row in (("exc", "ep"), ("gov", "gp")):
        clamped = [(mod, names) for mod, names in _codes_by_kernel(family, models) if hasattr(mod, "clamp")]
        if clamped:
            body.append(f"    code = {row}[g, {L.TYPE_COLUMN[family]}]")
        for mod, names in clamped:
            body += [f"    if {_test('code', names)}:", f"        {_alias(mod)}.clamp(x, g, {row})"]
    lines += body or ["    return"]
    lines += ["", ""]
    rated = [(mod, names) for mod, names in _codes_by_kernel("gov", models) if hasattr(mod, "exponential_rate")]
    index = {mod.EXPONENTIAL_STATE for mod, _ in rated}
    if len(index) > 1:
        raise ValueError(f"governor models declare different exponential states: {sorted(index)}")
    lines += [f"EXPONENTIAL_STATE = L.X_GOV + {index.pop() if index else 0}", "", "",
              "@jit(inline='always')", "def exponential_rate(gp, g):",
              '    """1/s: the linear decay rate of slot ``g``\'s exponentially integrated state '
              '(negative: none)."""']
    if rated:
        lines.append(f"    code = gp[g, {L.G_TYPE}]")
    for mod, names in rated:
        lines += [f"    if {_test('code', names)}:", f"        return {_alias(mod)}.exponential_rate(gp, g)"]
    return lines + ["    return -1.0", ""]


def source(models=None) -> str:
    """The text of the generated dispatch module for ``models`` (model names; None: every
    registered model). A row whose type code belongs to a model outside ``models`` would be read
    as "no model": :func:`models_of` gives the set a system needs."""
    models = frozenset(REGISTRY) if models is None else checked_models(models)
    lay = slot_layout()
    mods = []
    for family in ("mach", "exc", "pss", "gov"):
        for name in _dynamic(family, models):
            mod = kernel_module(name)
            if mod not in mods:
                mods.append(mod)
    head = ['"""Device dispatch of the simulator\'s kernel, generated by ``dgenv.sim.dispatch`` from the',
            'model registry; it is rewritten from the declarations, not edited.', "",
            f"Models: {', '.join(sorted(n for n in models if REGISTRY[n].family in BLOCKS))}.", '"""', "",
            "from dgenv.sim import layout as L",
            "from dgenv.sim.jit import jit"]
    head += [f"from {m.__package__} import {m.__name__.rsplit('.', 1)[-1]} as {_alias(m)}" for m in mods]
    body = _machines(lay, models)
    body += _clamp_and_rates(models)
    return "\n".join(head + ["", ""] + body)


def checked_models(models) -> frozenset:
    """``models`` (model names) as a set; ``ValueError`` naming any that is not registered."""
    models = frozenset(models)
    unknown = sorted(models - set(REGISTRY))
    if unknown:
        raise ValueError(f"models: {unknown} are not registered models (known: {sorted(REGISTRY)})")
    return models


def models_of(rows: dict) -> frozenset:
    """The model set a system with these parameter rows needs: the typed models whose type code
    appears in its rows (``rows[family]``: an array whose last axis is the family's row, e.g.
    ``{"mach": system.mach, "exc": ..., "gov": ...}``) and every model that carries no type
    code (it cannot be told from its rows)."""
    names = {n for n, s in REGISTRY.items() if not s.typed}
    for family, col in L.TYPE_COLUMN.items():
        for code in {int(c) for c in rows[family][..., col].ravel()}:
            if code:
                names.add(of_code(family, code))
    return frozenset(names)


def _write(folder: str, path: str, text: str) -> None:
    """Write ``text`` to ``path`` atomically (two processes may write the same file at once)."""
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def load_generated(stem: str, text: str, setup=None):
    """Import ``text`` as module ``dgenv.sim._<stem>_<hash of text>`` from a file of that name
    in numba's cache directory (written once per content; numba caches what it compiles from a
    module by its file). ``setup(module)``, if given, runs before the module's code. A loaded
    module is reused. When the cache directory cannot be written (numba cannot cache there
    either), the file goes to a private temporary directory and is compiled afresh by each
    process."""
    key = f"{stem}_{hashlib.sha256(text.encode()).hexdigest()[:16]}"
    modname = f"dgenv.sim._{key}"
    if modname in sys.modules:
        return sys.modules[modname]
    path = os.path.join(nb.config.CACHE_DIR, key + ".py")
    if not os.path.isfile(path):
        try:
            _write(nb.config.CACHE_DIR, path, text)
        except OSError:
            path = os.path.join(tempfile.mkdtemp(prefix="dgenv-generated-"), key + ".py")
            _write(os.path.dirname(path), path, text)
    spec = importlib.util.spec_from_file_location(modname, path)
    mod = importlib.util.module_from_spec(spec)
    if setup is not None:
        setup(mod)
    sys.modules[modname] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules[modname]
        raise
    return mod


def for_models(models=None):
    """The generated dispatch module for ``models`` (None: every registered model):
    ``machine_emf``, ``derivatives`` (every slot's machine and controllers, the family chains
    written out in one loop), ``speed_guarded``, ``clamp``, ``exponential_rate`` and
    ``EXPONENTIAL_STATE``."""
    return load_generated("device_dispatch", source(models))


def generated_key(module) -> str:
    """``<stem>_<hash>``: the name :func:`load_generated` gave ``module`` (and its file)."""
    return module.__name__.rsplit("._", 1)[1]


compiled = for_models()
"""The dispatch for every registered model (:func:`for_models`)."""
