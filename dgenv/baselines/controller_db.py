"""The controller database of the local control agents (Appendix E ``controller`` matrix).

Appendix E keeps one row per line and one page per fault type: ``controller(n, 1:18, m)``
holds the PSS parameters (K, Tw, T1-T4) of the three microturbines designed together for a
fault on line ``n`` of type ``m`` (PST codes 0-5 as pages 1-6), and column 19 their J. Here an
entry is keyed by line and PST code and holds, per DG, the stabiliser settings (IEEEST fields),
plus the design's J and its provenance (method, scenario, swarm, seed, time). A DG lacks a
stored controller for a disturbance when the entry has no settings for it (Table 4.8's
"found = no").

Lookup follows Appendix E's fallback rule (``get_controller``): when the entry for the fault's
type is empty, the pages are tried in order 0, 1, 2, 3, 4, 5 (three-phase first) and the first
non-empty one is used; nothing is found when every page of that line is empty.

Files are JSON with a format tag and a schema version, written atomically (temporary file,
then rename). :func:`build_database` designs every (line, code) class by GPSO and saves after
each class, so a build that is killed resumes where it stopped.

Two rules keep a build from storing settings worse than those in force (docs/gpso.md):

- **Small-signal damping check** (``min_damping``, default :data:`DB_MIN_DAMPING` = 5 %): every
  particle is linearised at the operating point before it is simulated, and one with a mode
  damped less than that is infeasible (``GPSOProblem(min_damping=...)``). Eq. 4.1 over the 5 s
  design run and the guided envelopes do not see a sustained small oscillation; this does.
- **Keep the incumbent**: an entry stores the GPSO's setting only if it passed every check and
  its J is below the incumbent's (the case's own PSS settings, scored on the same design
  disturbance under the same constraints) by more than :data:`J_RTOL`; otherwise the incumbent
  is stored with its J and ``provenance["method"] = "incumbent"``, with the reason and the
  GPSO's result beside it.

The swarm is seeded (``seeding``, default :data:`DB_SEEDING`): ``"incumbent"`` puts one
particle of the initial swarm at the case's own PSS settings, which pass the damping check, so
a small swarm always holds a feasible particle; ``"neighbours"`` adds the settings already
stored for the classes of adjacent lines (sharing a bus, same PST code), up to
:data:`MAX_NEIGHBOUR_SEEDS`; ``"none"`` draws the whole swarm (the builds before seeding).
"""

from __future__ import annotations

import json
import math
import os
import time

from tqdm import tqdm

from ..atomic import atomic_open

FORMAT = "dgenv-controller-db"
DB_MIN_DAMPING = 0.05      # minimum damping ratio of every mode of a stored setting (5 %, docs/gpso.md)
SEEDINGS = ("none", "incumbent", "neighbours")
DB_SEEDING = "incumbent"   # initial swarm of a class design: the case's own PSS plus random particles
MAX_NEIGHBOUR_SEEDS = 4    # stored settings of adjacent classes seeded at most (seeding "neighbours")
J_RTOL = 1e-9              # relative: a J this close to the incumbent's is a tie (batched runs differ by round-off)
SCHEMA_VERSION = 1
CODES = (0, 1, 2, 3, 4, 5)


def _field_bounds() -> dict:
    """``{field: (lo, hi)}``: the range a stored IEEEST field may take (gains in pu, time
    constants in s, ``u`` the on/off flag 0-1). The GPSO draws a form-"6" design's KS, T1-T4
    from :data:`~dgenv.baselines.gpso.PSS_BOUNDS` and its washout TW (stored as T5 and T6) from
    ``PSS_BOUNDS["TW"]``; a form-"3" design draws GAMMA and SIGMA and stores ``T1 = T3 =
    sqrt(GAMMA) / SIGMA``, ``T2 = T4 = 1 / (SIGMA sqrt(GAMMA))``, so its time constants span
    ``sqrt(GAMMA_lo) / SIGMA_hi`` to ``1 / (SIGMA_lo sqrt(GAMMA_lo))``. A field's range is the
    union of both forms'. An incumbent entry (the case's own settings) is held to the same range."""
    from .gpso import PSS_BOUNDS

    g_lo, g_hi = PSS_BOUNDS["GAMMA"]
    s_lo, s_hi = PSS_BOUNDS["SIGMA"]
    lead = (math.sqrt(g_lo) / s_hi, math.sqrt(g_hi) / s_lo)          # T1 = T3 of form 3, s
    lag = (1.0 / (s_hi * math.sqrt(g_hi)), 1.0 / (s_lo * math.sqrt(g_lo)))   # T2 = T4 of form 3, s
    out = {"KS": PSS_BOUNDS["KS"], "T5": PSS_BOUNDS["TW"], "T6": PSS_BOUNDS["TW"], "u": (0.0, 1.0)}
    for f, form3 in (("T1", lead), ("T3", lead), ("T2", lag), ("T4", lag)):
        lo, hi = PSS_BOUNDS[f]
        out[f] = (min(lo, form3[0]), max(hi, form3[1]))
    return out


def _finite_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _key(line, code) -> str:
    a, b = line
    if isinstance(code, bool) or code not in CODES:
        raise ValueError(f"code: must be a PST code 0-5, got {code!r}")
    return f"{a}-{b}/{int(code)}"


class ControllerDB:
    """Settings per (line, PST code) and DG, with J and provenance."""

    def __init__(self, case: str, entries: dict = None, meta: dict = None):
        self.case = case
        self.entries = dict(entries or {})
        self.meta = dict(meta or {})

    def __len__(self) -> int:
        return len(self.entries)

    def keys(self):
        return list(self.entries)

    def put(self, line, code, gen_settings: dict, J, provenance: dict) -> None:
        """Store ``{gen: {field: value}}`` (IEEEST fields per DG) for a fault class."""
        if not gen_settings or not all(isinstance(v, dict) and v for v in gen_settings.values()):
            raise ValueError("gen_settings: need {gen: {field: value, ...}, ...} with at least one DG")
        self.entries[_key(line, code)] = {"line": [line[0], line[1]], "code": int(code),
                                          "gens": {str(g): dict(v) for g, v in gen_settings.items()},
                                          "J": None if J is None else float(J), "provenance": dict(provenance)}

    def forget(self, gen, line, code) -> None:
        """Remove DG ``gen``'s settings from one class (a DG 'lacking' a controller)."""
        e = self.entries.get(_key(line, code))
        if e is not None:
            e["gens"].pop(str(gen), None)

    def has(self, gen, line, code) -> bool:
        e = self.entries.get(_key(line, code))
        return e is not None and str(gen) in e["gens"]

    def lookup(self, gen, line, code):
        """``(settings, code_used)`` for DG ``gen`` and a fault on ``line`` of type ``code``,
        with the Appendix E fallback through the other types; ``None`` when nothing is stored.
        ``line`` may be given in either direction."""
        _key(line, code)
        for ln in (tuple(line), tuple(line)[::-1]):
            if self.has(gen, ln, code):
                return dict(self.entries[_key(ln, code)]["gens"][str(gen)]), int(code)
        for c in CODES:
            for ln in (tuple(line), tuple(line)[::-1]):
                if self.has(gen, ln, c):
                    return dict(self.entries[_key(ln, c)]["gens"][str(gen)]), c
        return None

    def to_dict(self) -> dict:
        return {"format": FORMAT, "schema_version": SCHEMA_VERSION, "case": self.case, "meta": self.meta,
                "entries": self.entries}

    def save(self, path) -> None:
        """Write atomically (a reader never sees half a file)."""
        with atomic_open(path) as fh:
            json.dump(self.to_dict(), fh, indent=1, allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict, source: str = "database", case: str = None) -> "ControllerDB":
        """The database of a parsed file ``d`` (``source`` names it in errors); ``case``: the case
        the caller expects (None: any). ``ValueError`` names a bad format, schema, field, entry,
        a non-finite or out-of-bounds value (:func:`_field_bounds`) and another case."""
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ValueError(f"{source}: not a dgenv controller database (format = "
                             f"{d.get('format') if isinstance(d, dict) else type(d).__name__!r})")
        if d.get("schema_version") != SCHEMA_VERSION:
            raise ValueError(f"{source}: schema_version {d.get('schema_version')!r}, this dgenv reads {SCHEMA_VERSION}")
        if not isinstance(d.get("case"), str):
            raise ValueError(f"{source}: field 'case' missing or not a string")
        entries = d.get("entries")
        if not isinstance(entries, dict):
            raise ValueError(f"{source}: field 'entries' missing or not an object")
        for k, e in entries.items():
            if not isinstance(e, dict):
                raise ValueError(f"{source}: entries[{k!r}] must be an object, got {type(e).__name__}")
            for f in ("line", "code", "gens", "J", "provenance"):
                if f not in e:
                    raise ValueError(f"{source}: entries[{k!r}] has no field {f!r}")
            if not (isinstance(e["line"], list) and len(e["line"]) == 2):
                raise ValueError(f"{source}: entries[{k!r}].line must be [a, b], got {e['line']!r}")
            if _key(e["line"], e["code"]) != k:
                raise ValueError(f"{source}: entries[{k!r}] does not match its line/code {e['line']}/{e['code']}")
        meta = d.get("meta") or {}
        if not isinstance(meta, dict):
            raise ValueError(f"{source}: field 'meta' must be an object, got {type(meta).__name__}")
        cls._check_values(entries, meta, source)
        db = cls(d["case"], entries, meta)
        if case is not None and db.case != case:
            raise ValueError(f"{source}: field 'case' is {db.case!r}, expected a database of case {case!r}")
        return db

    @staticmethod
    def _check_values(entries: dict, meta: dict, source: str) -> None:
        """Every entry's J finite (or None: nothing feasible) and every stored setting a finite
        number of a known field inside its range (:func:`_field_bounds`), for a DG of
        ``meta["gens"]`` when the file lists them; ``ValueError`` names the entry, DG and field."""
        bounds = _field_bounds()
        gens = meta.get("gens")
        known = None if gens is None else {str(g) for g in gens}
        for k, e in entries.items():
            if e["J"] is not None and not _finite_number(e["J"]):
                raise ValueError(f"{source}: entries[{k!r}].J is {e['J']!r}, not a finite number")
            if not isinstance(e["gens"], dict):
                raise ValueError(f"{source}: entries[{k!r}].gens must be an object")
            for g, fields in e["gens"].items():
                where = f"{source}: entries[{k!r}].gens[{g!r}]"
                if known is not None and g not in known:
                    raise ValueError(f"{where}: DG {g!r} is not one of the database's DGs {sorted(known)}")
                if not isinstance(fields, dict) or not fields:
                    raise ValueError(f"{where}: must be a non-empty object of IEEEST fields")
                for f, v in fields.items():
                    if f not in bounds:
                        raise ValueError(f"{where}.{f}: unknown field (a setting holds {', '.join(bounds)})")
                    if not _finite_number(v):
                        raise ValueError(f"{where}.{f} is {v!r}, not a finite number")
                    lo, hi = bounds[f]
                    if not lo <= v <= hi:
                        raise ValueError(f"{where}.{f} = {v!r} is outside its design bounds [{lo:.4g}, {hi:.4g}]")

    @classmethod
    def load(cls, path, case: str = None) -> "ControllerDB":
        """Read a database file. ``case``: the case the caller expects (None: any). ``ValueError``
        names a missing file, a file that is not JSON (NaN and Infinity are refused), a bad
        format, schema, entry or value (:meth:`from_dict`) and a database of another case."""
        if not os.path.isfile(path):
            raise ValueError(f"path: {path} does not exist (a controller database JSON file)")

        def no_constant(name):
            raise ValueError(f"{path}: not JSON: {name} is not a number JSON allows")

        with open(path, encoding="utf-8") as fh:
            try:
                d = json.load(fh, parse_constant=no_constant)
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise ValueError(f"{path}: not JSON ({exc})") from None
        return cls.from_dict(d, str(path), case=case)


def guided_constraints(t_clear: float, speed_band: float = None):
    """The GPSO's guided constraints for a design disturbance cleared after ``t_clear`` s:
    ``None`` (the GPSO default: :func:`dgenv.baselines.gpso.default_speed_envelope`, +-0.05 pu
    for the first second) unless ``speed_band`` (pu) widens the first second's speed band,
    still narrowing to +-0.01 pu at 3 s. The ship (``aens``, H = 0.1 s) needs about 0.1 pu: a
    20 ms fault at its switchboard, inside its critical clearing time, already swings the
    generators 0.079 pu before any controller can act."""
    if speed_band is None:
        return None
    from .gpso import Envelope, GuidedConstraints

    b = float(speed_band)
    if not 0.01 < b < 1.0:
        raise ValueError(f"speed_band: must be in (0.01, 1) pu, got {speed_band!r}")
    return GuidedConstraints.default(t_clear, speed=Envelope((0.0, 1.0, 3.0), (-b, -b, -0.01), (b, b, 0.01)))


def own_settings(case, gens, form: str = "3") -> dict:
    """``{gen: {field: value}}``: the PSS (IEEEST) settings ``case`` (a loaded case) itself
    gives ``gens``, in the fields a database entry of that PSS ``form`` holds (KS, T1-T4, u;
    with form "6" also T5, T6). The incumbent of a database build."""
    from .gpso import _controller_of

    recs = {r["idx"]: r for r in case.records("IEEEST")}
    names = ("KS", "T1", "T2", "T3", "T4") + (("T5", "T6") if form == "6" else ())
    out = {}
    for g in gens:
        r = recs[_controller_of(case, "IEEEST", g)]
        out[g] = {**{f: float(r[f]) for f in names}, "u": float(r.get("u", 1.0))}
    return out


def keep_or_replace(res, J_incumbent, incumbent_what: str) -> tuple:
    """The keep-the-incumbent rule on a :class:`~dgenv.baselines.gpso.DesignResult`: ``(use,
    reason)``, ``use`` one of ``"gpso"`` (feasible, so it passed the guided constraints and the
    damping check when on, and J below ``J_incumbent``, or the incumbent infeasible: ``None``),
    ``"incumbent"`` (feasible itself and not beaten) or ``None`` (neither feasible). "Below"
    means by more than :data:`J_RTOL` of ``J_incumbent``: a GPSO seeded with the incumbent
    returns it with a J that may differ in the last digits, which is no improvement."""
    if res.feasible and (J_incumbent is None or res.J < J_incumbent * (1.0 - J_RTOL)):
        return "gpso", ""
    if J_incumbent is None:
        return None, f"GPSO found no feasible setting and {incumbent_what} are infeasible too"
    if res.feasible:
        return "incumbent", f"GPSO's best J {res.J:.6g} is not below that of {incumbent_what}, {J_incumbent:.6g}"
    check = " and the small-signal damping check" if res.constraints.get("min_damping") is not None else ""
    return "incumbent", f"GPSO found no setting that passes the guided constraints{check}"


def _check_seeding(seeding) -> str:
    if seeding not in SEEDINGS:
        raise ValueError(f"seeding: expected one of {SEEDINGS}, got {seeding!r}")
    return seeding


def seed_candidates(case, seeding: str, neighbours=()) -> list:
    """Settings to seed a class design with (:meth:`~dgenv.baselines.gpso.GPSOProblem.seed_positions`
    candidates, ``{model: {idx: {field: value}}}``): none, the settings in force (``None``: the
    case's own PSS) or those plus each of ``neighbours`` (``{gen: {field: value}}`` stored
    settings of other classes; ``case`` a loaded case)."""
    from .gpso import _controller_of

    if _check_seeding(seeding) == "none":
        return []
    out = [None]
    for gs in (neighbours if seeding == "neighbours" else ()):
        out.append({"IEEEST": {_controller_of(case, "IEEEST", g): {f: v for f, v in fields.items() if f != "u"}
                               for g, fields in gs.items()}})
    return out


def neighbour_settings(db: ControllerDB, line, code: int, gens, limit: int = MAX_NEIGHBOUR_SEEDS) -> list:
    """Up to ``limit`` distinct ``{gen: {field: value}}`` stored in ``db`` for the classes of
    PST code ``code`` on lines that share a bus with ``line`` (itself excluded), in the order
    the entries were stored, each holding a setting for every DG of ``gens``."""
    ends = {line[0], line[1]}
    out = []
    for e in db.entries.values():
        a, b = e["line"]
        if e["code"] != int(code) or {a, b} == ends or not ({a, b} & ends):
            continue
        if not all(str(g) in e["gens"] for g in gens):
            continue
        gs = {g: dict(e["gens"][str(g)]) for g in gens}
        if gs not in out:
            out.append(gs)
        if len(out) >= limit:
            break
    return out


def design_class(case: str, line, code: int, gens, *, t_on: float = 0.1, t_clear: float = 0.15,
                 mode: str = "keep", form: str = "3", n_particles: int = 30, max_iter: int = 20,
                 stall_iter: int = 6, seed: int = 0, t_end: float = 5.0, speed_band: float = None,
                 min_damping: float = DB_MIN_DAMPING, seeding: str = DB_SEEDING, neighbours=()):
    """GPSO design of the PSSs of ``gens`` for one fault class; returns
    ``(gen_settings, J, provenance)``: the GPSO's setting if it beats the case's own PSS
    settings (the incumbent) on the design disturbance, else the incumbent (provenance method
    ``"incumbent"``, with the reason); ``gen_settings`` empty when neither is feasible.
    ``speed_band``: see :func:`guided_constraints` (None: the GPSO's default constraints);
    ``min_damping``: the small-signal damping check of every particle (a damping ratio,
    default 5 %; None switches it off; ``GPSOProblem``; a class whose fault opens a line is
    also checked at the post-disturbance point). ``seeding``: one of :data:`SEEDINGS` (module
    docstring), ``neighbours``: the stored settings ``{gen: {field: value}}`` that
    ``"neighbours"`` seeds besides the incumbent (:func:`neighbour_settings`); at most
    ``n_particles`` seeds, the incumbent first."""
    from ..scenarios import Disturbance, Scenario
    from .gpso import GPSOProblem, PSSDesign, _controller_of, design

    a, b = line
    if code <= 3:
        d = Disturbance("fault", t_on, t_on + t_clear, a=a, b=b, code=code, mode=mode)
    elif code == 4:
        d = Disturbance("line_loss", t_on, None, a=a, b=b)
    else:
        d = Disturbance("load_loss", t_on, None, a=b)
    scn = Scenario(f"db/{a}-{b}/{code}", case, (d,))
    problem = GPSOProblem(scn, [PSSDesign(g, form=form) for g in gens], t_end=t_end,
                          constraints=guided_constraints(t_clear, speed_band), min_damping=min_damping)
    X0, _ = problem.seed_positions(seed_candidates(problem.case, seeding, neighbours))
    X0 = X0[:n_particles]
    res = design(problem, n_particles=n_particles, max_iter=max_iter, stall_iter=stall_iter, seed=seed,
                 initial=X0 if len(X0) else None)
    use, reason = keep_or_replace(res, res.baseline["J"], "the case's own PSS settings")
    prov = {"method": "gpso", "scenario": scn.to_dict(), "form": form, "n_particles": n_particles,
            "max_iter": max_iter, "stall_iter": stall_iter, "seed": seed, "index": res.index,
            "seeding": seeding, "seeds": int(len(X0)),
            **({} if speed_band is None else {"speed_band": float(speed_band)}),
            "min_damping": min_damping, "generations": res.pso["iterations"],
            **({"post_disturbance": res.constraints["post_disturbance"]} if "post_disturbance" in res.constraints
               else {}),
            "J_case_settings": res.baseline["J"], "damping_case_settings": res.baseline.get("damping"),
            "wall_s": round(res.wall_s, 3), "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    if use == "gpso":
        settings = {g: res.settings["IEEEST"][_controller_of(problem.case, "IEEEST", g)] for g in gens}
        return settings, res.J, dict(prov, damping=res.constraints.get("best_damping"))
    gpso = {"J": res.J, "feasible": res.feasible, "damping": res.constraints.get("best_damping"),
            "x": res.x if res.feasible else None, "names": res.names,
            "violation": res.constraints.get("best_violation")}
    if use is None:
        return {}, None, dict(prov, reason=reason, gpso=gpso)
    prov = dict(prov, method="incumbent", incumbent="the case's own PSS settings", reason=reason,
                damping=res.baseline.get("damping"), gpso=gpso)
    return own_settings(problem.case, gens, form), res.baseline["J"], prov


def build_database(case: str, path, *, lines=None, codes=(0,), gens=None, resume: bool = True,
                   progress: bool = True, **design_kw) -> ControllerDB:
    """Design every (line, code) class of ``case`` and store it in ``path``.

    ``lines``: (a, b) pairs (default: every in-service line, fault at its first-named end);
    ``gens``: DGs designed together (default: every synchronous machine). The file is saved
    after each class; with ``resume`` an existing file is loaded and its classes skipped.
    ``design_kw``: :func:`design_class`'s options; with ``seeding="neighbours"`` each class is
    seeded with the settings stored so far for its adjacent classes (:func:`neighbour_settings`).
    """
    from ..scenarios import system_for

    system = system_for(case)
    net = system.net
    if lines is None:
        lines = [(net.bus_ids[net.line_from[k]], net.bus_ids[net.line_to[k]])
                 for k in range(len(net.line_ids)) if net.line_in_service[k]
                 and net.bus_ids[net.line_from[k]] not in [net.bus_ids[i] for i in system.infinite_bus]]
    gens = list(gens or [system.gen_ids[g] for g in system.sync_slots])
    design_kw = {"min_damping": DB_MIN_DAMPING, "seeding": DB_SEEDING, **design_kw}
    _check_seeding(design_kw["seeding"])
    if "neighbours" in design_kw:
        raise ValueError("neighbours: build_database finds each class's neighbours itself (seeding='neighbours')")
    if resume and os.path.exists(path):
        db = ControllerDB.load(path, case=case)
        was = db.meta.get("design", {}).get("min_damping")
        if was != design_kw["min_damping"]:
            raise ValueError(f"{path}: built with min_damping {was!r}, this build asks for "
                             f"{design_kw['min_damping']!r}: start over (--fresh) or build into another file")
    else:
        db = ControllerDB(case, meta={"gens": gens, "design": {k: v for k, v in design_kw.items()}})
    todo = [(tuple(ln), c) for ln in lines for c in codes if _key(ln, c) not in db.entries]
    for ln, c in tqdm(todo, desc=f"controller database {case}", disable=not progress):
        near = neighbour_settings(db, ln, c, gens) if design_kw["seeding"] == "neighbours" else ()
        settings, J, prov = design_class(case, ln, c, gens, neighbours=near, **design_kw)
        if settings:
            db.put(ln, c, settings, J, prov)
        else:                  # designed, nothing feasible: kept (empty) so a resumed build skips it
            db.entries[_key(ln, c)] = {"line": list(ln), "code": c, "gens": {}, "J": None, "provenance": prov}
        db.save(path)
    return db


def _parse_lines(text):
    out = []
    for item in filter(None, (text or "").split(",")):
        a, sep, b = item.partition("-")
        if not sep:
            raise ValueError(f"--lines: expected A-B[,A-B...], got {item!r}")
        out.append(tuple(int(v) if v.strip().lstrip("-").isdigit() else v.strip() for v in (a, b)))
    return out or None


def cmd_database(args) -> int:
    if args.action == "show":
        db = ControllerDB.load(args.path, case=args.case)
        print(f"{args.path}: case {db.case}, {len(db)} classes")
        for k in sorted(db.entries):
            e = db.entries[k]
            j = "infeasible" if e["J"] is None else f"J {e['J']:.4g}"
            how = e["provenance"].get("method", "?")
            print(f"  {k:>12}  {j:>14}  {how:>9}  DGs: {', '.join(sorted(e['gens'])) or '-'}")
        return 0
    codes = tuple(int(c) for c in args.codes.split(","))
    db = build_database(args.case, args.path, lines=_parse_lines(args.lines), codes=codes,
                        gens=args.gens.split(",") if args.gens else None, resume=not args.fresh,
                        t_clear=args.t_clear, mode=args.mode, form=args.form, n_particles=args.particles,
                        max_iter=args.iters, stall_iter=args.stall, seed=args.seed,
                        min_damping=None if args.no_damping_check else args.min_damping, seeding=args.seeding,
                        **({} if args.speed_band is None else {"speed_band": args.speed_band}))
    print(f"{args.case}: {len(db)} classes in {args.path}")
    return 0


def add_cli(sub) -> None:
    """Register ``dgenv database build|show`` on the CLI's subparsers."""
    p = sub.add_parser("database", help="build (GPSO per fault class, resumable) or show a controller database")
    p.add_argument("action", choices=("build", "show"),
                   help="build: GPSO per fault class into PATH (resumable); show: summarise PATH")
    p.add_argument("path", help="database JSON file (written atomically after each class)")
    p.add_argument("--case", help="case to build for (build); show: the case the database must be of")
    p.add_argument("--lines", help="A-B,... fault at the A end (default: every line)")
    p.add_argument("--codes", default="0", help="PST codes, comma separated (default 0)")
    p.add_argument("--gens", help="DGs designed together (default: all)")
    p.add_argument("--t-clear", type=float, default=0.15, help="fault duration of the design disturbance, s")
    p.add_argument("--mode", choices=("trip", "keep"), default="keep")
    p.add_argument("--form", choices=("3", "6"), default="3", help="PSS parameter form")
    p.add_argument("--particles", type=int, default=30)
    p.add_argument("--iters", type=int, default=20)
    p.add_argument("--stall", type=int, default=6)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--speed-band", type=float, help="half-width (pu) of the guided speed band in the first second "
                   "(default: the GPSO's 0.05; the ship needs about 0.1)")
    p.add_argument("--min-damping", type=float, default=DB_MIN_DAMPING,
                   help="small-signal check: smallest damping ratio allowed for any mode of a design at the "
                   f"operating point (default {DB_MIN_DAMPING})")
    p.add_argument("--no-damping-check", action="store_true", help="switch the small-signal damping check off")
    p.add_argument("--seeding", choices=SEEDINGS, default=DB_SEEDING,
                   help="initial swarm of each class: incumbent = one particle at the case's own PSS settings; "
                   "neighbours = also the settings stored for adjacent lines' classes; none = all random "
                   f"(default {DB_SEEDING})")
    p.add_argument("--fresh", action="store_true", help="start over instead of resuming an existing file")
    p.set_defaults(func=cmd_database)
