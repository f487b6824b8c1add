"""``dgenv headroom``: the best outcome the environment's own actions can reach, scenario by scenario.

A hindsight oracle: for every scenario of a set, knowing the disturbance in advance, a search over
open-loop action schedules finds the lowest episode cost (:mod:`dgenv.envs.cost`) the discrete
action set of the environment can reach. It is the upper anchor (100) of the normalised score
(:mod:`dgenv.score`) and tells whether a task's decisions can matter at all.

**Schedules.** Per DG: a setting of its settings table for each of :data:`SEGMENTS` (s after the
disturbance onset: 0-40 ms, 40-100 ms, 100-200 ms, 200-400 ms, 0.4-0.7 s, 0.7-1 s; the case's
own setting before the onset, the last segment's after 1 s), and a trip time: never, or
``onset + x`` with ``x`` in [0, 1] s on the control-interval grid. That covers what the first
second after a fault can use: stabiliser settings switched as the swing develops, and when to
give a DG up.

**Search.** Every candidate is an episode of the environment (its episode core, same rules,
verdicts and cost) in one batched simulator call per control interval, the swarm's particles
side by side. First a seeded population: the case's settings held (fixed PSS), every constant
setting, and every non-empty set of DGs tripped together at every 40 ms of the first second after
the onset and at the fault's clearing (the others riding through with the case's setting): a
trip is the decision that carries most of the feeders' headroom, and its timing matters (a trip
while the rotor runs above 61.8 Hz is permitted by IEEE 1547-2018 Category III, one a few
intervals earlier is not). Then a particle swarm (:func:`dgenv.baselines.pso.pso`'s update rule: inertia 0.7,
cognitive and social weights 1.5) over the continuous encoding (a setting index ``floor(u)`` per
segment, a trip time where the trip gene is positive), seeded with the best of that population.
The best schedule found is the oracle; it is never worse than fixed PSS, which is in the seeds.

**Outputs** (``--out DIR``): ``headroom.json`` (``format: dgenv-headroom``, schema 1): per
policy (``fixed-pss``, ``no-pss``, ``oracle``) ``secure_share``, ``stable_share`` and
``cost_mean`` with 95 % intervals; ``headroom_secure_share``, ``headroom_stable_share`` (the
oracle's share minus fixed PSS's) and ``headroom_cost`` (1 - the oracle's mean cost / fixed PSS's),
with intervals from a bootstrap over scenario families; which lever carries the headroom (the
share of the cost gained in scenarios whose best schedule trips a DG, and in those where settings
alone do it); and every episode row with the oracle's schedule. ``headroom.md`` and
``headroom.png`` show the same numbers. ``dgenv benchmark --headroom DIR/headroom.json`` uses it;
the shipped results of the standard tasks and sets are ``dgenv/data/headroom/<env>__<set>.json``
(the same file, written by the command's defaults), which the benchmark uses when no file is given.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

FORMAT, SCHEMA = "dgenv-headroom", 1
SEGMENTS = (0.0, 0.04, 0.1, 0.2, 0.4, 0.7, 1.0)       # s after the onset; the schedule's segment edges
TRIP_WINDOW = 1.0                                      # s after the onset in which a trip may be placed
TRIP_GRID = tuple(np.round(np.arange(0.0, TRIP_WINDOW + 1e-9, 0.04), 2))   # seeded trip times after the onset, s
INERTIA, C_COGNITIVE, C_SOCIAL = 0.7, 1.5, 1.5
POLICIES = ("fixed-pss", "no-pss", "oracle")


def shipped_path(env_name: str, set_name: str) -> Path:
    """The shipped headroom file of a task and set: ``dgenv/data/headroom/<env>__<set>.json``."""
    from .envs import info_for

    return Path(__file__).parent / "data" / "headroom" / f"{info_for(env_name).name}__{set_name}.json"


# ---------------------------------------------------------------- schedules
class Schedules:
    """Decoded schedules of a batch: ``setting[p, a, s]`` (setting index per segment) and
    ``trip[p, a]`` (trip time after the onset, s; ``inf``: never)."""

    def __init__(self, setting: np.ndarray, trip: np.ndarray):
        self.setting, self.trip = np.asarray(setting, dtype=np.int64), np.asarray(trip, dtype=float)

    def __len__(self):
        return self.setting.shape[0]

    def row(self, p: int) -> dict:
        """One schedule as JSON-friendly lists (settings per segment, trip time or None)."""
        return {"settings": self.setting[p].tolist(),
                "trip_s": [None if not np.isfinite(t) else round(float(t), 4) for t in self.trip[p]]}


def decode(x: np.ndarray, K: int, A: int, interval: float) -> Schedules:
    """Schedules of encodings ``x`` (``(P, A * (S + 1))``: per DG ``S`` setting genes in
    ``[0, K)`` and one trip gene in ``[-1, 1]``)."""
    S = len(SEGMENTS) - 1
    x = np.asarray(x, dtype=float).reshape(len(x), A, S + 1)
    setting = np.clip(np.floor(x[:, :, :S]), 0, K - 1).astype(np.int64)
    gene = x[:, :, S]
    trip = np.where(gene > 0, np.round(np.clip(gene, 0, 1) * TRIP_WINDOW / interval) * interval, np.inf)
    return Schedules(setting, trip)


def encode(s: Schedules, K: int) -> np.ndarray:
    """The inverse of :func:`decode` (setting genes at the middle of their cell)."""
    P, A, S = s.setting.shape
    x = np.empty((P, A, S + 1))
    x[:, :, :S] = s.setting + 0.5
    x[:, :, S] = np.where(np.isfinite(s.trip), np.clip(s.trip / TRIP_WINDOW, 1e-3, 1.0), -0.5)
    return x.reshape(P, A * (S + 1))


def seed_schedules(K: int, A: int, case_setting: int, clear_s: float, interval: float = 0.02) -> Schedules:
    """The seeded population (module docstring): fixed PSS first, then every constant setting,
    then every non-empty set of DGs tripped together at each time of :data:`TRIP_GRID` after the
    onset (and at the clearing), the others keeping the case's setting."""
    S = len(SEGMENTS) - 1
    settings, trips = [], []

    def add(k, trip):
        settings.append(np.full((A, S), k))
        trips.append(np.array(trip, dtype=float))

    never = [np.inf] * A
    add(case_setting, never)
    for k in range(K):
        if k != case_setting:
            add(k, never)
    times = sorted({round(float(t) / interval) * interval for t in (*TRIP_GRID, clear_s)})
    for mask in range(1, 2 ** A):
        for t in times:
            add(case_setting, [t if mask >> a & 1 else np.inf for a in range(A)])
    return Schedules(np.stack(settings), np.stack(trips))


# ---------------------------------------------------------------- evaluation
class Evaluator:
    """Episodes of one scenario under a batch of schedules, on one batched episode core."""

    def __init__(self, case: str, batch: int, **options):
        from .envs.core import EpisodeCore
        from .envs.dg_parallel import make_config
        from .score import CostTracker

        opts = {"agent_death": False, **options}
        self.cfg = make_config(case, None, **opts)
        if self.cfg.action_mode != "discrete":
            raise ValueError("headroom: the search needs action_mode='discrete'")
        self.core = EpisodeCore(self.cfg, batch)
        self.tracker = CostTracker(self.core)
        self.batch = batch
        self.K, self.A = self.core.K, self.core.A

    def run(self, scenario, sched: Schedules) -> list:
        """Episode rows (the benchmark's fields, ``policy`` left out) of ``scenario`` under every
        schedule of ``sched`` (at most ``batch`` of them)."""
        from .scenario_sets.sampling import family_key

        core, cfg, T = self.core, self.cfg, self.cfg.control_interval
        P = len(sched)
        if P > self.batch:
            raise ValueError(f"headroom: {P} schedules for a batch of {self.batch}")
        slots = np.arange(P)
        core.reset_slots(slots, [scenario] * P)
        self.tracker.start(slots)
        t_on = scenario.t_disturbance if scenario.t_disturbance is not None else 0.0
        edges = t_on + np.asarray(SEGMENTS)
        trip_step = np.where(np.isfinite(sched.trip), np.round((t_on + sched.trip) / T), -1).astype(np.int64)
        k0 = cfg.initial_setting
        reward = np.zeros(P)
        act = np.zeros((self.batch, self.A), dtype=np.int64)
        for step in range(cfg.n_steps):
            idx = slots[~core.done[slots]]
            if not idx.size:
                break
            t = step * T
            seg = int(np.searchsorted(edges, t + 1e-9, side="right")) - 1
            want = np.full((P, self.A), k0) if seg < 0 else sched.setting[:, :, min(seg, len(SEGMENTS) - 2)]
            act[:P] = np.where(want != core.setting[:P], want + 1, 0)
            act[:P] = np.where(trip_step == step, self.K + 1, act[:P])
            legal = np.take_along_axis(core.mask[:P], act[:P, :, None], axis=2)[:, :, 0] != 0
            act[:P] = np.where(legal, act[:P], 0)
            res = core.step(idx, act)
            reward[idx] += res.rewards[idx].sum(axis=1)
            self.tracker.after_step(idx)
        rows = []
        fam = family_key(scenario)
        for p in range(P):
            c = self.tracker.terms(p)
            verdict = str(core.verdict[p])
            online = int(core.connected[p].sum())
            rows.append({"scenario": scenario.id, "family": fam, "verdict": verdict, "stable": verdict == "stable",
                         "secure": verdict == "stable" and online == self.A,
                         "j_lca": float(core.j_lca[p].sum()), "online": online, "n_dgs": self.A,
                         "les": int(core.les[p].sum()), "ens_kwh": c["e_gen_kwh"], "steps": int(core.steps[p]),
                         "t_end": float(core.steps[p] * T), "decision_ms": 0.0, "v_min_pu": float("nan"),
                         "reward": float(reward[p]), **{k: c[k] for k in ("cost", "e_gen_kwh", "e_ns_kwh", "trips",
                                                                          "rt_trips", "worst_kwh")},
                         "schedule": sched.row(p)})
        return rows


def search(ev: Evaluator, scenario, particles: int, generations: int, seed: int = 0) -> tuple:
    """``(fixed row, no-pss row, oracle row)`` of ``scenario`` (module docstring)."""
    K, A = ev.K, ev.A
    k0 = ev.cfg.initial_setting
    clear = _clearing_after_onset(scenario)
    seeds = seed_schedules(K, A, k0, clear, ev.cfg.control_interval)
    rows = []
    for lo in range(0, len(seeds), ev.batch):
        part = Schedules(seeds.setting[lo:lo + ev.batch], seeds.trip[lo:lo + ev.batch])
        rows += ev.run(scenario, part)
    fixed = rows[0]
    no_pss = next(r for r in rows if all(t is None for t in r["schedule"]["trip_s"])
                  and all(v == 0 for s in r["schedule"]["settings"] for v in s))
    best = min(rows, key=_key)
    if generations > 0 and particles > 0:
        best = min(best, _swarm(ev, scenario, encode(seeds, K), rows, particles, generations, seed), key=_key)
    return fixed, no_pss, best


def _key(row):
    return (row["cost"], -row["secure"])


def _swarm(ev, scenario, seed_x, seed_rows, particles, generations, seed):
    """Particle swarm over the schedule encoding, started from the seeds' best."""
    K, A = ev.K, ev.A
    rng = np.random.default_rng(seed)
    S = len(SEGMENTS) - 1
    lo = np.tile(np.r_[np.zeros(S), -1.0], A)
    hi = np.tile(np.r_[np.full(S, K - 1e-6), 1.0], A)
    order = np.argsort([r["cost"] for r in seed_rows])
    x = lo + rng.random((particles, lo.size)) * (hi - lo)
    take = order[:max(1, particles // 4)]
    x[:len(take)] = seed_x[take] + rng.normal(0, 0.1, (len(take), lo.size)) * (hi - lo)
    x = np.clip(x, lo, hi)
    v = np.zeros_like(x)
    pbest, pcost = x.copy(), np.full(particles, np.inf)
    gbest, gcost, grow = seed_x[order[0]].copy(), seed_rows[order[0]]["cost"], seed_rows[order[0]]
    for _ in range(generations):
        rows = []
        for a in range(0, particles, ev.batch):
            rows += ev.run(scenario, decode(x[a:a + ev.batch], K, A, ev.cfg.control_interval))
        cost = np.array([r["cost"] for r in rows])
        better = cost < pcost
        pbest[better], pcost[better] = x[better], cost[better]
        i = int(np.argmin(cost))
        if cost[i] < gcost:
            gbest, gcost, grow = x[i].copy(), cost[i], rows[i]
        r1, r2 = rng.random(x.shape), rng.random(x.shape)
        v = INERTIA * v + C_COGNITIVE * r1 * (pbest - x) + C_SOCIAL * r2 * (gbest - x)
        x = np.clip(x + v, lo, hi)
    return grow


def _clearing_after_onset(scenario) -> float:
    """Time from the onset to the first disturbance's end (s; 0 when it has none)."""
    d = scenario.disturbances[0]
    t_off = getattr(d, "t_off", None)
    return float(max(0.0, t_off - d.t_on)) if t_off is not None else 0.0


# ---------------------------------------------------------------- the study
def run_headroom(env_name: str, scenarios: str = "test", out_dir=None, n: int = None, particles: int = 24,
                 generations: int = 6, seed: int = 0, progress: bool = True) -> dict:
    """The oracle search on every scenario of set ``scenarios`` (``n``: the first ``n``) of
    ``env_name``'s case; writes ``out_dir`` (module docstring). Returns the ``headroom.json``
    object. ``ValueError`` names a bad argument."""
    from .envs import info_for
    from .scenarios import get_set

    for name, value, low in (("particles", particles, 0), ("generations", generations, 0), ("n", n, 1)):
        if value is None and name == "n":
            continue
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise ValueError(f"{name}: must be an integer >= {low}, got {value!r}")
    case = info_for(env_name).case
    scns = list(get_set(scenarios, case))[:n]
    ev = Evaluator(case, batch=max(particles, 8))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(scns), desc=f"headroom {case}", unit="scenario")
    by = {p: [] for p in POLICIES}
    try:
        for i, s in enumerate(scns):
            for name, row in zip(POLICIES, search(ev, s, particles, generations, seed + i)):
                by[name].append({**row, "policy": name, "index": i})
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    result = summarise_headroom(env_name, case, scenarios, by, seed, {"particles": particles,
                                                                     "generations": generations})
    if out_dir is not None:
        write_outputs(result, Path(out_dir))
    return result


def summarise_headroom(env_name, case, set_name, by: dict, seed: int, search_opts: dict) -> dict:
    """The ``headroom.json`` object from the episode rows of each policy."""
    from .score import family_bootstrap, interval, share

    fam = [r["family"] for r in by["fixed-pss"]]
    pol = {}
    for name, rows in by.items():
        pol[name] = {"secure_share": share([r["secure"] for r in rows]),
                     "stable_share": share([r["stable"] for r in rows]),
                     "cost_mean": interval(family_bootstrap(np.mean, [[r["cost"] for r in rows]], fam, seed))}
    f, o = by["fixed-pss"], by["oracle"]
    cf, co = np.array([r["cost"] for r in f]), np.array([r["cost"] for r in o])
    sec = [np.array([r["secure"] for r in x], dtype=float) for x in (f, o)]
    stb = [np.array([r["stable"] for r in x], dtype=float) for x in (f, o)]
    trips = np.array([any(t is not None for t in r["schedule"]["trip_s"]) for r in o])
    gain = cf - co
    total = float(gain.sum())
    levers = {"trip_share_of_gain": float(gain[trips].sum() / total) if total > 0 else 0.0,
              "settings_share_of_gain": float(gain[~trips].sum() / total) if total > 0 else 0.0,
              "scenarios_improved": int((gain > 1e-9).sum()), "scenarios_improved_by_trip": int(((gain > 1e-9)
                                                                                                  & trips).sum())}
    return {"format": FORMAT, "schema_version": SCHEMA, "env": env_name, "case": case, "scenarios": set_name,
            "n": len(f), "seed": seed, "search": {**search_opts, "segments_s": list(SEGMENTS),
                                                         "trip_window_s": TRIP_WINDOW},
            "policies": pol,
            "headroom_secure_share": interval(family_bootstrap(lambda a, b: b.mean() - a.mean(), sec, fam, seed)),
            "headroom_stable_share": interval(family_bootstrap(lambda a, b: b.mean() - a.mean(), stb, fam, seed)),
            "headroom_cost": interval(family_bootstrap(lambda a, b: 1.0 - b.mean() / a.mean() if a.mean() > 0 else 0.0,
                                                       [cf, co], fam, seed)),
            "levers": levers,
            "episodes": [r for name in POLICIES for r in by[name]]}


def headroom_table(res: dict) -> str:
    """Markdown table of the three policies and the headroom."""
    def iv(d, fmt):
        return f"{d['value']:{fmt}} [{d['lo']:{fmt}}, {d['hi']:{fmt}}]"

    lines = ["| policy | secure share [95 % CI] | stable share [95 % CI] | cost mean, kWh-eq. [95 % CI] |",
             "| --- | --- | --- | --- |"]
    for name, d in res["policies"].items():
        lines.append(f"| {name} | {iv(d['secure_share'], '.3f')} | {iv(d['stable_share'], '.3f')} | "
                     f"{iv(d['cost_mean'], '.4f')} |")
    lv = res["levers"]
    lines += ["", f"Headroom (oracle - fixed PSS): secure share {iv(res['headroom_secure_share'], '+.3f')}, "
                  f"stable share {iv(res['headroom_stable_share'], '+.3f')}, cost {iv(res['headroom_cost'], '.1%')} "
                  f"lower. Scenarios improved: {lv['scenarios_improved']} of {res['n']}, "
                  f"{lv['scenarios_improved_by_trip']} of them by a trip; share of the cost gained by trips "
                  f"{lv['trip_share_of_gain']:.1%}, by settings alone {lv['settings_share_of_gain']:.1%}."]
    return "\n".join(lines) + "\n"


def write_outputs(res: dict, out: Path) -> dict:
    """``headroom.json``, ``headroom.md`` and ``headroom.png`` in ``out`` (atomically)."""
    from .atomic import write_text_atomic

    if out.exists() and not out.is_dir():
        raise ValueError(f"out: {out} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "headroom.json", json.dumps(res, separators=(",", ":"), default=_json_default) + "\n")
    md = (f"# Headroom: {res['env']} on the `{res['scenarios']}` set\n\n{res['n']} scenarios; oracle: "
          f"seeded schedules + a {res['search']['particles']} x {res['search']['generations']} particle swarm per "
          f"scenario over per-DG settings in {len(SEGMENTS) - 1} segments of the first second after the onset and "
          f"a trip time (`dgenv/headroom.py`). Intervals: bootstrap over scenario families.\n\n"
          + headroom_table(res) + "\n![headroom](headroom.png)\n")
    write_text_atomic(out / "headroom.md", md)
    _plot(res, out / "headroom.png")
    return {"headroom.json": str(out / "headroom.json"), "headroom.md": str(out / "headroom.md"),
            "headroom.png": str(out / "headroom.png")}


def _json_default(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.bool_):
        return bool(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def _plot(res: dict, path: Path) -> None:
    import os

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(res["policies"])
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.8))
    for ax, key, label in zip(axes, ("secure_share", "stable_share", "cost_mean"),
                              ("secure share", "stable share", "mean cost, kWh-eq.")):
        d = [res["policies"][n][key] for n in names]
        m = np.array([x["value"] for x in d])
        err = np.array([[x["value"] - x["lo"] for x in d], [x["hi"] - x["value"] for x in d]])
        ax.bar(names, m, yerr=np.maximum(err, 0), capsize=4, color=["tab:gray", "tab:orange", "tab:green"])
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"{res['case']}, {res['scenarios']}: headroom (bars: 95 % intervals)")
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def add_cli(sub) -> None:
    """Register ``dgenv headroom ENV --scenarios SET --out DIR [--n N] [--particles P] [--generations G]``."""
    p = sub.add_parser("headroom", help="hindsight oracle per scenario: the best the action set can reach")
    p.add_argument("env", help="environment: case, module (ieee37_3mt_v0) or Gymnasium id")
    p.add_argument("--scenarios", default="test", help="frozen scenario set (default: test)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--n", type=int, default=None, help="only the first N scenarios of the set")
    p.add_argument("--particles", type=int, default=24, help="swarm size per scenario (default 24; 0: seeds only)")
    p.add_argument("--generations", type=int, default=6, help="swarm generations per scenario (default 6)")
    p.add_argument("--seed", type=int, default=0, help="seed of the swarm and the bootstrap")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_headroom)


def cmd_headroom(args) -> int:
    res = run_headroom(args.env, args.scenarios, args.out, args.n, args.particles, args.generations, args.seed,
                       not args.quiet)
    print(headroom_table(res), end="")
    print(f"wrote {Path(args.out) / 'headroom.json'}")
    return 0
