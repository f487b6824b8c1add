"""Parameter specifications shared by every device model.

A model module declares ``SPEC = ModelSpec(...)``: the model's name (the ANDES / PSS/E name),
its group, its parameters with defaults and units, the links it holds to other devices and,
for a dynamic model, what the simulator's generic code reads: the parameter array its row
lives in (``family``), the columns of its settable fields, the labels of its states, and the
time constants that bound the integration step, and how its records are written to an ANDES
case (``andes``). The case loader validates records against these specifications, and the
engine, the small-signal analysis, the step-limit check and the ANDES export read them, so a
model's parameters are written down once, next to its equations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Optional

REQUIRED = None


@dataclass(frozen=True)
class Param:
    """One numeric parameter of a model.

    ``default=None`` marks a required parameter. ``low``/``high`` are inclusive bounds
    checked by the loader; ``positive`` requires a value strictly greater than zero.
    """

    name: str
    default: Optional[float]
    unit: str
    doc: str
    positive: bool = False
    low: Optional[float] = None
    high: Optional[float] = None

    def check(self, value: float) -> Optional[str]:
        """Return an error message for ``value``, or None when it is acceptable."""
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return f"must be a number, got {value!r}"
        if not math.isfinite(value):
            return f"must be finite, got {value!r}"
        if self.positive and value <= 0:
            return f"must be > 0, got {value!r}"
        if self.low is not None and value < self.low:
            return f"must be >= {self.low}, got {value!r}"
        if self.high is not None and value > self.high:
            return f"must be <= {self.high}, got {value!r}"
        return None


@dataclass(frozen=True)
class Link:
    """A field that names another device: ``target`` is a tuple of model names it may name."""

    name: str
    target: tuple
    doc: str
    required: bool = True


@dataclass(frozen=True)
class Andes:
    """How the records of a model are written to an ANDES 2.0.0 case
    (``dgenv.cases.andes_export``; names as in the ANDES 2.0.0 sources, ``andes/models/``).

    ``model``: the ANDES model name; None where ANDES 2.0.0 has no such model (the records are
    dropped with a warning, and the machines they drive run at constant mechanical torque in
    ANDES). ``fields``: the parameters (not ExtParams) of the ANDES model, in ANDES order; a
    record's other fields are dropped with a warning. ``group``: the ANDES group of the model
    (ANDES requires an ``idx`` to be unique within its group). ``refs``: field -> the ANDES
    group (or model) whose device the field names; the references follow a renaming of that
    group's ``idx``. ``adjust``: ``(rec, out, ctx) -> None``, changes ``out`` (the exported copy
    of record ``rec``) in place where ANDES needs other values than ours; ``ctx`` gives the
    system base ``mva`` (MVA) and ``freq`` (Hz), ``bus_vn`` (bus idx -> ``Vn``, kV),
    ``machine_sn`` (static-generator idx -> ``Sn`` of its machine, MVA), ``where`` (the record's
    name in messages), ``warnings`` (the export's list, appended to), ``add(model, record)``
    (adds a further ANDES record) and ``maps`` (the names ``export_maps`` reports).
    """

    model: Optional[str]
    fields: tuple = ()
    group: Optional[str] = None
    refs: dict = field(default_factory=dict)
    adjust: Optional[Callable] = field(default=None, compare=False)


@dataclass(frozen=True)
class PowerReference:
    """The power reference a model holds in its family row (what the v1 environments' fuel lever
    moves, ``dgenv.envs.levers``).

    ``column``: its column in the row; ``lags``: ``row -> s``, the sum of the time constants of
    the path from the reference to the electrical power; ``floor``: ``row -> value``, the lowest
    reference the model can hold (the reference's unit), or None where the model has no limit of
    its own; ``active``: ``row -> bool``, whether the row uses the reference (None: always);
    ``ceiling``: ``row -> (slope, intercept, umin, umax)`` where a runback also lowers the model's
    fuel-demand ceiling: the steady fuel demand for a reference ``p`` is ``slope * p +
    intercept``, within ``[umin, umax]`` (None: no ceiling).
    """

    column: int
    lags: Callable
    floor: Optional[Callable] = None
    active: Optional[Callable] = None
    ceiling: Optional[Callable] = None


@dataclass(frozen=True)
class MachineInit:
    """What a machine model's ``init_slot(rec, system)`` returns for its slot (system base).

    ``row``: its ``mach`` row; ``states``: the slot's first ``len(states)`` initial states;
    ``pe0``: the electrical power it injects (pu, negative for a motor); ``seq``: ``(x2, x0,
    grounded)``, its negative- and zero-sequence reactances and whether its neutral is grounded
    (``dgenv.sim.sequence``); ``vf0``, ``tm0``: the field voltage and mechanical torque that hold
    it at rest, for a machine that exciters and governors drive (None otherwise); ``sn``: its
    rating (MVA), a governor's default turbine rating; ``shunt``: an admittance (pu) it leaves at
    its bus; ``replaces``: the idx of the PQ load it takes over, if any.
    """

    row: object
    states: object
    pe0: float
    seq: tuple
    vf0: Optional[float] = None
    tm0: Optional[float] = None
    sn: Optional[float] = None
    shunt: complex = 0j
    replaces: Optional[str] = None


@dataclass(frozen=True)
class ModelSpec:
    """Name, group, parameters and links of one device model, and its declarations for the
    simulator.

    ``family``: the batched parameter array holding the model's row (``"mach"``, ``"exc"``,
    ``"pss"`` or ``"gov"``; None for network and static devices). ``columns``: settable field
    name -> column of that row (what ``Simulator.set_param`` and ``get_param`` address).
    ``states``: state index within the family's block of the machine slot -> label (the names
    of the small-signal analysis; the highest index sizes the block, ``models.slot_layout``).
    ``lags``: the settable lag time constants (names in ``columns``, s) whose decoupled mode
    ``-1/T`` bounds the step. ``time_constants``: ``row -> [(label, T), ...]``,
    further constants (s) derived from the row that bound the step (e.g. short-circuit
    constants). ``check_rows``: ``rows -> message or None``, what is wrong with rows (n, k) of
    the family array after ``set_param`` (None: nothing beyond finiteness). ``typed``: the model
    is told apart from the others of its family by a type code in the row's type column
    (``layout.TYPE_COLUMN``); the
    registry assigns ``code`` (1, 2, ... in registration order within the family, 0 meaning none)
    when it registers the model. ``andes``: the model's :class:`Andes` export (None: the ANDES
    export does not know the model and drops its records with a warning). ``power_reference``:
    the :class:`PowerReference` the model holds, if any.
    """

    name: str
    group: str
    doc: str
    params: tuple = ()
    links: tuple = ()
    extra_check: Optional[Callable[[dict], Optional[str]]] = field(default=None, compare=False)
    family: Optional[str] = None
    columns: dict = field(default_factory=dict, compare=False)
    states: dict = field(default_factory=dict, compare=False)
    lags: tuple = ()
    time_constants: Optional[Callable] = field(default=None, compare=False)
    check_rows: Optional[Callable] = field(default=None, compare=False)
    typed: bool = False
    code: int = field(default=0, compare=False)
    andes: Optional[Andes] = field(default=None, compare=False)
    power_reference: Optional[PowerReference] = field(default=None, compare=False)

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(name)

    @property
    def field_names(self) -> set:
        return {"idx", "name", "u"} | {p.name for p in self.params} | {lk.name for lk in self.links}
