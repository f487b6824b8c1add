"""Export a dgenv case (``docs/case_format.md``) to an ANDES 2.0 JSON case.

``to_andes(case)`` returns ``(andes_dict, warnings)``; ``json.dump`` the dict to a ``.json`` file
and ``andes.load(path)`` reads it as it is (``write_andes(case, path)`` does the writing,
atomically). This module does not import ANDES.

What the export does (checked against the ANDES 2.0.0 sources):

* **System base: no conversion.** ANDES 2.0 takes the system base from its configuration
  (``System.mva``, default 100), and a JSON case may embed configuration rows under the key
  ``_config`` (``[{"section": "System", "key": "mva", "value": "1.0"}, ...]``; file rows
  override ``~/.andes/andes.rc``; ``andes.load(..., config_option=[...])`` overrides both). The
  export writes ``System.mva`` and ``System.freq`` from the case's ``system`` there, so every
  network quantity keeps the value it has in our case (per unit on ``system.mva``) and every
  result ANDES gives (``Pe``, ``Qe``, line flows) is on our system base. ANDES converts a
  device's parameters from the device base (``Sn``, ``Vn``) to ``System.mva`` with
  ``Zn/Zb = (Vn^2/Sn)/(Vb^2/Sb)``; ``Line`` and ``Shunt`` carry such a base (ANDES default
  ``Sn = 100``), so the export sets ``Line.Sn = Shunt.Sn = system.mva``, ``Line.Vn1/Vn2`` and
  ``Shunt.Vn`` to the bus ``Vn``, which makes that conversion the identity. PQ/PV/Slack powers
  are on the system base in ANDES already. Machine quantities (GENROU/GENCLS on ``Sn``, ``Vn``;
  GAST on ``Tn``) are copied untouched: ANDES converts them exactly as our simulator does.
* ``PQ.pq2z = 0`` is written too, so that the ANDES power flow keeps loads at constant power
  at every voltage, like ours (ANDES's default turns a load into an impedance below
  ``vmin = 0.8``); the time-domain load model (``p2p ... q2z``) comes from ``load_model``, or the
  case's ``dynamics.load``, or constant impedance.
* What each model becomes is declared by the model (``ModelSpec.andes``, a
  :class:`~dgenv.sim.models.base.Andes`: the ANDES model, its fields, its ANDES group, the
  reference fields and the record adjustments); this module reads the declarations.
* Copied with the same field names: Bus, Line, Shunt, PQ, PV, Slack, GENROU, GENCLS, SEXS,
  EXST1, IEEEST, GAST. Fields ANDES does not know are dropped with a warning. ANDES requires the
  ``idx`` of a device to be unique in its *group* (PV and Slack in StaticGen; GENROU and GENCLS in
  SynGen; SEXS and EXST1 in Exciter); where two models of a group share an idx the records of
  that group are renamed ``"<Model>_<idx>"`` and the references follow
  (``export_maps(case)`` gives the renaming); a reference to such a shared idx is ambiguous
  and raises ``ValueError``.
* ``ROWEN`` and ``LFPI`` (not in ANDES) and any other unknown section are dropped with a
  warning: the machine then runs at constant mechanical torque in ANDES (``tm = tm0``).
* Line end shunts: ANDES 2.0.0's ``Line`` equations use the bus1-side shunt
  ``(g1 + g/2, b1 + b/2)`` at *both* ends (see ``andes/models/line/line.py``). A line whose ends
  differ gets ``g1 = g2 = b1 = b2 = 0`` and the two end shunts as ``Shunt`` devices named
  ``"<line idx>:end1"/":end2"`` (``export_maps(case)["line_end_shunts"]``;
  ``dgenv.validation.andes_run`` toggles them with the line), with a warning.
* IEEEST with ``A1 = ... = A6 = 0`` (no filter) is exported as it is: ANDES accepts zero filter
  constants. ``F1 = Lag2ndOrd(T1=A1, T2=A2)`` with ``A1 = A2 = 0`` has the state equations
  ``0 = u - y`` (a zero time constant makes a state equation algebraic) and ``y' = x``, so
  ``y = u`` exactly; ``F2 = LeadLag2ndOrd(T1=A3, T2=A4, T3=A5, T4=A6, zero_out=True)`` with
  ``A4 = 0`` is bypassed (``y = u``) by its ``zero_out``. ``tests/test_andes_bridge.py`` checks
  in a disturbed ANDES run that both outputs equal the PSS input to 1e-10; no substitute
  constants are needed (and none could make ``F1`` unity: it has no zeros).
* EXST1 with ``KF = TF = 0``: ANDES requires ``TF != 0``; with ``KF = 0`` the rate feedback is
  zero whatever ``TF`` is, so ``TF = 1`` is written (exact). ANDES 2.0.0's EXST1 applies its
  output limit to the rate-feedback signal, so with ``KF = 0`` ``VRMAX/VRMIN`` are never
  enforced there: a warning says so.
* Machines: ``S10 = 0`` (no saturation, our v1) is written ``S10 = 0, S12 = 1``, ANDES's
  no-saturation form (ANDES also turns ``S12 = 0`` into 1). Machines get ``Vn`` = bus ``Vn``
  if absent; PV/Slack get ``Vn`` (bus) and ``Sn`` (that of the
  machine on it, else ``system.mva``; not used by ANDES's equations).
* Fault impedances of ``dgenv.validation.andes_run`` events are per unit on the system base, as
  ANDES's ``Fault.rf/xf``: no conversion either.
* ``Motor3`` (``dgenv/sim/models/motor3.py``; ``docs/validation_motor.md``): ANDES 2.0.0's
  ``Motor3`` has the same electrical and rotor equations but takes its load-torque coefficients
  as they are, while ours replaces the PQ load named in ``pq`` and scales its torque at the
  initial point. The export therefore computes the motor's operating point (dgenv's power flow
  and ``motor3.init_states``) and writes: the Motor3 with ``Vn`` = bus ``Vn`` (ANDES converts
  ``rs ... xm`` with ``(Vn^2/Sn)/(Vb^2/Sb)``, ours with ``Sb/Sn``: equal when the voltages are;
  ``Hm`` is converted by ``Sn/Sb`` in both), and ``c1, c2, c3`` chosen so that ANDES's
  ``tm = (c1 + c2 + c3) - (c2 + 2 c3) slip + c2 slip^2`` (on the *system* base: ANDES does not
  convert the ``c``'s, and writes ``c2`` where the expansion has ``c3``) equals our scaled load
  torque exactly; the PQ it replaces is not exported; the part of that load's reactive power
  the motor does not draw becomes a ``Shunt`` ``"<motor idx>:q"`` (our constant-impedance
  remainder). ``export_maps(case)["motors"]`` gives, per motor, these names and the motor's
  steady state (``dgenv.validation.andes_run`` starts ANDES's power flow from it: from ANDES's
  own guess, slip = 1 and zero currents, the Jacobian's sparsity changes after the first
  iteration and KLU crashes or returns a wrong solution). A motor out of service is not
  exported (warning).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..atomic import write_text_atomic
from ..sim import layout as L, models as _models

__all__ = ["to_andes", "write_andes", "export_maps", "as_dict", "ANDES_FIELDS",
           "DROPPED_MODELS", "load_weights"]

# The ANDES declarations of the registered models, in registration order.
_DECLARED = {name: spec.andes for name, spec in _models.REGISTRY.items() if spec.andes is not None}
_EXPORTED = {name: a for name, a in _DECLARED.items() if a.model is not None}

# Parameters (not ExtParams) of the ANDES 2.0.0 models, in ANDES order.
ANDES_FIELDS: dict[str, tuple[str, ...]] = {a.model: a.fields for a in _EXPORTED.values()}


def _groups() -> dict[str, tuple[str, ...]]:
    """ANDES groups of several exported models (where an idx can clash between models)."""
    out: dict[str, list] = {}
    for name, a in _EXPORTED.items():
        if a.group is not None:
            out.setdefault(a.group, []).append(name)
    return {g: tuple(ms) for g, ms in out.items() if len(ms) > 1}


# ANDES groups (idx must be unique within a group) and the reference fields into them.
_GROUPS = _groups()
_REFS = {(name, f): target for name, a in _EXPORTED.items() for f, target in a.refs.items()}

DROPPED_MODELS = tuple(name for name, a in _DECLARED.items() if a.model is None)
# dgenv-only fields: sequence data for unbalanced faults (ANDES's positive-sequence models have
# none) and per-load ZIP shares (ANDES's PQ shares are one setting for all loads)
SEQUENCE_FIELDS = {"r0", "x0", "b0", "CC", "x2", "grounded"}
OWN_SHARE_FIELDS = {"p2p", "p2i", "p2z", "q2q", "q2i", "q2z"}
_META_KEYS = {"format", "schema_version", "name", "title", "source", "notes", "system",
              "dynamics", "_config"}
_MACHINES = tuple(m for m in _models.by_group("synchronous") if m in _EXPORTED)
_MOTORS = tuple(m for m in _models.by_group("motor") if m in _EXPORTED)
_BUSES = tuple(m for m, a in _EXPORTED.items() if a.group == "ACNode")

_LOAD_PRESETS = {
    "z": dict(p2p=0.0, p2i=0.0, p2z=1.0, q2q=0.0, q2i=0.0, q2z=1.0),
    "i": dict(p2p=0.0, p2i=1.0, p2z=0.0, q2q=0.0, q2i=1.0, q2z=0.0),
    "p": dict(p2p=1.0, p2i=0.0, p2z=0.0, q2q=1.0, q2i=0.0, q2z=0.0),
}


def load_weights(case, load_model=None) -> dict[str, float]:
    """ANDES PQ time-domain weights ``p2p ... q2z``.

    ``load_model``: ``None`` (the case's ``dynamics.load``, default constant impedance), one of
    ``"z"``, ``"i"``, ``"p"``, or a dict of weights (missing ones 0; each pair must sum to 1;
    a ``vmin`` key, dgenv's low-voltage threshold, is ignored: ANDES has none).
    """
    if load_model is None:
        load_model = (as_dict(case).get("dynamics") or {}).get("load") or "z"
    if isinstance(load_model, str):
        try:
            return dict(_LOAD_PRESETS[load_model.lower()])
        except KeyError:
            raise ValueError(f"load_model {load_model!r}: expected 'z', 'i', 'p' or a dict") from None
    w = {k: float(load_model.get(k, 0.0)) for k in _LOAD_PRESETS["z"]}
    unknown = set(load_model) - set(w) - {"vmin"}       # vmin: dgenv only (see _export)
    if unknown:
        raise ValueError(f"load_model: unknown keys {sorted(unknown)}")
    for a in ("p", "q"):
        s = w[f"{a}2{a}"] + w[f"{a}2i"] + w[f"{a}2z"]
        if abs(s - 1.0) > 1e-9:
            raise ValueError(f"load_model: {a}2{a} + {a}2i + {a}2z = {s}, must be 1")
    return w


def _sections(case: dict):
    for key, val in case.items():
        if key in _META_KEYS:
            continue
        yield key, val


def _idx_maps(case: dict) -> dict[str, dict]:
    """{model: {our idx: ANDES idx}} for every model whose idx had to change."""
    maps: dict[str, dict] = {}
    for group, models in _GROUPS.items():
        seen: dict[Any, str] = {}
        clash = False
        for m in models:
            for rec in case.get(m) or []:
                key = str(rec["idx"])
                if key in seen:
                    clash = True
                seen[key] = m
        if clash:
            for m in models:
                maps[m] = {rec["idx"]: f"{m}_{rec['idx']}" for rec in case.get(m) or []}
    return maps


def export_maps(case: dict) -> dict:
    """How ``to_andes`` names things: ``{"idx": {model: {our idx: ANDES idx}},
    "line_end_shunts": {line idx: [Shunt idx, ...]}, "motors": {motor idx: {"pq": replaced PQ,
    "shunt": Shunt idx or None, "bus": bus, "init": {ANDES Motor3 variable: steady value}}}}``
    (absent entries: unchanged / none)."""
    _, _, maps = _export(case, None)
    return maps


def as_dict(case) -> dict:
    """The raw format-v1 dict of ``case`` (a dict, or a ``dgenv.cases.Case``)."""
    return case.to_dict() if hasattr(case, "to_dict") else case


def _motor_points(case) -> dict:
    """Steady state of every in-service motor (``by_group("motor")``) as dgenv initialises it:
    ``{idx: {...}}`` with the record (defaults filled), the replaced load, the bus voltage, the
    states and the algebraic values ANDES's Motor3 has there, all on the system base."""
    from dgenv.cases import load_case
    from dgenv.sim.powerflow import solve_power_flow

    c = case if hasattr(case, "records") else load_case(case)
    pf = solve_power_flow(c)
    out = {}
    for model in _MOTORS:
        for rec in c.records(model):
            out[rec["idx"]] = _motor_point(c, pf, model, rec)
    return out


def _load_link(motor: str):
    """The link of model ``motor`` to the load it replaces (``pq``)."""
    return next(lk for lk in _models.spec(motor).links if lk.name == "pq")


def _motor_point(c, pf, model: str, rec: dict) -> dict:
    """Steady state of the ``model`` record ``rec`` (a motor) on power flow ``pf`` of case ``c``."""
    mod = _models.module(model)
    (load_model,) = _load_link(model).target
    pq = c.find(load_model, rec["pq"])
    v = complex(pf.v[pf.bus_ids.index(rec["bus"])])
    row = mod.machine_row(rec, c.mva)
    x, q = mod.init_states(row, rec, v, pq["p0"], rec["idx"])
    s0, e1q, e1d = 1.0 - x[1], x[2], x[3]
    rs, x1 = row[L.M_RA], row[L.M_XD2]
    vdq = 1j * v
    vd, vq = vdq.real, vdq.imag
    id_, iq = np.linalg.solve([[rs, -x1], [x1, rs]], [vd - e1d, vq - e1q])
    a, b, cc = row[mod.C_TLA], row[mod.C_TLB], row[mod.C_TLC]
    return dict(
        model=model, rec=dict(rec), pq=pq, v=v, q_motor=float(q), q_rest=float(pq["q0"] - q),
        tl=(float(a), float(b), float(cc)), slip=float(s0), e1d=float(e1d), e1q=float(e1q),
        vd=float(vd), vq=float(vq), Id=float(id_), Iq=float(iq), te=float(e1d * id_ + e1q * iq),
        tm=float(a + b * s0 + cc * s0 * s0), p=float(vd * id_ + vq * iq),
        q=float(vq * id_ - vd * iq))


@dataclass
class _Context:
    """What a model's ``Andes.adjust`` reads and adds to (see :class:`~dgenv.sim.models.base.Andes`)."""

    mva: float
    freq: float
    bus_vn: dict
    machine_sn: dict
    warnings: list
    out: dict
    maps: dict
    where: str = ""

    def add(self, model: str, record: dict) -> None:
        """Add ``record`` to the ANDES ``model`` records of the export."""
        self.out.setdefault(model, []).append(record)


def _export(case: dict, load_model):
    motors = _motor_points(case) if any(as_dict(case).get(m) for m in _MOTORS) else {}
    case = as_dict(case)
    warnings: list[str] = []
    system = case.get("system") or {}
    mva = float(system.get("mva", 100.0))
    freq = float(system.get("freq", 60.0))
    weights = load_weights(case, load_model)
    if weights["p2p"] + weights["p2i"] + weights["q2q"] + weights["q2i"] > 0:
        warnings.append("loads: ANDES keeps the constant-current/power shares at every voltage "
                        "(dgenv turns them into impedances below dynamics.load.vmin)")

    idx_maps = _idx_maps(case)
    for m, mp in idx_maps.items():
        warnings.append(f"{m}: idx clashes within its ANDES group; exported as "
                        f"'{m}_<idx>' ({len(mp)} records)")

    def ref_map(target: str, value, where: str):
        """Map a reference into a group (or model)."""
        models = _GROUPS.get(target, (target,))
        hits = [m for m in models if m in idx_maps and value in idx_maps[m]]
        if len(hits) > 1:
            raise ValueError(f"{where}: reference {value!r} is ambiguous, it names a record in "
                             f"each of {hits} (one ANDES group {target})")
        return idx_maps[hits[0]][value] if hits else value

    bus_vn = {rec["idx"]: float(rec["Vn"]) for m in _BUSES for rec in case.get(m) or [] if "Vn" in rec}
    machine_sn = {}
    for m in _MACHINES:
        for rec in case.get(m) or []:
            if rec.get("u", 1) and "Sn" in rec:
                machine_sn[rec["gen"]] = float(rec["Sn"])

    rows: list[dict] = [
        {"section": "System", "key": "mva", "value": repr(mva)},
        {"section": "System", "key": "freq", "value": repr(freq)},
        {"section": "PQ", "key": "pq2z", "value": "0"},
    ]
    rows += [{"section": "PQ", "key": k, "value": repr(v)} for k, v in weights.items()]
    out: dict[str, Any] = {"_config": rows}
    maps = {"idx": idx_maps, "line_end_shunts": {}, "motors": {}}
    ctx = _Context(mva, freq, bus_vn, machine_sn, warnings, out, maps)
    replaced = {(_load_link(m["model"]).target[0], m["pq"]["idx"]): idx for idx, m in motors.items()}

    for model, records in _sections(case):
        declared = _DECLARED.get(model)
        if declared is not None and declared.model is None:
            if records:
                warnings.append(
                    f"{model}: not in ANDES, {len(records)} record(s) dropped "
                    f"({', '.join(str(r.get('idx')) for r in records)}); the machines they drive "
                    "run at constant mechanical torque in ANDES")
            continue
        if declared is None:
            if isinstance(records, list) and records:
                warnings.append(f"{model}: unknown to the ANDES export, {len(records)} record(s) dropped")
            continue
        fields = declared.fields
        out_recs = out.setdefault(declared.model, [])
        if model in _MOTORS:
            for rec in records:
                if rec["idx"] not in motors:
                    warnings.append(f"{model} {rec['idx']!r}: not in service, not exported")
                    continue
                out_recs.append(_motor_record(rec["idx"], motors[rec["idx"]], bus_vn, mva, freq,
                                              out, maps["motors"], warnings))
            continue
        for rec in records:
            where = f"{model} {rec.get('idx')!r}"
            if (model, rec.get("idx")) in replaced:
                motor = replaced[(model, rec["idx"])]
                warnings.append(f"{where}: replaced by {motors[motor]['model']} {motor!r}, not "
                                "exported (the reactive power the motor does not draw: Shunt "
                                f"'{motor}:q')")
                continue
            if any(rec.get(k, -1) >= 0 for k in OWN_SHARE_FIELDS):
                warnings.append(f"{where}: its own ZIP shares are not exported (ANDES applies one PQ "
                                "setting to every load)")
            extra = sorted(set(rec) - set(fields) - SEQUENCE_FIELDS - OWN_SHARE_FIELDS)
            if extra:
                warnings.append(f"{where}: fields {extra} not in ANDES {declared.model}, dropped")
            r = {k: v for k, v in rec.items() if k in fields}
            if model in idx_maps:
                r["idx"] = idx_maps[model][rec["idx"]]
            for f, target in declared.refs.items():
                if f in r:
                    r[f] = ref_map(target, r[f], f"{where}.{f}")
            if declared.adjust is not None:
                ctx.where = where
                declared.adjust(rec, r, ctx)
            out_recs.append(r)
    for m in [m for m, v in out.items() if m != "_config" and not v]:
        del out[m]
    return out, warnings, maps


_MOTOR_INIT = ("slip", "e1d", "e1q", "vd", "vq", "Id", "Iq", "te", "tm", "p", "q")


def _motor_record(idx, m: dict, bus_vn: dict, mva: float, freq: float, out: dict,
                  motor_maps: dict, warnings: list) -> dict:
    """ANDES Motor3 record of our motor ``idx`` (operating point ``m``); adds the Shunt of the
    reactive-power remainder to ``out`` and the motor's entry to ``motor_maps``."""
    rec = m["rec"]
    bus = rec["bus"]
    vn = bus_vn.get(bus, float(rec["Vn"]))
    if float(rec["Vn"]) != vn:
        warnings.append(f"{m['model']} {idx!r}: Vn={rec['Vn']} differs from the bus Vn={vn}; exported "
                        "with the bus Vn (dgenv converts the motor's impedances with Sn alone)")
    a, b, c = m["tl"]
    c2 = c                        # ANDES: tm = (c1 + c2 + c3) - (c2 + 2 c3) s + c2 s^2
    c3 = -(b + c2) / 2.0
    c1 = a - c2 - c3
    r = {"idx": idx, "u": 1, "name": rec.get("name") or str(idx), "bus": bus, "Sn": float(rec["Sn"]),
         "Vn": vn, "fn": float(rec["fn"])}
    for k in ("rs", "xs", "rr1", "xr1", "xm", "Hm"):
        r[k] = float(rec[k])
    r.update(c1=float(c1), c2=float(c2), c3=float(c3))
    shunt = None
    if m["q_rest"] != 0.0:
        shunt = f"{idx}:q"
        out.setdefault("Shunt", []).append(
            {"idx": shunt, "u": 1, "name": shunt, "bus": bus, "Sn": mva, "Vn": vn, "g": 0.0,
             "b": -m["q_rest"] / abs(m["v"]) ** 2, "fn": freq})
    motor_maps[idx] = {"pq": m["pq"]["idx"], "shunt": shunt, "bus": bus,
                       "init": {k: m[k] for k in _MOTOR_INIT}}
    return r


def to_andes(case: dict, *, load_model=None) -> tuple[dict, list[str]]:
    """ANDES JSON dict of ``case`` (the raw format-v1 dict, or a ``dgenv.cases.Case``) and the
    list of export warnings (see the module docstring)."""
    out, warnings, _ = _export(case, load_model)
    return out, warnings


def write_andes(case: dict, path, *, load_model=None) -> list[str]:
    """Write ``to_andes(case)`` to ``path`` (JSON, atomically: a temporary file in the same
    folder, then ``os.replace``). Returns the warnings."""
    out, warnings = to_andes(case, load_model=load_model)
    write_text_atomic(path, json.dumps(out, indent=1) + "\n")
    return warnings
