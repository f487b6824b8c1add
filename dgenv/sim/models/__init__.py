"""Device models, one module each: parameters, equations and units together.

``REGISTRY`` maps a model name (the ANDES / PSS/E name used in case files) to its
:class:`~dgenv.sim.models.base.ModelSpec`, in registration order. Code outside the model
files addresses models through it: :func:`by_group` (e.g. every ``"exciter"``),
:func:`by_family` (every model with a row in one parameter array) and :func:`spec`. Type codes
of the models told apart by one (``ModelSpec.typed``) are assigned here at registration: 1, 2,
... in registration order within the family.

The machine slot's state layout is sized here from the declarations (:func:`slot_layout`):
a block of states per family (the machine, then its exciter, stabiliser and governor), each as
long as the longest model of that family needs (``ModelSpec.states``, indices relative to the
block), and the whole slot as long as its longest machine without controllers (a fuel cell
uses every state of its slot).
"""

import functools

from .. import layout as L
from . import (
    exst1,
    gast,
    gencls,
    genrou,
    ieeest,
    lfpi,
    loads,
    motor3,
    network_devices,
    rgov,
    rowen,
    sexs,
    sofc,
    static_gen,
    tgov1,
)


def _register(*entries) -> dict:
    """Registry of ``entries`` (a spec, or a model module holding ``SPEC``); assigns type codes."""
    registry = {}
    count = {}
    for entry in entries:
        s = getattr(entry, "SPEC", entry)
        if s is not entry:
            _MODULES[s.name] = entry
        if s.name in registry:
            raise ValueError(f"model {s.name!r} registered twice")
        width = _WIDTH.get(s.family)
        wide = [f for f, c in s.columns.items() if not 0 <= c < (width or 0)]
        if wide:
            raise ValueError(f"model {s.name!r}: columns of {wide} outside its {s.family} row (width {width})")
        if s.typed:
            count[s.family] = count.get(s.family, 0) + 1
            object.__setattr__(s, "code", count[s.family])     # the frozen spec's one assigned field
        registry[s.name] = s
    return registry


_MODULES = {}
_WIDTH = {"mach": L.N_MACH, "exc": L.N_EXC, "pss": L.N_PSS, "gov": L.N_GOV}
REGISTRY = _register(
    network_devices.BUS, network_devices.LINE, network_devices.SHUNT,
    loads.PQ, static_gen.PV, static_gen.SLACK,
    genrou, gencls, sexs, exst1, ieeest, gast, rowen, rgov, lfpi, tgov1, sofc, motor3,
)


def module(name: str):
    """The module of dynamic model ``name`` (its row builder, initialisation and equations)."""
    return _MODULES[name]


def kernel_module(name: str):
    """The module whose compiled functions model ``name`` runs on: its own, or the one it names
    in ``KERNEL`` (GENCLS runs on GENROU's)."""
    mod = _MODULES[name]
    return getattr(mod, "KERNEL", mod)


def spec(name: str):
    """The :class:`~dgenv.sim.models.base.ModelSpec` of model ``name``."""
    return REGISTRY[name]


def by_group(group: str) -> tuple:
    """Names of the models of ``group`` (``"exciter"``, ``"governor"``, ...), in registration order."""
    return tuple(s.name for s in REGISTRY.values() if s.group == group)


def by_family(family: str) -> tuple:
    """Names of the models with a row in parameter array ``family`` (``"exc"``, ``"gov"`` ...)."""
    return tuple(s.name for s in REGISTRY.values() if s.family == family)


def of_code(family: str, code: int) -> str:
    """Name of the typed model of ``family`` with type code ``code``."""
    for s in REGISTRY.values():
        if s.family == family and s.typed and s.code == code:
            return s.name
    raise KeyError(f"no {family} model with type code {code}")


BLOCKS = ("mach", "exc", "pss", "gov")
"""The families whose states a machine slot holds, in the order of their blocks."""


def controlled_machines() -> tuple:
    """Names of the machine models that exciters and governors drive: the targets of the
    ``syn`` links of the exciter and governor models, in registration order."""
    targets = set()
    for s in REGISTRY.values():
        if s.family in ("exc", "gov"):
            targets.update(t for lk in s.links if lk.name == "syn" for t in lk.target)
    return tuple(name for name, s in REGISTRY.items() if s.family == "mach" and name in targets)


def state_count(name: str) -> int:
    """States model ``name`` uses in its block: one past the highest state index it declares or
    a model of its family attached to it declares (a controller in a governor's row)."""
    s = REGISTRY[name]
    attached = [a for a in REGISTRY.values() if a.family == s.family and a is not s
                and any(name in lk.target for lk in a.links)]
    return max((max(a.states) + 1 for a in (s, *attached) if a.states), default=0)


def _block_length(family: str) -> int:
    names = controlled_machines() if family == "mach" else by_family(family)
    return max((state_count(n) for n in names), default=0)


@functools.cache
def slot_layout() -> dict:
    """The state layout of a machine slot from the declarations: ``X_EXC``, ``X_PSS``, ``X_GOV``
    (first state of each controller block), ``NSTATE`` (states per slot), ``BLOCK_LENGTH``
    (family -> states in its block) and ``STATE_NAMES`` (a generic label per state index)."""
    length = {f: _block_length(f) for f in BLOCKS}
    start, k = {}, 0
    for f in BLOCKS:
        start[f] = k
        k += length[f]
    free = [n for n in by_family("mach") if n not in controlled_machines()]
    nstate = max([k] + [state_count(n) for n in free])
    names = [f"x{i}" for i in range(nstate)]
    for n in reversed(controlled_machines()):
        for i, label in REGISTRY[n].states.items():
            names[i] = label
    for f in BLOCKS[1:]:
        for i in range(length[f]):
            names[start[f] + i] = f"{f}{i}"
    return {"X_EXC": start["exc"], "X_PSS": start["pss"], "X_GOV": start["gov"], "NSTATE": nstate,
            "BLOCK_LENGTH": length, "STATE_NAMES": tuple(names)}


def block_start(family: str) -> int:
    """Index of the first state of ``family``'s block in a machine slot (0 for machines)."""
    return 0 if family == "mach" else slot_layout()[f"X_{family.upper()}"]


def slot_states(name: str) -> dict:
    """State index in the machine slot -> label, for model ``name`` (its declared states moved
    to its family's block)."""
    s = REGISTRY[name]
    k0 = block_start(s.family)
    return {k0 + i: label for i, label in s.states.items()}
