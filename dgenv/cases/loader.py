"""Read and validate case files (format: ``docs/case_format.md``).

Every problem raises :class:`CaseError` naming the model, the record's ``idx`` and the field,
for example ``GENROU[MT1].xd2: must be > 0, got -0.1``. A validated :class:`Case` holds
every record with its defaults filled in.
"""

from __future__ import annotations

import copy
import json
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Union

from ..sim.models import REGISTRY, by_group
from ..sim.models.loads import check_load_model

SCHEMA_VERSION = 1
DATA_DIR = Path(__file__).with_name("data")
_TOP_KEYS = {"format", "schema_version", "name", "title", "source", "notes", "system", "dynamics"}
# devices that may be attached at most once to the device they name
_UNIQUE_ATTACH = {"synchronous": "gen", "fuel_cell": "gen", "exciter": "syn", "governor": "syn", "pss": "avr",
                  "controller": "gov", "motor": "pq"}
# groups whose devices share one attachment: a static generator has one machine or one fuel cell
_ATTACH_POOL = {"fuel_cell": "synchronous"}


class CaseError(ValueError):
    """A case file or dict that does not follow the case format."""


@dataclass
class Case:
    """A validated case: system data plus device records keyed by model name."""

    name: str
    title: str
    source: str
    notes: list
    mva: float
    freq: float
    load_model: dict
    models: dict = field(default_factory=dict)

    def records(self, model: str, *, in_service: bool = True) -> list:
        """Records of ``model`` (only those with ``u == 1`` unless ``in_service=False``)."""
        recs = self.models.get(model, [])
        return [r for r in recs if r["u"] == 1] if in_service else list(recs)

    def find(self, model: str, idx):
        for r in self.models.get(model, []):
            if r["idx"] == idx:
                return r
        raise KeyError(f"{model}[{idx}] not in case {self.name}")

    def model_of(self, idx, candidates: Iterable[str]):
        """The model among ``candidates`` that holds a record ``idx`` and that record."""
        for m in candidates:
            for r in self.models.get(m, []):
                if r["idx"] == idx:
                    return m, r
        raise KeyError(idx)

    def to_dict(self) -> dict:
        """The case as a format-v1 dict (defaults filled in)."""
        out = {"format": "dgenv-case", "schema_version": SCHEMA_VERSION, "name": self.name,
               "title": self.title, "source": self.source, "notes": list(self.notes),
               "system": {"mva": self.mva, "freq": self.freq}, "dynamics": {"load": dict(self.load_model)}}
        out.update(copy.deepcopy(self.models))
        return out


def list_cases() -> list:
    """Names of the cases shipped in ``dgenv/cases/data``."""
    return sorted(p.stem for p in DATA_DIR.glob("*.json"))


def load_case(case: Union[str, os.PathLike, dict], *, without: Iterable[str] = ()) -> Case:
    """Load and validate a case by shipped name, file path or dict.

    ``without`` drops whole model sections (e.g. the LFPI and ROWEN sections, for a
    constant-torque variant that ANDES can reproduce); a remaining record that names a dropped device is an error.
    """
    if isinstance(case, dict):
        data = copy.deepcopy(case)
        origin = "<dict>"
    else:
        path = Path(case)
        if not path.suffix and not path.exists():
            path = DATA_DIR / f"{case}.json"
            if not path.exists():
                raise CaseError(f"unknown case {case!r}; shipped cases: {', '.join(list_cases())}")
        origin = str(path)
        if path.is_dir():
            raise CaseError(f"case {str(case)!r}: {path} is a directory, not a case file")
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise CaseError(f"case file not found: {path}") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise CaseError(f"case file {path}: cannot be read ({exc})") from None
        except json.JSONDecodeError as exc:
            raise CaseError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise CaseError(f"{origin}: a case must be a JSON object")
    for name in without:
        if name not in REGISTRY:
            raise CaseError(f"without: unknown model {name!r}")
        data.pop(name, None)
    return _validate(data, origin)


def _validate(data: dict, origin: str) -> Case:
    if data.get("format") != "dgenv-case":
        raise CaseError(f"{origin}: format: expected 'dgenv-case', got {data.get('format')!r}")
    if data.get("schema_version") != SCHEMA_VERSION:
        raise CaseError(f"{origin}: schema_version: expected {SCHEMA_VERSION}, got {data.get('schema_version')!r}")
    for key in data:
        if key not in _TOP_KEYS and key not in REGISTRY:
            raise CaseError(f"{origin}: unknown section {key!r} (models: {', '.join(sorted(REGISTRY))})")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise CaseError(f"{origin}: name: a non-empty string is required")
    system = data.get("system")
    if not isinstance(system, dict):
        raise CaseError(f"{origin}: system: an object with mva and freq is required")
    for key in system:
        if key not in ("mva", "freq"):
            raise CaseError(f"{origin}: system.{key}: unknown field")
    mva, freq = system.get("mva"), system.get("freq", 60.0)
    for key, value in (("mva", mva), ("freq", freq)):
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0:
            raise CaseError(f"{origin}: system.{key}: must be a positive number, got {value!r}")
    dynamics = data.get("dynamics", {})
    if not isinstance(dynamics, dict) or set(dynamics) - {"load"}:
        raise CaseError(f"{origin}: dynamics: only the key 'load' is allowed")
    try:
        load_model = check_load_model(dynamics.get("load", {}))
    except ValueError as exc:
        raise CaseError(f"{origin}: {exc}") from None
    notes = data.get("notes", [])
    if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
        raise CaseError(f"{origin}: notes: must be a list of strings")

    models = {}
    for mname, spec in REGISTRY.items():
        if mname not in data:
            continue
        recs = data[mname]
        if not isinstance(recs, list):
            raise CaseError(f"{origin}: {mname}: must be a list of records")
        models[mname] = [_check_record(mname, spec, rec, k) for k, rec in enumerate(recs)]
        seen = set()
        for rec in models[mname]:
            if rec["idx"] in seen:
                raise CaseError(f"{mname}[{rec['idx']}].idx: duplicate idx")
            seen.add(rec["idx"])
    case = Case(name=name, title=str(data.get("title", "")), source=str(data.get("source", "")),
                notes=notes, mva=float(mva), freq=float(freq), load_model=load_model, models=models)
    _check_links(case)
    _check_topology(case)
    return case


def _check_record(mname, spec, rec, k) -> dict:
    if not isinstance(rec, dict):
        raise CaseError(f"{mname}[#{k}]: a record must be an object")
    idx = rec.get("idx")
    if idx is None or isinstance(idx, (bool, float)) or not isinstance(idx, (int, str)):
        raise CaseError(f"{mname}[#{k}].idx: an int or string idx is required")
    where = f"{mname}[{idx}]"
    unknown = set(rec) - spec.field_names
    if unknown:
        raise CaseError(f"{where}.{sorted(unknown)[0]}: unknown field for {mname} "
                        f"(fields: {', '.join(sorted(spec.field_names))})")
    out = {"idx": idx, "name": str(rec.get("name", idx)), "u": rec.get("u", 1)}
    if out["u"] not in (0, 1):
        raise CaseError(f"{where}.u: must be 0 or 1, got {out['u']!r}")
    for p in spec.params:
        value = rec.get(p.name, p.default)
        if value is None:
            raise CaseError(f"{where}.{p.name}: required field missing ({p.doc}, {p.unit})")
        msg = p.check(value)
        if msg:
            raise CaseError(f"{where}.{p.name}: {msg}")
        out[p.name] = float(value)
    for lk in spec.links:
        if lk.name not in rec:
            if lk.required:
                raise CaseError(f"{where}.{lk.name}: required link missing ({lk.doc})")
            continue
        out[lk.name] = rec[lk.name]
    if spec.extra_check is not None:
        msg = spec.extra_check(out)
        if msg:
            raise CaseError(f"{where}: {msg}")
    return out


def _check_links(case: Case) -> None:
    for mname, recs in case.models.items():
        spec = REGISTRY[mname]
        for rec in recs:
            for lk in spec.links:
                if lk.name not in rec:
                    continue
                target = rec[lk.name]
                if not any(target == r["idx"] for m in lk.target for r in case.models.get(m, [])):
                    raise CaseError(f"{mname}[{rec['idx']}].{lk.name}: names {target!r}, which is no "
                                    f"{' or '.join(lk.target)} in this case")
    for mname, recs in case.models.items():
        group = REGISTRY[mname].group
        key = _UNIQUE_ATTACH.get(group)
        if key is None:
            continue
        pool = _ATTACH_POOL.get(group, group)
        taken = {}
        for other in case.models:
            if _ATTACH_POOL.get(REGISTRY[other].group, REGISTRY[other].group) != pool:
                continue
            for rec in case.models[other]:
                if rec["u"] != 1:
                    continue
                if rec[key] in taken:
                    raise CaseError(f"{other}[{rec['idx']}].{key}: {rec[key]!r} already has a {group} "
                                    f"device ({taken[rec[key]]})")
                taken[rec[key]] = f"{other}[{rec['idx']}]"


def _check_topology(case: Case) -> None:
    for ln in case.records("Line"):
        if ln["x"] < 0:
            warnings.warn(f"{case.name}: Line[{ln['idx']}].x: negative series reactance {ln['x']:g} pu "
                          f"(a series capacitor?); check the sign", stacklevel=3)
    buses = {b["idx"]: b for b in case.records("Bus", in_service=False)}
    if not buses:
        raise CaseError(f"{case.name}: Bus: at least one bus is required")
    if len(case.records("Slack")) != 1:
        raise CaseError(f"{case.name}: Slack: exactly one in-service Slack is required, "
                        f"found {len(case.records('Slack'))}")
    gen_bus = {}
    for m in ("PV", "Slack"):
        for g in case.records(m):
            if g["bus"] in gen_bus:
                raise CaseError(f"{m}[{g['idx']}].bus: bus {g['bus']} already has a static generator")
            gen_bus[g["bus"]] = g["idx"]
    for m in by_group("synchronous"):
        for rec in case.records(m):
            _, gen = case.model_of(rec["gen"], ("PV", "Slack"))
            if gen["bus"] != rec["bus"]:
                raise CaseError(f"{m}[{rec['idx']}].bus: {rec['bus']} differs from the bus of its gen "
                                f"{rec['gen']!r} ({gen['bus']})")
            vn = buses[rec["bus"]]["Vn"]
            if abs(rec["Vn"] - vn) > 1e-6 * vn:
                raise CaseError(f"{m}[{rec['idx']}].Vn: {rec['Vn']} kV differs from its bus's Vn {vn} kV")
