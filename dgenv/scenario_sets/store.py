"""Frozen scenario-set files: schema, atomic writing, validated loading, lookup by name and id.

A set file ``dgenv/scenario_sets/<case>__<name>.json`` holds one JSON object::

    {"format": "dgenv-scenario-set", "schema_version": 1, "sets_version": N, "case": ..., "name": ...,
     "generated_by": "<the exact command>", "rule": "<how the set was drawn / split>",
     "proportions": {"target": {...} or null, "measured": {...}}, "scenarios": [<Scenario.to_dict()>, ...]}

with one scenario per line. :func:`load_set_file` checks every field and raises ValueError
naming the file and the bad field. Which cases ship which sets (:data:`CASES`,
:data:`SET_CASES`) is read from the case profiles (:data:`dgenv.cases.profiles.PROFILES`).
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from functools import lru_cache

import numpy as np

from ..atomic import write_text_atomic
from ..cases.profiles import cases_where, named_set_case
from ..scenarios import Scenario
from .calibration import NOMINAL, package_dir

FORMAT = "dgenv-scenario-set"
SCHEMA_VERSION = 1
#: version of the frozen sets' content; bump it whenever the shipped files change meaning
SETS_VERSION = 1
SPLITS = ("train", "val", "test")
#: the cases with frozen sets: those whose profile has ``scenario_sets`` (:data:`dgenv.cases.profiles.PROFILES`)
CASES = cases_where("scenario_sets")
#: the dissertation's own sets, in the order of :data:`SET_NAMES`; the case that ships each is
#: the profile that names it (``CaseProfile.named_sets``)
NAMED_SETS = ("table-4.8", "table-4.8-trip", "section-4.4.1", "section-4.4.2", "chapter-5")
#: set name -> cases that ship it
SET_CASES = {**{name: CASES for name in SPLITS + ("test-ood",)},
             **{name: (named_set_case(name),) for name in NAMED_SETS}}
SET_NAMES = tuple(SET_CASES)
FIELDS = ("format", "schema_version", "sets_version", "case", "name", "generated_by", "rule", "proportions",
          "scenarios")


def set_path(case: str, name: str, directory=None) -> str:
    return os.path.join(directory or package_dir(), f"{case}__{name}.json")


def available_sets(case: str) -> tuple:
    """Names of the sets shipped for ``case``."""
    return tuple(n for n, cases in SET_CASES.items() if case in cases)


def check_name(name: str, case: str) -> None:
    if name not in SET_CASES:
        raise ValueError(f"scenario set {name!r}: unknown name (sets: {', '.join(SET_NAMES)})")
    if case not in SET_CASES[name]:
        raise ValueError(f"scenario set {name!r}: not shipped for case {case!r} "
                         f"(it exists for {', '.join(SET_CASES[name])})")


def _shares(counter: Counter, total: int) -> dict:
    return {str(k): round(v / total, 4) for k, v in sorted(counter.items(), key=lambda kv: str(kv[0]))}


def proportions(scenarios) -> dict:
    """Measured shares of a set: severity band, operating point, code, mode, resistance, ..."""
    n = len(scenarios)
    band = Counter(next((t for t in s.tags if t in ("stable", "near-critical", "beyond-critical")), "none")
                   for s in scenarios)
    dists = [d for s in scenarios for d in s.disturbances if d.pst_code is not None]
    faults = [d for d in dists if d.kind == "fault"]
    meta = [dict(s.meta) for s in scenarios]
    out = {
        "n": n,
        "severity": _shares(band, n),
        "operating_point": _shares(Counter("nominal" if s.operating_point[1:] == NOMINAL else "stressed"
                                           for s in scenarios), n),
        "code": _shares(Counter(d.pst_code for d in dists), max(1, len(dists))),
        "mode": _shares(Counter(d.mode for d in faults), max(1, len(faults))),
        "fault_r": _shares(Counter("bolted" if d.r == 0 and d.x == 0 else "resistive"
                                   for d in faults if d.code == 0), max(1, sum(d.code == 0 for d in faults))),
        "missing_controllers": round(sum(bool(s.missing_controllers) for s in scenarios) / n, 4),
        "open_loop": _shares(Counter(m.get("open_loop", "n/a") for m in meta), n),
        "cct_rule": _shares(Counter(m.get("cct_rule", "n/a") for m in meta), n),
    }
    return out


def _dumps(value) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def write_set_file(path: str, case: str, name: str, scenarios, generated_by: str, rule: str, target=None) -> str:
    """Write a set atomically (``dgenv.atomic``), one scenario per line; returns ``path``."""
    head = {"format": FORMAT, "schema_version": SCHEMA_VERSION, "sets_version": SETS_VERSION, "case": case,
            "name": name, "generated_by": generated_by, "rule": rule,
            "proportions": {"target": target, "measured": proportions(scenarios)}}
    lines = ["{"] + [f" {json.dumps(k)}: {_dumps(v)}," for k, v in head.items()] + [' "scenarios": [']
    body = [_dumps(s.to_dict()) for s in scenarios]
    lines += [f"  {b}," for b in body[:-1]] + [f"  {b}" for b in body[-1:]] + [" ]", "}", ""]
    write_text_atomic(path, "\n".join(lines))
    return path


def _need(doc, field, kind, path):
    if field not in doc:
        raise ValueError(f"{path}: missing field {field!r}")
    value = doc[field]
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise ValueError(f"{path}: field {field!r} must be {getattr(kind, '__name__', kind)}, "
                         f"got {type(value).__name__}")
    return value


def load_set_file(path: str, case=None, name=None) -> dict:
    """Parse and validate a set file; ``doc["scenarios"]`` becomes a tuple of :class:`Scenario`."""
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: the file must hold one JSON object")
    unknown = set(doc) - set(FIELDS)
    if unknown:
        raise ValueError(f"{path}: unknown field(s) {sorted(unknown)}")
    if _need(doc, "format", str, path) != FORMAT:
        raise ValueError(f"{path}: field 'format' must be {FORMAT!r}, got {doc['format']!r}")
    if _need(doc, "schema_version", int, path) != SCHEMA_VERSION:
        raise ValueError(f"{path}: field 'schema_version' must be {SCHEMA_VERSION}, got {doc['schema_version']!r}")
    if _need(doc, "sets_version", int, path) != SETS_VERSION:
        raise ValueError(f"{path}: field 'sets_version' is {doc['sets_version']!r}, this dgenv reads "
                         f"{SETS_VERSION}: regenerate with python -m dgenv.scenario_sets")
    for field, expected in (("case", case), ("name", name)):
        if _need(doc, field, str, path) != (expected if expected is not None else doc[field]):
            raise ValueError(f"{path}: field {field!r} is {doc[field]!r}, expected {expected!r}")
    if doc["name"] not in SET_CASES:
        raise ValueError(f"{path}: field 'name' {doc['name']!r} is not a known set ({', '.join(SET_NAMES)})")
    for field in ("generated_by", "rule"):
        if not _need(doc, field, str, path).strip():
            raise ValueError(f"{path}: field {field!r} must not be empty")
    props = _need(doc, "proportions", dict, path)
    if set(props) != {"target", "measured"} or not isinstance(props["measured"], dict):
        raise ValueError(f"{path}: field 'proportions' must hold 'target' and 'measured' (an object)")
    raw = _need(doc, "scenarios", list, path)
    if not raw:
        raise ValueError(f"{path}: field 'scenarios' is empty")
    out, ids = [], set()
    for k, item in enumerate(raw):
        if not isinstance(item, dict):
            raise ValueError(f"{path}: field 'scenarios[{k}]' must be an object")
        try:
            scn = Scenario.from_dict(item)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: field 'scenarios[{k}]': {exc}") from None
        if scn.case != doc["case"]:
            raise ValueError(f"{path}: field 'scenarios[{k}].case' is {scn.case!r}, the set's case is {doc['case']!r}")
        if scn.id in ids:
            raise ValueError(f"{path}: field 'scenarios[{k}].id' {scn.id!r} is not unique")
        ids.add(scn.id)
        out.append(scn)
    doc["scenarios"] = tuple(out)
    return doc


@lru_cache(maxsize=64)
def get_set(name: str, case: str) -> tuple:
    """The frozen scenario set ``name`` of ``case`` (a tuple of :class:`Scenario`; cached)."""
    check_name(name, case)
    path = set_path(case, name)
    if not os.path.exists(path):
        raise ValueError(f"scenario set {name!r} of {case}: file {path} is missing "
                         f"(python -m dgenv.scenario_sets --case {case} writes it)")
    return load_set_file(path, case, name)["scenarios"]


def find_scenario(scenario_id: str) -> Scenario:
    """The shipped scenario with id ``<case>/<set>/...``."""
    parts = str(scenario_id).split("/")
    if len(parts) < 3:
        raise ValueError(f"scenario id {scenario_id!r}: expected '<case>/<set>/<key>'")
    for scn in get_set(parts[1], parts[0]):
        if scn.id == scenario_id:
            return scn
    raise ValueError(f"scenario id {scenario_id!r}: not in set {parts[1]!r} of {parts[0]}")


def pick_scenario(scenarios, seed) -> Scenario:
    """The scenario an episode seeded with ``seed`` uses: the same seed, the same scenario."""
    scenarios = tuple(scenarios)
    if not scenarios:
        raise ValueError("pick_scenario: the scenario list is empty")
    u = np.random.default_rng(seed).random()
    return scenarios[min(len(scenarios) - 1, int(math.floor(u * len(scenarios))))]
