"""Training data for the disturbance classifier: terminal-voltage windows from batched simulations.

Dissertation section 4.4.1 B, Table 4.7 and Appendix E (the ``m_IEEE37_2MT_NNData`` script):
the network input is the microturbine's terminal-voltage magnitude for 80 samples
after the fault, and the classes are the 36 lines of Table B.1 in order less lines
13 17 20 22 23 25 26 29 30 31 32 33 35 36 of that order (Appendix E ``del_line``), 22 lines.

Why those 14 lines go: PST places a fault "on line a-b" at bus a, and each deleted
line starts at a bus that an earlier line of Table B.1 already starts at (3-14 and 3-17 at
bus 3 like 3-4, 15-16 at 15 like 15-28, ...). While the fault is on, such faults are the same
fault, so no voltage window can tell them apart; the 22 kept lines are the first line of each
distinct fault bus (:func:`fault_lines` checks this against ``del_line``).

The window (:func:`voltage_window`): 80 samples every ``WINDOW_S / 80 = 0.625`` ms from the
fault onset, ``t_on + k * 0.625 ms`` for k = 0..79, so the last sample is 49.4 ms after the
onset: "less than 50 msec" of local voltage (section 3.5 D), taken from the simulator's record
on its own grid (2.5 ms on ``ieee37_3mt``, 5 ms on ``ieee37_2mt``: ``Simulator(system).dt``),
because a local agent running inside a :class:`~dgenv.sim.engine.Simulator` at its default
step sees exactly that record; the 0.625 ms grid keeps the input size of Table 4.7. The record
at the onset instant is the post-fault state (the engine's records are right-continuous) and
is the first sample. ``method="hold"`` (the default) takes the latest record at or before each
sample time, so no sample depends on the record after it (a clearing at 50 ms stays out of the
window); ``method="linear"`` interpolates between records, as the first shipped models were
trained (it lets a clearing at exactly 50 ms reach the last samples). A dataset and a model
record which one made their windows (``settings["window"]``, ``FaultClassifier.window_method``;
files without it are ``"linear"``), and ``FaultClassifier.window`` applies the model's own.
docs/classifier.md gives the measured difference to a simulation at a native 0.625 ms step.

:func:`generate_dataset` varies the operating point (every load scaled, new power flow: one
:class:`~dgenv.sim.engine.Simulator` per load level, all fault scenarios of that level in one
batch), the fault duration (clearing time minus onset) and the fault resistance (pu on the
system base, 1 MVA and 4.8 kV on the feeder: 1 pu = 23.04 ohm), on a grid (training) or drawn
uniformly (held-out). :class:`Dataset` files are an ``.npz`` of plain arrays (read with
``allow_pickle=False``) plus a ``.json`` sidecar holding the generation settings and the
schema version; both are written atomically. Which rule gives a case its classes
(:data:`FEEDER_CASES`, :data:`NETWORK_CASES`) is the case profile's ``classifier_classes``
(:data:`dgenv.cases.profiles.PROFILES`).
"""

from __future__ import annotations

import json
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..cases.profiles import PROFILES
from ..sidecar import read_sidecar

FORMAT = "dgenv-classifier-dataset"
SCHEMA_VERSION = 1
WINDOW_SAMPLES = 80          # Table 4.7 / Appendix E ``data_acc = 80``
WINDOW_S = 0.05              # section 3.5 D: "less than 50 msec"
SAMPLE_S = WINDOW_S / WINDOW_SAMPLES   # 0.625 ms
FAULT_CODES = (0, 1, 2, 3)   # PST codes (Appendix E): 3-phase-ground, line-ground, line-line-ground, line-line
DEL_LINE = (13, 17, 20, 22, 23, 25, 26, 29, 30, 31, 32, 33, 35, 36)   # Appendix E, 1-based in Table B.1
# the case profiles' ``classifier_classes`` (dgenv.cases.profiles.PROFILES): the Table B.1 classes
# of the feeder, or the classes from the case's own network (fault_lines)
FEEDER_CASES = tuple(c for c, p in PROFILES.items() if p.classifier_classes == "table-b1")
NETWORK_CASES = tuple(c for c, p in PROFILES.items() if p.classifier_classes == "network")
WINDOW_METHODS = ("hold", "linear")   # see voltage_window; "linear" is what files without the field used
ONSET_TOL = 1e-6                      # s: how close t_on must be to a record time


def table_b1_lines() -> list:
    """The 36 branches of Table B.1 in order, as ``(from_bus, to_bus)`` (the shipped CSV copy)."""
    from ..cases import DATA_DIR

    out = []
    with open(Path(DATA_DIR) / "ieee37_appendix_b.csv", encoding="utf-8") as fh:
        for row in fh:
            parts = row.strip().split(",")
            if parts[0] == "branch":
                out.append((int(parts[1]), int(parts[2])))
    if len(out) != 36:
        raise ValueError(f"ieee37_appendix_b.csv: expected 36 branches, found {len(out)}")
    return out


def fault_lines(case: str) -> list:
    """The classifier's classes for ``case``: the 22 lines of Appendix E, in Table B.1 order.

    Defined for the IEEE 37-node feeder cases (``FEEDER_CASES``) and, by the same rule applied
    to the case's own network, for ``NETWORK_CASES`` (the ship: chapter 5's "similar to Table
    4.7"): the first in-service line of each distinct fault bus (the line's from-bus, not an
    infinite bus), in the network's line order (``aens``: 1-2, 2-3, 3-4, 11-12, 12-13, 13-14;
    the bus-tie 1-11 starts at bus 1 like 1-2). Pass ``lines=`` explicitly to
    :func:`generate_dataset` for any other case.
    """
    if case in NETWORK_CASES:
        from ..scenarios import system_for

        system = system_for(case)
        net, first_per_bus = system.net, {}
        slack = {net.bus_ids[i] for i in system.infinite_bus}
        for k in range(len(net.line_ids)):
            a, b = int(net.bus_ids[net.line_from[k]]), int(net.bus_ids[net.line_to[k]])
            if net.line_in_service[k] and a not in slack:
                first_per_bus.setdefault(a, (a, b))
        return list(first_per_bus.values())
    if case not in FEEDER_CASES:
        raise ValueError(f"case: the Appendix E classes are defined for the feeder cases {FEEDER_CASES} "
                         f"and {NETWORK_CASES}, not {case!r}; pass lines=[(a, b), ...]")
    all_lines = table_b1_lines()
    kept = [ln for i, ln in enumerate(all_lines, start=1) if i not in DEL_LINE]
    first_per_bus = {}
    for ln in all_lines:
        first_per_bus.setdefault(ln[0], ln)
    if kept != list(first_per_bus.values()):
        raise ValueError("Table B.1: the del_line rule no longer matches 'first line per fault bus'")
    return kept


def voltage_window(t, v, t_on: float, n_samples: int = WINDOW_SAMPLES, length: float = WINDOW_S,
                   method: str = "hold") -> np.ndarray:
    """Sample a recorded voltage onto the classifier's window.

    ``t``: record times (s, increasing), shape (T,); ``v``: values (pu), shape (..., T);
    ``t_on``: fault onset (s), a record time (to 1 us). Returns shape (..., n_samples), the
    values at ``tau_k = t_on + k * length / n_samples``, k = 0..n_samples-1: ``method="hold"``,
    the latest record at or before ``tau_k`` (causal); ``method="linear"``, linear
    interpolation between the records at or after ``t_on``. Raises ValueError when the record
    does not hold the onset or does not reach the last sample.
    """
    if method not in WINDOW_METHODS:
        raise ValueError(f"method: must be one of {WINDOW_METHODS}, got {method!r}")
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    if t.ndim != 1 or v.shape[-1:] != t.shape:
        raise ValueError(f"t, v: need t of shape (T,) and v of shape (..., T), got {t.shape} and {v.shape}")
    if isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 2:
        raise ValueError(f"n_samples: must be an integer >= 2, got {n_samples!r}")
    targets = t_on + np.arange(n_samples) * (length / n_samples)
    first = int(np.searchsorted(t, t_on - ONSET_TOL))
    if first >= t.size or abs(t[first] - t_on) > ONSET_TOL or t[-1] < targets[-1] - ONSET_TOL:
        raise ValueError(f"t: the record ({t[0] if t.size else None} to {t[-1] if t.size else None} s) must hold "
                         f"the onset {t_on} s as a record point and reach {targets[-1]:.6f} s")
    ts, vs = t[first:], v[..., first:]
    if method == "hold":
        return vs[..., np.searchsorted(ts, targets + ONSET_TOL, side="right") - 1]
    if ts.size < 2:
        raise ValueError("t: linear interpolation needs two records from the onset on")
    j = np.clip(np.searchsorted(ts, targets, side="right") - 1, 0, ts.size - 2)
    w = np.clip((targets - ts[j]) / (ts[j + 1] - ts[j]), 0.0, 1.0)
    return vs[..., j] * (1.0 - w) + vs[..., j + 1] * w


def _range(name, value, lower=0.0):
    try:
        lo, hi = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: need (low, high), got {value!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo < lower or hi < lo:
        raise ValueError(f"{name}: need finite {lower} <= low <= high, got {value!r}")
    return lo, hi


def _count(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name}: must be a positive integer, got {value!r}")
    return int(value)


@dataclass
class Dataset:
    """Voltage windows and their labels.

    ``X``: (N, G, S) float32, terminal-voltage magnitude (pu) of every DG in ``gens`` on the
    window grid; ``y_line``: (N,) index into ``classes`` ((K, 2) line ends a, b: the fault sits
    at a); ``y_code``: (N,) PST code; ``load_scale``: (N,) operating point; ``clearing``: (N,)
    fault duration (s); ``r_fault``: (N,) fault resistance (pu, system base); ``settings``: the
    generation settings (JSON-safe).
    """

    X: np.ndarray
    y_line: np.ndarray
    y_code: np.ndarray
    load_scale: np.ndarray
    clearing: np.ndarray
    r_fault: np.ndarray
    classes: np.ndarray
    gens: tuple
    settings: dict = field(default_factory=dict)

    ARRAYS = ("X", "y_line", "y_code", "load_scale", "clearing", "r_fault", "classes", "gens")

    def __post_init__(self):
        self.X = np.asarray(self.X, dtype=np.float32)
        self.y_line = np.asarray(self.y_line, dtype=np.int64)
        self.y_code = np.asarray(self.y_code, dtype=np.int64)
        for name in ("load_scale", "clearing", "r_fault"):
            setattr(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        self.classes = np.asarray(self.classes, dtype=np.int64).reshape(-1, 2)
        self.gens = tuple(str(g) for g in self.gens)
        self.validate()

    def validate(self) -> None:
        """Check shapes and label ranges; ValueError naming the bad field."""
        if self.X.ndim != 3:
            raise ValueError(f"X: need shape (N, n_gens, n_samples), got {self.X.shape}")
        n, g, s = self.X.shape
        if g != len(self.gens) or g == 0:
            raise ValueError(f"gens: X holds {g} DGs but gens lists {len(self.gens)} ({self.gens})")
        if s < 2:
            raise ValueError(f"X: need at least 2 samples per window, got {s}")
        if not np.all(np.isfinite(self.X)):
            raise ValueError("X: windows must be finite")
        for name in ("y_line", "y_code", "load_scale", "clearing", "r_fault"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name}: need shape ({n},) like X, got {getattr(self, name).shape}")
        if len(self.classes) == 0:
            raise ValueError("classes: empty")
        if n and (self.y_line.min() < 0 or self.y_line.max() >= len(self.classes)):
            raise ValueError(f"y_line: labels must index classes [0, {len(self.classes)})")
        if n and not np.isin(self.y_code, FAULT_CODES).all():
            raise ValueError(f"y_code: labels must be PST fault codes {FAULT_CODES}")
        if len(set(self.gens)) != len(self.gens):
            raise ValueError(f"gens: duplicate ids in {self.gens}")

    @property
    def n(self) -> int:
        return int(self.X.shape[0])

    @property
    def n_samples(self) -> int:
        return int(self.X.shape[2])

    @property
    def window_method(self) -> str:
        """How the windows were sampled (:func:`voltage_window`): ``settings["window"]``, the
        parts' common method for a concatenation, ``"linear"`` for files without the field."""
        parts = self.settings.get("parts", [self.settings])
        methods = {p.get("window", "linear") for p in parts}
        return methods.pop() if len(methods) == 1 else "mixed"

    @property
    def class_lines(self) -> list:
        """The classes as ``(a, b)`` tuples."""
        return [(int(a), int(b)) for a, b in self.classes]

    def gen_index(self, gen) -> int:
        try:
            return self.gens.index(str(gen))
        except ValueError:
            raise ValueError(f"gen: {gen!r} is not in the dataset (gens: {list(self.gens)})") from None

    def windows(self, gen) -> np.ndarray:
        """(N, S) windows of DG ``gen``."""
        return self.X[:, self.gen_index(gen), :]

    def subset(self, mask) -> "Dataset":
        """The rows selected by a boolean mask or an index array (same classes and settings)."""
        m = np.asarray(mask)
        return Dataset(self.X[m], self.y_line[m], self.y_code[m], self.load_scale[m], self.clearing[m],
                       self.r_fault[m], self.classes, self.gens, dict(self.settings))

    @staticmethod
    def concat(parts) -> "Dataset":
        """Rows of several datasets with the same classes, DGs and window length."""
        parts = list(parts)
        if not parts:
            raise ValueError("parts: need at least one dataset")
        first = parts[0]
        for p in parts[1:]:
            if p.gens != first.gens or not np.array_equal(p.classes, first.classes) or p.n_samples != first.n_samples \
                    or p.window_method != first.window_method:
                raise ValueError("parts: datasets differ in gens, classes, window length or window method")
        cat = {name: np.concatenate([getattr(p, name) for p in parts]) for name in Dataset.ARRAYS[:6]}
        return Dataset(**cat, classes=first.classes, gens=first.gens, settings={"parts": [p.settings for p in parts]})

    def save(self, path) -> Path:
        """Write ``<stem>.npz`` (arrays) and ``<stem>.json`` (settings); returns the npz path."""
        npz, side = _paths(path)
        npz.parent.mkdir(parents=True, exist_ok=True)
        arrays = {name: getattr(self, name) for name in self.ARRAYS}
        arrays["gens"] = np.asarray(self.gens, dtype=str)
        arrays["schema_version"] = np.asarray(SCHEMA_VERSION, dtype=np.int64)
        meta = {"format": FORMAT, "schema_version": SCHEMA_VERSION, "n": self.n, "gens": list(self.gens),
                "classes": self.classes.tolist(), "n_samples": self.n_samples, "settings": self.settings}
        _atomic_write(npz, lambda fh: np.savez(fh, **arrays), binary=True)
        _atomic_write(side, lambda fh: json.dump(meta, fh, indent=1), binary=False)
        return npz


def _paths(path):
    p = Path(path)
    if p.suffix in (".npz", ".json"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".npz"), p.with_name(p.name + ".json")


def _atomic_write(path: Path, writer, binary: bool) -> None:
    """``writer(fh)`` into ``path`` through :func:`dgenv.atomic.atomic_open` (temp file, fsync, rename)."""
    from ..atomic import atomic_open

    with atomic_open(path, "wb" if binary else "w") as fh:
        writer(fh)


def load_dataset(path) -> Dataset:
    """Read a dataset written by :meth:`Dataset.save` (npz with ``allow_pickle=False``).

    Raises ValueError naming the bad field on a missing file, a wrong format or schema version,
    a missing array or inconsistent shapes.
    """
    if Path(path).suffix == ".pt":
        raise ValueError(f"path: {path} is a classifier (.pt), not a dataset (a .npz with its .json sidecar)")
    npz, side = _paths(path)
    for p in (npz, side):
        if not p.is_file():
            raise ValueError(f"path: {p} does not exist (a dataset is a .npz with its .json sidecar)")
    meta = read_sidecar(side, FORMAT, SCHEMA_VERSION)
    try:
        z = np.load(npz, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError("not an npz archive")
        with z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:   # a truncated file: BadZipFile
        raise ValueError(f"path: {npz} is not a readable npz of plain arrays ({exc})") from None
    missing = [k for k in Dataset.ARRAYS + ("schema_version",) if k not in data]
    if missing:
        raise ValueError(f"{missing[0]}: array missing from {npz}")
    if int(data["schema_version"]) != SCHEMA_VERSION:
        raise ValueError(f"schema_version: {npz} has {int(data['schema_version'])}, this code reads {SCHEMA_VERSION}")
    ds = Dataset(data["X"], data["y_line"], data["y_code"], data["load_scale"], data["clearing"], data["r_fault"],
                 data["classes"], tuple(data["gens"].tolist()), meta.get("settings", {}))
    if list(ds.gens) != meta.get("gens") or ds.classes.tolist() != meta.get("classes") or ds.n != meta.get("n") \
            or ds.n_samples != meta.get("n_samples"):
        raise ValueError(f"sidecar: {side} does not describe {npz} (gens, classes, n or n_samples differ)")
    return ds


def _gens_of(case, gen):
    from ..scenarios import system_for

    system = system_for(case)
    motors = {r["idx"] for r in system.case.records("Motor3")}     # a motor is no DG (aens: IM_P, IM_S)
    all_gens = [str(g) for g in system.gen_ids if g not in motors]
    if gen is None:
        return all_gens
    wanted = [gen] if isinstance(gen, str) else list(gen)
    bad = [g for g in wanted if str(g) not in all_gens]
    if bad or not wanted:
        raise ValueError(f"gen: {bad or wanted!r} not among the DGs of {case} ({all_gens})")
    return [str(g) for g in wanted]


def generate_dataset(case: str, gen=None, *, lines=None, codes=FAULT_CODES, sampling: str = "grid",
                     n_loads: int = 3, n_clearings: int = 7, n_impedances: int = 3, n_variations: int = 3,
                     seed: int = 0, load_range=(0.9, 1.1), clearing_range=(0.02, 0.05),
                     impedance_range=(0.0, 0.005), t_on: float = 0.1, mode: str = "trip", dt=None,
                     window: str = "hold", progress: bool = True) -> Dataset:
    """Simulate every fault class of ``case`` and collect the DGs' voltage windows.

    ``gen``: a DG id, a list of them, or None for every DG (the windows of all DGs come from the
    same runs). ``lines``: fault classes ``(a, b)`` (default :func:`fault_lines`); ``codes``:
    PST fault codes. ``sampling="grid"``: ``n_loads`` load scales, ``n_clearings`` fault
    durations (s) and ``n_impedances`` fault resistances (pu, system base) evenly spaced over
    ``load_range``, ``clearing_range``, ``impedance_range`` (ends included), every combination
    for every (line, code). ``sampling="random"``: ``n_loads`` load scales and, per (line, code,
    load), ``n_variations`` (duration, resistance) pairs, all uniform in the ranges, from
    ``numpy.random.default_rng(seed)``. Faults start at ``t_on`` (s) and are cleared in ``mode``
    (``"trip"`` or ``"keep"``, :func:`dgenv.sim.events.line_fault`); DG dispatch is held at its
    scheduled value (the substation takes the load change), except in a case without an infinite
    bus (``aens``), where it scales with the load
    (``settings["dispatch_scale"] = "load_scale"``). ``dt``: integration step (default: the
    case's, ``choose_step``); ``t_on`` must be a multiple of it, so that the onset is a record
    point. ``window``: the :func:`voltage_window` method. The defaults are the training grid of
    :func:`dgenv.baselines.classifier.reference_datasets`. A run that stops
    inside the window (status not ok) is dropped and counted in ``settings["dropped"]``.
    """
    from ..scenarios import fault, system_for
    from ..sim.engine import Simulator

    t0 = time.perf_counter()
    gens = _gens_of(case, gen)
    lines = fault_lines(case) if lines is None else [tuple(ln) for ln in lines]
    if not lines or not all(len(ln) == 2 for ln in lines) or len(set(lines)) != len(lines):
        raise ValueError(f"lines: need distinct (a, b) pairs, got {lines!r}")
    try:
        lines = [(int(a), int(b)) for a, b in lines]
    except (TypeError, ValueError):
        raise ValueError(f"lines: bus ids must be integers, got {lines!r}") from None
    codes = tuple(codes)
    if not codes or any(isinstance(c, bool) or c not in FAULT_CODES for c in codes) or len(set(codes)) != len(codes):
        raise ValueError(f"codes: need distinct PST fault codes from {FAULT_CODES}, got {codes!r}")
    lo_l, hi_l = _range("load_range", load_range)
    if lo_l <= 0:
        raise ValueError(f"load_range: load scales must be > 0, got {load_range!r}")
    lo_c, hi_c = _range("clearing_range", clearing_range)
    if lo_c <= 0:
        raise ValueError(f"clearing_range: fault durations must be > 0 s, got {clearing_range!r}")
    lo_r, hi_r = _range("impedance_range", impedance_range)
    n_loads = _count("n_loads", n_loads)
    rng = np.random.default_rng(seed)
    if sampling == "grid":
        loads = np.linspace(lo_l, hi_l, n_loads)
        grid = [(c, r) for c in np.linspace(lo_c, hi_c, _count("n_clearings", n_clearings))
                for r in np.linspace(lo_r, hi_r, _count("n_impedances", n_impedances))]
    elif sampling == "random":
        n_var = _count("n_variations", n_variations)
        loads = np.sort(rng.uniform(lo_l, hi_l, n_loads))
    else:
        raise ValueError(f"sampling: must be 'grid' or 'random', got {sampling!r}")
    if not (isinstance(t_on, (int, float)) and np.isfinite(t_on) and t_on >= 0):
        raise ValueError(f"t_on: must be a finite time >= 0 s, got {t_on!r}")
    if window not in WINDOW_METHODS:
        raise ValueError(f"window: must be one of {WINDOW_METHODS}, got {window!r}")

    parts = {k: [] for k in ("X", "y_line", "y_code", "load_scale", "clearing", "r_fault")}
    dropped, step = 0, None
    # Without an infinite bus (aens) nothing else can take a load change: the DGs' dispatch
    # scales with the load (the ship's generators share it; above 1.17 x they exceed their rating).
    follow = not len(system_for(case).infinite_bus)
    bar = tqdm(loads, desc=f"classifier data {case}", unit="op", disable=not progress)
    for load in bar:
        system = system_for(case, float(load), float(load) if follow else 1.0)
        gidx = [list(map(str, system.gen_ids)).index(g) for g in gens]
        rows = []
        for k in range(len(lines)):
            for code in codes:
                if sampling == "grid":
                    pairs = grid
                else:
                    pairs = zip(rng.uniform(lo_c, hi_c, n_var), rng.uniform(lo_r, hi_r, n_var))
                rows += [(k, code, float(c), float(r)) for c, r in pairs]
        sim = Simulator(system, batch=len(rows), dt=dt, record="gens")
        step = sim.dt
        if abs(round(t_on / step) * step - t_on) > 1e-9:
            raise ValueError(f"t_on: {t_on} s must be a multiple of the record step dt = {step} s")
        for b, (k, code, c, r) in enumerate(rows):
            a, bb = lines[k]
            try:
                events = fault(a, bb, t_on, t_on + c, mode=mode, code=code, r=r).sim_events(system.net)
            except KeyError as exc:
                raise ValueError(f"lines: {a}-{bb} is not a line of {case} ({exc.args[0]})") from None
            sim.add_events(events, scenarios=[b])
        t_end = (np.ceil((t_on + WINDOW_S) / sim.dt - 1e-9) + 1) * sim.dt
        traj = sim.run(float(t_end))
        vt = np.moveaxis(traj.vt[:, :, gidx], 1, -1)            # (B, G, T)
        win = voltage_window(traj.t, vt, t_on, method=window)
        ok = (sim.status == 0) & np.all(np.isfinite(win), axis=(1, 2))
        dropped += int((~ok).sum())
        arr = np.array(rows, dtype=float)
        parts["X"].append(win[ok])
        parts["y_line"].append(arr[ok, 0].astype(int))
        parts["y_code"].append(arr[ok, 1].astype(int))
        parts["load_scale"].append(np.full(int(ok.sum()), float(load)))
        parts["clearing"].append(arr[ok, 2])
        parts["r_fault"].append(arr[ok, 3])
        bar.set_postfix(windows=sum(len(x) for x in parts["y_line"]))
    settings = {"case": case, "gens": gens, "lines": [list(ln) for ln in lines], "codes": list(codes),
                "sampling": sampling, "n_loads": n_loads, "seed": int(seed),
                "load_range": [lo_l, hi_l], "clearing_range": [lo_c, hi_c], "impedance_range": [lo_r, hi_r],
                "loads": [float(x) for x in loads], "t_on": float(t_on), "mode": mode, "dt": step, "window": window,
                "window_samples": WINDOW_SAMPLES, "window_s": WINDOW_S, "impedance": "fault resistance r, x = 0",
                "dispatch_scale": "load_scale" if follow else 1.0, "dropped": dropped,
                "generation_s": round(time.perf_counter() - t0, 3)}
    if sampling == "grid":
        settings.update(n_clearings=int(n_clearings), n_impedances=int(n_impedances))
    else:
        settings["n_variations"] = int(n_variations)
    return Dataset(np.concatenate(parts["X"]), np.concatenate(parts["y_line"]), np.concatenate(parts["y_code"]),
                   np.concatenate(parts["load_scale"]), np.concatenate(parts["clearing"]),
                   np.concatenate(parts["r_fault"]), np.array(lines), tuple(gens), settings)
