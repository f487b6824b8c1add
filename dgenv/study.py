"""``dgenv study``: a multi-seed study of learned policies, reported as the MARL field reports
(rliable's interval estimates; ``docs/study.md``).

``dgenv study ENV --algos A,B --seeds 5 --steps N --out DIR`` trains every (algorithm, seed) pair
with its trainer (:data:`ALGOS`; a subprocess ``python -m train.<module> --env ENV --seed S
--steps N --out DIR/runs/<algo>/seed<S> ...``, its output in that folder's ``train.log``),
evaluates its val-best checkpoint with :func:`dgenv.policy_benchmark.run_benchmark` on each frozen set
of ``--sets`` (the shipped headroom oracle is the score's 100, fixed PSS its 0), runs the
references ``fixed-pss`` and ``mas`` once per set, and writes the statistics of
:mod:`dgenv.study_stats` (IQM of the normalised score, secure share, probability of improvement
over fixed PSS and over the MAS, each with a 95 % stratified-bootstrap interval; performance
profiles; learning curves on ``val``).

Outputs in ``--out`` (every file written atomically):

- ``study.json``: the study's task and budget (``format: dgenv-study``, schema 1); a rerun into
  the same folder must ask for the same task, steps, ``--eval-n``, ``--eval-every``, ``--n`` and
  ``--trainer-args``;
- ``runs/<algo>/seed<k>/``: the trainer's folder, plus ``train.log``, ``bench_<set>/`` (the
  pair's benchmark), ``study_eval_<set>.csv`` (its episodes) and ``study_done.json``, the
  completion marker, written last: a pair with a marker is skipped on a rerun, a folder without
  one (an interrupted or failed pair) is removed and the pair trained again from scratch;
- ``references/<set>/``: the benchmark of ``fixed-pss`` and ``mas`` (``done.json`` last);
- ``per_seed_<set>.csv``: one row per (algorithm, seed, scenario), the references with an empty
  seed: score, cost, secure, stable, verdict;
- ``runs.csv``: one row per pair: status, checkpoint evaluated, training wall time, agent-steps/s;
- ``summary.json`` (``format: dgenv-study-summary``, schema 1), ``report.md``,
  ``learning_curves.png`` and ``performance_profile_<set>.png``.

Checkpoints: a trainer chooses its best checkpoint on the ``val`` set (``best_model.*``); the
study evaluates that one, and the final checkpoint (``model.*``) with a note when there is no
best one. No decision looks at ``test`` or ``test-ood``.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import shlex
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .atomic import write_csv_atomic

FORMAT, SCHEMA = "dgenv-study", 1
SUMMARY_FORMAT, SUMMARY_SCHEMA = "dgenv-study-summary", 1
RUN_FORMAT, RUN_SCHEMA = "dgenv-study-run", 1
DONE = "study_done.json"
REFERENCES = ("fixed-pss", "mas")
DEFAULT_SETS = "test,test-ood"
DEFAULT_SEEDS = 5
DEFAULT_STEPS = 200_000
DEFAULT_EVAL_N = 20
EVALS_PER_RUN = 10          # val evaluations per training run when --eval-every is not given
TAUS = tuple(range(-100, 101, 5))        # performance-profile thresholds, normalised score
PAIR_FIELDS = ("algo", "seed", "scenario", "index", "family", "score", "cost", "secure", "stable", "verdict")
RUN_FIELDS = ("algo", "seed", "status", "checkpoint", "train_wall_s", "eval_wall_s", "agent_steps_per_s", "note")
HELP = "train and evaluate algorithms over seeds; rliable statistics, report and plots"


@dataclass(frozen=True)
class Algo:
    """One algorithm of the study: its trainer ``module`` (run as ``python -m module``) and the
    ``args`` added to the common ones, the benchmark's learned-policy ``prefix``
    (:data:`dgenv.policies.registry.LEARNED_LOADERS`), the val-best and final checkpoint names in the
    trainer's folder (files or folders), the task ``versions`` the trainer supports (None: any)
    and the packages it ``requires`` beyond dgenv's own (imported only when it runs)."""

    module: str
    args: tuple
    prefix: str
    best: str
    final: str
    versions: tuple = None
    requires: tuple = ()


ALGOS = {
    "ippo": Algo("train.ppo_batched", ("--algo", "ippo"), "native:", "best_model.pt", "model.pt"),
    "mappo": Algo("train.ppo_batched", ("--algo", "mappo"), "native:", "best_model.pt", "model.pt"),
    "maskable-ppo": Algo("train.ppo_maskable", (), "maskable:", "best_model.zip", "model.zip",
                         requires=("sb3_contrib",)),
    "sb3-ppo": Algo("train.ppo_shared", (), "ppo:", "best_model.zip", "model.zip", versions=(0,)),
    "rllib-ippo": Algo("train.rllib", ("--algo", "ippo"), "rllib:", "best", "final", requires=("ray",)),
    "rllib-mappo": Algo("train.rllib", ("--algo", "mappo"), "rllib:", "best", "final", requires=("ray",)),
}
"""Algorithm name -> :class:`Algo`. Every trainer takes ``--env --seed --steps --out --eval-n
--eval-every --quiet`` and writes ``eval.csv`` with the columns of
:data:`dgenv.policies.learned.evaluation.EVAL_FIELDS` and ``policy.json``. ``sb3-ppo``
(``train.ppo_shared``) trains the v0 tasks' shared discrete policy only."""


# ---------------------------------------------------------------- input checks
def _positive(name: str, value, allow_none: bool = False):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name}: must be a positive integer, got {value!r}")
    return value


def trainer_python(algo: Algo) -> str:
    """The Python that runs ``algo``'s trainer: for RLlib (which pins gymnasium 1.2.2 and has its
    own environment, ``scripts/setup.sh rllib``) ``DGENV_RLLIB_PYTHON`` or the repository's
    ``.venv-rllib`` when there is one; otherwise this Python."""
    if "ray" in algo.requires:
        own = os.environ.get("DGENV_RLLIB_PYTHON") or str(Path(_repo_root()) / ".venv-rllib" / "bin" / "python")
        if Path(own).is_file():
            return own
    return sys.executable


def trainer_problem(algo: Algo):
    """None when ``algo``'s trainer module can be imported and the packages it requires are
    installed (in :func:`trainer_python`'s environment), else why not (one line)."""
    python = trainer_python(algo)
    if python != sys.executable:
        probe = subprocess.run([python, "-c", f"import {algo.module}, " + ", ".join(algo.requires)],
                               capture_output=True, text=True, timeout=300,
                               env={**os.environ, "PYTHONPATH": _repo_root()})
        if probe.returncode:
            last = (probe.stderr.strip().splitlines() or [""])[-1]
            return f"{python} cannot import {algo.module} ({last})"
        return None
    try:
        importlib.import_module(algo.module)
    except Exception as exc:             # ImportError, or the module's own import-time failure
        return f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    missing = [m for m in algo.requires if importlib.util.find_spec(m) is None]
    if missing:
        if "ray" in missing:
            return (f"it needs {', '.join(missing)}, which is not installed (scripts/setup.sh rllib makes "
                    f".venv-rllib, or set DGENV_RLLIB_PYTHON to a Python with 'dgenv[rllib]')")
        return f"it needs {', '.join(missing)}, which is not installed (pip install 'dgenv[marl]')"
    return None


def parse_algos(spec: str, version: int) -> tuple:
    """``(names, skipped)`` of ``--algos``: a comma-separated list of :data:`ALGOS` names, or
    ``all``: every algorithm whose trainer imports and supports the task's ``version``
    (``skipped``: ``{name: why}`` of the others). ``ValueError`` names an unknown algorithm, one
    whose trainer does not import or does not train this task version, a repeated name, and an
    empty list."""
    skipped = {}
    if spec.strip() == "all":
        names = []
        for name, algo in ALGOS.items():
            why = None if algo.versions is None or version in algo.versions else \
                f"trains only v{', v'.join(map(str, algo.versions))} tasks"
            why = why or trainer_problem(algo)
            if why:
                skipped[name] = why
            else:
                names.append(name)
        if not names:
            raise ValueError(f"algos: no algorithm can run here ({'; '.join(f'{k}: {v}' for k, v in skipped.items())})")
        return names, skipped
    names = [a.strip() for a in spec.split(",") if a.strip()]
    if not names:
        raise ValueError("algos: at least one algorithm is needed")
    for name in names:
        if name not in ALGOS:
            raise ValueError(f"algos: unknown algorithm {name!r}; known: {', '.join(ALGOS)}, or all")
    if len(set(names)) != len(names):
        raise ValueError(f"algos: {', '.join(names)} names an algorithm twice")
    for name in names:
        algo = ALGOS[name]
        if algo.versions is not None and version not in algo.versions:
            raise ValueError(f"algos: {name} ({algo.module}) trains only v{', v'.join(map(str, algo.versions))} "
                             f"tasks; this task is v{version}")
        why = trainer_problem(algo)
        if why:
            raise ValueError(f"algos: {name}: its trainer {algo.module} cannot run here ({why})")
    return names, skipped


def parse_sets(spec: str, env_name: str) -> list:
    """The frozen sets of ``--sets``; each needs a shipped headroom file of the task (the score's
    100). ``ValueError`` names an unknown set or one without such a file."""
    from .headroom import shipped_path
    from .scenario_sets import SET_NAMES

    sets = [s.strip() for s in spec.split(",") if s.strip()]
    if not sets:
        raise ValueError("sets: at least one frozen set is needed")
    for s in sets:
        if s not in SET_NAMES:
            raise ValueError(f"sets: unknown set {s!r}; known: {', '.join(SET_NAMES)}")
        path = shipped_path(env_name, s)
        if path is None or not Path(path).is_file():
            raise ValueError(f"sets: {s}: no shipped headroom file for {env_name} (the score's oracle; "
                             f"write one with dgenv headroom)")
    if len(set(sets)) != len(sets):
        raise ValueError(f"sets: {spec!r} names a set twice")
    return sets


# ---------------------------------------------------------------- small helpers
def _write_json(path: Path, data: dict) -> None:
    from .atomic import write_text_atomic

    write_text_atomic(path, json.dumps(data, indent=1, default=str) + "\n")


def _read_csv(path: Path) -> list:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _read_json(path: Path):
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _flag(text) -> float:
    return 1.0 if str(text).strip().lower() in ("true", "1", "1.0") else 0.0


def _say(quiet: bool, text: str) -> None:
    if not quiet:
        from tqdm.auto import tqdm

        tqdm.write(text, file=sys.stderr)


def _repo_root() -> str:
    """The checkout that holds the trainers, ``train/`` (their working ``PYTHONPATH``): the
    trainers are scripts of the repository, not part of the installed package."""
    root = Path(__file__).resolve().parents[1]
    if not (root / "train" / "__init__.py").is_file():
        raise ValueError(f"study: the training scripts are not there ({root / 'train'}); run it from a checkout "
                         f"of the repository (pip install -e .)")
    return str(root)


# ---------------------------------------------------------------- one pair
def run_dir(out: Path, algo: str, seed: int) -> Path:
    """``out/runs/<algo>/seed<seed>``: the trainer's folder of one pair."""
    return Path(out) / "runs" / algo / f"seed{seed}"


def trainer_command(algo: str, env_name: str, seed: int, steps: int, folder: Path, eval_n: int,
                    eval_every: int, extra=()) -> list:
    """The trainer's command line of one pair (:func:`trainer_python` ``-m module ...``): the common
    arguments, the algorithm's own (:data:`ALGOS`), then ``extra`` (``--trainer-args``)."""
    a = ALGOS[algo]
    return [trainer_python(a), "-m", a.module, "--env", env_name, "--seed", str(seed), "--steps", str(steps),
            "--out", str(folder), "--eval-n", str(eval_n), "--eval-every", str(eval_every), "--quiet", *a.args,
            *extra]


def _train(cmd: list, folder: Path) -> tuple:
    """Run the trainer ``cmd`` with its output in ``folder/train.log``; ``(returncode, wall s)``.
    On Ctrl-C the trainer is stopped before the interrupt goes on."""
    folder.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([_repo_root()] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    t0 = time.time()
    with open(folder / "train.log", "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        try:
            rc = proc.wait()
        except BaseException:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            raise
    return rc, time.time() - t0


def _log_tail(folder: Path) -> str:
    try:
        lines = [ln for ln in (folder / "train.log").read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return lines[-1].strip() if lines else ""


def agent_steps_per_s(folder: Path):
    """Training throughput of a run, agent-steps per second of training wall time: the
    trainer's ``policy.json`` ``agent_steps_per_s`` when it records one, else its agent-steps
    (``agent_steps``, or ``num_timesteps`` for a shared policy) over ``train_wall_s``, else the
    last row of ``eval.csv`` (``agent_steps`` over ``wall_s``, evaluation time included); None
    when none of these is there."""
    meta = _read_json(folder / "policy.json") or {}
    if isinstance(meta.get("agent_steps_per_s"), (int, float)):
        return float(meta["agent_steps_per_s"])
    steps = meta.get("agent_steps")
    if steps is None and meta.get("kind", "shared") == "shared":
        steps = meta.get("num_timesteps")
    wall = meta.get("train_wall_s")
    if isinstance(steps, (int, float)) and isinstance(wall, (int, float)) and wall > 0:
        return float(steps) / float(wall)
    path = folder / "eval.csv"
    if path.is_file():
        rows = _read_csv(path)
        if rows and rows[-1].get("agent_steps") and float(rows[-1].get("wall_s") or 0) > 0:
            return float(rows[-1]["agent_steps"]) / float(rows[-1]["wall_s"])
    return None


def checkpoint(algo: str, folder: Path) -> tuple:
    """``(path, which, note)`` of the checkpoint a pair is evaluated with: the trainer's val-best
    (``which`` "best"), else its final one with a note, else ``(None, None, why)``."""
    a = ALGOS[algo]
    if (folder / a.best).exists():
        return folder / a.best, "best", ""
    if (folder / a.final).exists():
        return folder / a.final, "final", f"no {a.best}: the final checkpoint {a.final} is evaluated"
    return None, None, f"neither {a.best} nor {a.final} in {folder}"


def evaluate_pair(env_name: str, algo: str, seed: int, ckpt: Path, folder: Path, set_name: str, n) -> list:
    """The pair's episodes on ``set_name`` (``run_benchmark`` into ``folder/bench_<set>``, with the
    anchor's episodes from the study's reference run when there is one: ``fixed-pss`` is
    deterministic, so it runs once per set), written to ``folder/study_eval_<set>.csv``; returns
    the rows (:data:`PAIR_FIELDS`)."""
    from .policy_benchmark import run_benchmark

    name = f"{ALGOS[algo].prefix}{ckpt}"
    anchor = reference_rows(folder.parents[2], set_name, n)
    res = run_benchmark(env_name, name, set_name, folder / f"bench_{set_name}", n=n, seed=0, progress=False,
                        known={"fixed-pss": anchor} if anchor else None)
    rows = [{**r, "algo": algo, "seed": seed} for r in res["episodes"] if r["policy"] == name]
    write_csv_atomic(folder / f"study_eval_{set_name}.csv", PAIR_FIELDS, rows)
    return rows


def run_pair(env_name: str, algo: str, seed: int, steps: int, out: Path, sets: list, n, eval_n: int,
             eval_every: int, quiet: bool = True, extra=()) -> dict:
    """Train and evaluate one pair unless its marker says it is done (then only the sets it
    lacks are evaluated). Returns the marker's content, or ``{"status": "failed", ...}``; Ctrl-C
    propagates (the folder has no marker, so a rerun starts the pair again)."""
    folder = run_dir(out, algo, seed)
    marker = folder / DONE
    done = _read_json(marker) if marker.is_file() else None
    if done is not None and done.get("format") == RUN_FORMAT:
        missing = [s for s in sets if s not in done.get("sets", [])]
        if not missing:
            return {**done, "status": "skipped"}
        t0 = time.time()
        for s in missing:
            evaluate_pair(env_name, algo, seed, folder / done["checkpoint_file"], folder, s, n)
        done = {**done, "sets": list(done["sets"]) + missing,
                "eval_wall_s": round(done.get("eval_wall_s", 0.0) + time.time() - t0, 1)}
        _write_json(marker, done)
        return {**done, "status": "evaluated"}
    if folder.exists():
        _say(quiet, f"{algo} seed {seed}: an unfinished run is there (interrupted or failed); it is removed and "
                    f"trained again from scratch in a fresh folder")
        shutil.rmtree(folder)
    cmd = trainer_command(algo, env_name, seed, steps, folder, eval_n, eval_every, extra)
    rc, train_s = _train(cmd, folder)
    fail = {"algo": algo, "seed": seed, "status": "failed"}
    if rc != 0:
        return {**fail, "stage": "train",
                "note": f"trainer exited {rc}: {_log_tail(folder)} (see {folder / 'train.log'})"}
    ckpt, which, note = checkpoint(algo, folder)
    if ckpt is None:
        return {**fail, "stage": "checkpoint", "note": note}
    t0 = time.time()
    try:
        for s in sets:
            evaluate_pair(env_name, algo, seed, ckpt, folder, s, n)
    except (ValueError, KeyError, OSError) as exc:
        return {**fail, "stage": "evaluate", "note": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}
    done = {"format": RUN_FORMAT, "schema_version": RUN_SCHEMA, "algo": algo, "seed": seed, "env": env_name,
            "steps": steps, "command": shlex.join(["python"] + cmd[1:]), "checkpoint": which,
            "checkpoint_file": ckpt.name,
            "note": note, "train_wall_s": round(train_s, 1), "eval_wall_s": round(time.time() - t0, 1),
            "agent_steps_per_s": agent_steps_per_s(folder), "sets": list(sets), "n": n}
    _write_json(marker, done)
    return {**done, "status": "trained"}


def run_references(env_name: str, out: Path, set_name: str, n) -> None:
    """``fixed-pss`` and ``mas`` on ``set_name`` into ``out/references/<set>`` (once: a
    ``done.json`` written last marks it)."""
    from .policy_benchmark import run_benchmark

    folder = Path(out) / "references" / set_name
    if (folder / "done.json").is_file() and (folder / "anchor_episodes.json").is_file():
        return
    res = run_benchmark(env_name, ",".join(REFERENCES), set_name, folder, n=n, seed=0, progress=False)
    _write_json(folder / "anchor_episodes.json", {"format": "dgenv-study-anchor", "set": set_name, "n": n,
                                                  "rows": [r for r in res["episodes"] if r["policy"] == "fixed-pss"]})
    _write_json(folder / "done.json", {"format": "dgenv-study-references", "set": set_name, "n": n,
                                       "policies": list(REFERENCES)})


def reference_rows(out: Path, set_name: str, n) -> list:
    """The ``fixed-pss`` episodes of the study's reference run on ``set_name`` (None when it has
    not run, or ran on another ``n``)."""
    path = Path(out) / "references" / set_name / "anchor_episodes.json"
    data = _read_json(path) if path.is_file() else None
    if not data or data.get("n") != n:
        return None
    return data["rows"]


# ---------------------------------------------------------------- statistics and report
def _finished_pairs(out: Path, algos=None) -> dict:
    """``{algo: {seed: marker}}`` of the pairs with a completion marker (``algos``: only those)."""
    found = {}
    root = Path(out) / "runs"
    if not root.is_dir():
        return found
    for adir in sorted(p for p in root.iterdir() if p.is_dir()):
        if algos is not None and adir.name not in algos:
            continue
        for sdir in sorted(adir.glob("seed*")):
            m = _read_json(sdir / DONE)
            if m and m.get("format") == RUN_FORMAT:
                found.setdefault(adir.name, {})[int(m["seed"])] = m
    return {a: dict(sorted(v.items())) for a, v in found.items()}


def _eval_curves(folder: Path) -> dict:
    """``{"cost_mean": (x, y), "secure_share": (x, y)}`` of a run's ``eval.csv`` (x: agent-steps,
    ``timesteps`` for a file without ``agent_steps``); a missing column gives no entry."""
    path = folder / "eval.csv"
    if not path.is_file():
        return {}
    rows = _read_csv(path)
    if not rows:
        return {}
    xkey = "agent_steps" if "agent_steps" in rows[0] else "timesteps" if "timesteps" in rows[0] else None
    if xkey is None:
        return {}
    out = {}
    for key in ("cost_mean", "secure_share"):
        if key in rows[0]:
            pts = sorted((float(r[xkey]), float(r[key])) for r in rows if r.get(key) not in (None, ""))
            if pts:
                out[key] = ([p[0] for p in pts], [p[1] for p in pts])
    return out


def _plot_learning_curves(curves: dict, path: Path, title: str, reps: int) -> dict:
    """Two panels (val cost mean, val secure share) against agent-steps, one line per algorithm
    with its 95 % band over seeds; returns the curves' data ``{algo: {metric: {...}}}``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .study_stats import _save, learning_curve

    panels = (("cost_mean", "val cost mean, kWh-eq. (lower is better)"),
              ("secure_share", "val secure share (higher is better)"))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    data = {}
    for ax, (key, label) in zip(axes, panels):
        for algo, runs in curves.items():
            c = learning_curve([r[key] for r in runs if key in r], reps=reps)
            if not len(c["x"]):
                continue
            data.setdefault(algo, {})[key] = {k: [float(v) for v in c[k]] for k in c}
            line, = ax.plot(c["x"], c["mean"], marker="o", ms=3, label=f"{algo} ({sum(key in r for r in runs)} seeds)")
            ax.fill_between(c["x"], c["lo"], c["hi"], color=line.get_color(), alpha=0.2)
        ax.set_xlabel("agent-steps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if data:
            ax.legend(fontsize=8)
    fig.suptitle(title + " (mean over seeds, 95 % bootstrap band)", fontsize=10)
    _save(fig, path)
    return data


def _iv_text(d, fmt: str) -> str:
    return "-" if d is None else f"{d['value']:{fmt}} [{d['lo']:{fmt}}, {d['hi']:{fmt}}]"


def _security(sec: dict, ref: dict) -> str:
    """How an algorithm's secure share (interval ``sec``) stands against fixed PSS's (``ref``)."""
    if sec["hi"] < ref["value"]:
        return (f"; its secure share {sec['value']:.3f} [{sec['lo']:.3f}, {sec['hi']:.3f}] is below fixed PSS's "
                f"{ref['value']:.3f} (it ends more episodes with a DG off)")
    if sec["lo"] > ref["value"]:
        return (f"; its secure share {sec['value']:.3f} [{sec['lo']:.3f}, {sec['hi']:.3f}] "
                f"is above fixed PSS's {ref['value']:.3f}")
    return ""


def _sentence(algo: str, set_name: str, vs_fixed: dict, vs_mas: dict, security: str = "", mean: dict = None) -> str:
    from .study_stats import verdict

    def part(ref, d):
        v = verdict(d)
        iv = f"P(improvement) {d['value']:.3f}, 95 % interval [{d['lo']:.3f}, {d['hi']:.3f}]"
        if v == "better":
            return f"beats {ref} ({iv}, above 0.5)"
        if v == "worse":
            return f"is worse than {ref} ({iv}, below 0.5)"
        return f"does not beat {ref} ({iv} holds 0.5)"

    size = "" if mean is None else (f"; its mean score is {mean['value']:.1f} [{mean['lo']:.1f}, {mean['hi']:.1f}] "
                                    f"(fixed PSS 0, the oracle 100)")
    return f"- `{algo}` on `{set_name}` {part('fixed PSS', vs_fixed)} and {part('the MAS', vs_mas)}{size}{security}."


def make_report(out: Path, env_name: str, sets: list, algos=None, reps: int = None, failures=None,
                skipped=None) -> dict:
    """Recompute every statistic, table and plot of the study in ``out`` from its finished pairs
    and references (``algos``: only those; all found when None). Writes ``per_seed_<set>.csv``,
    ``runs.csv``, ``summary.json``, ``report.md``, ``learning_curves.png`` and
    ``performance_profile_<set>.png``; returns the summary. ``ValueError`` when no pair is
    finished or a set's references are missing."""
    from .study_stats import (
        RESAMPLES,
        performance_profiles,
        plot_performance_profiles,
        prob_improvement,
        score_iqm,
        score_mean,
        secure_share,
    )

    reps = RESAMPLES if reps is None else reps
    out = Path(out)
    config = _read_json(out / "study.json") or {}
    pairs = _finished_pairs(out, algos)
    if not pairs:
        raise ValueError(f"out: {out} has no finished (algorithm, seed) pair to report")
    failures = list(failures or [])
    notes = [f"`{a}` skipped: {why}" for a, why in (skipped or {}).items()]
    for a, seeds in pairs.items():
        for s, m in seeds.items():
            if m.get("note"):
                notes.append(f"`{a}` seed {s}: {m['note']}")
    summary = {"format": SUMMARY_FORMAT, "schema_version": SUMMARY_SCHEMA, "env": env_name,
               "case": config.get("case"), "steps": config.get("steps"), "eval_n": config.get("eval_n"),
               "eval_every": config.get("eval_every"), "n": config.get("n"), "bootstrap_resamples": reps,
               "references": list(REFERENCES), "sets": {}, "failed": failures, "notes": notes}
    md_sets = []
    for set_name in sets:
        ref_dir = out / "references" / set_name
        if not (ref_dir / "done.json").is_file():
            raise ValueError(f"out: {out} has no reference run for set {set_name!r} (run the study without "
                             f"--report-only first)")
        ref_rows = [r for r in _read_csv(ref_dir / "per_episode.csv") if r["policy"] in REFERENCES]
        order = [r["scenario"] for r in ref_rows if r["policy"] == REFERENCES[0]]
        col = {sid: i for i, sid in enumerate(order)}
        import numpy as np

        def matrix(rows_by_seed, key, conv=float):
            return np.array([[conv(r[key]) for r in sorted(rows, key=lambda r: col[r["scenario"]])]
                             for rows in rows_by_seed])

        per_seed, scores, secure, meta = [], {}, {}, {}
        for ref in REFERENCES:
            rows = [r for r in ref_rows if r["policy"] == ref]
            per_seed += [{**r, "algo": ref, "seed": ""} for r in rows]
            scores[ref], secure[ref] = matrix([rows], "score"), matrix([rows], "secure", _flag)
        for algo, seeds in pairs.items():
            runs, used = [], []
            for s, m in seeds.items():
                path = run_dir(out, algo, s) / f"study_eval_{set_name}.csv"
                if set_name not in m.get("sets", []) or not path.is_file():
                    continue
                rows = _read_csv(path)
                if sorted(r["scenario"] for r in rows) != sorted(order):
                    notes.append(f"`{algo}` seed {s} on `{set_name}`: its scenarios differ from the references'; "
                                 f"left out")
                    continue
                runs.append(rows)
                used.append(s)
                per_seed += rows
            if runs:
                scores[algo], secure[algo] = matrix(runs, "score"), matrix(runs, "secure", _flag)
                meta[algo] = used
        learned = [a for a in meta]
        iqm_ = score_iqm(scores, reps)
        mean_ = score_mean(scores, reps)
        sec = secure_share(secure, reps)
        poi_f = prob_improvement({a: scores[a] for a in learned + ["mas"]}, scores["fixed-pss"], reps)
        poi_m = prob_improvement({a: scores[a] for a in learned}, scores["mas"], reps) if learned else {}
        write_csv_atomic(out / f"per_seed_{set_name}.csv", PAIR_FIELDS, per_seed)
        profiles, cis = performance_profiles(scores, TAUS, reps)
        plot_performance_profiles(profiles, cis, TAUS, out / f"performance_profile_{set_name}.png",
                                  f"{env_name}, {set_name} set, {len(order)} scenarios")
        block = {"scenarios": len(order),
                 "references": {r: {"score_iqm": iqm_[r], "score_mean": mean_[r], "secure_share": sec[r]}
                                for r in REFERENCES},
                 "algorithms": {}}
        block["references"]["mas"]["prob_improvement_vs_fixed-pss"] = poi_f["mas"]
        for algo in learned:
            seeds = pairs[algo]
            rates = [seeds[s].get("agent_steps_per_s") for s in meta[algo]]
            rates = [r for r in rates if r is not None]
            train = [seeds[s].get("train_wall_s", 0.0) for s in meta[algo]]
            evals = [seeds[s].get("eval_wall_s", 0.0) for s in meta[algo]]
            block["algorithms"][algo] = {
                "seeds": meta[algo], "steps": sorted({seeds[s]["steps"] for s in meta[algo]}),
                "score_iqm": iqm_[algo], "score_mean": mean_[algo], "secure_share": sec[algo],
                "prob_improvement_vs_fixed-pss": poi_f[algo], "prob_improvement_vs_mas": poi_m[algo],
                "agent_steps_per_s": float(np.mean(rates)) if rates else None,
                "train_wall_s_mean": float(np.mean(train)), "train_wall_s_total": float(np.sum(train)),
                "eval_wall_s_total": float(np.sum(evals)),
                "checkpoints": {str(s): seeds[s]["checkpoint"] for s in meta[algo]}}
        summary["sets"][set_name] = block
        md_sets.append(_set_markdown(set_name, block))
    curves = {a: [_eval_curves(run_dir(out, a, s)) for s in seeds] for a, seeds in pairs.items()}
    summary["learning_curves"] = _plot_learning_curves(curves, out / "learning_curves.png",
                                                       f"{env_name}: val evaluations during training", reps)
    run_rows = [{"algo": a, "seed": s, "status": "finished", **m}
                for a, seeds in pairs.items() for s, m in seeds.items()]
    run_rows += [{"algo": f["algo"], "seed": f["seed"], "status": f"failed ({f.get('stage', '?')})",
                  "note": f.get("note", "")} for f in failures]
    write_csv_atomic(out / "runs.csv", RUN_FIELDS, run_rows)
    _write_json(out / "summary.json", summary)
    from .atomic import write_text_atomic

    write_text_atomic(out / "report.md", _markdown(env_name, summary, md_sets, notes, failures))
    return summary


def _set_markdown(set_name: str, block: dict) -> str:
    head = ("| policy | seeds | score IQM [95 % CI] | score mean [95 % CI] | secure share [95 % CI] | "
            "P(impr. over fixed PSS) [95 % CI] | P(impr. over MAS) [95 % CI] | agent-steps/s | "
            "training wall s (mean per seed) |\n"
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n")
    lines = []
    for ref, d in block["references"].items():
        lines.append(f"| {ref} (reference) | deterministic | {_iv_text(d['score_iqm'], '.1f')} | "
                     f"{_iv_text(d.get('score_mean'), '.1f')} | {_iv_text(d['secure_share'], '.3f')} | "
                     f"{_iv_text(d.get('prob_improvement_vs_fixed-pss'), '.3f')} "
                     f"| - | - | - |")
    sentences = []
    for algo, d in block["algorithms"].items():
        rate = "-" if d["agent_steps_per_s"] is None else f"{d['agent_steps_per_s']:.0f}"
        lines.append(f"| {algo} | {len(d['seeds'])} | {_iv_text(d['score_iqm'], '.1f')} | "
                     f"{_iv_text(d.get('score_mean'), '.1f')} | "
                     f"{_iv_text(d['secure_share'], '.3f')} | {_iv_text(d['prob_improvement_vs_fixed-pss'], '.3f')} | "
                     f"{_iv_text(d['prob_improvement_vs_mas'], '.3f')} | {rate} | {d['train_wall_s_mean']:.0f} |")
        sentences.append(_sentence(algo, set_name, d["prob_improvement_vs_fixed-pss"], d["prob_improvement_vs_mas"],
                                   _security(d["secure_share"], block["references"]["fixed-pss"]["secure_share"]),
                                   d.get("score_mean")))
    return (f"## `{set_name}` set ({block['scenarios']} scenarios)\n\n" + head + "\n".join(lines) + "\n\n"
            + "\n".join(sentences) + ("\n\n" if sentences else "")
            + f"![performance profile](performance_profile_{set_name}.png)\n")


def _markdown(env_name: str, summary: dict, md_sets: list, notes: list, failures: list) -> str:
    budget = (f"{summary['steps']} agent-steps per run" if summary.get("steps") else "")
    text = (f"# Study: {env_name}\n\n{budget}; val evaluation during training on the first {summary.get('eval_n')} "
            f"`val` scenarios; checkpoints chosen on `val` only. Score per episode: fixed PSS 0, the shipped headroom "
            f"oracle 100, -100 at the cost of losing everything at the onset (`docs/benchmark.md`).\n\n"
            "Statistics (rliable, `docs/study.md`): per algorithm a score matrix of (seeds x scenarios), the scenarios "
            "as rliable's tasks. IQM: the 25 %-trimmed mean over every (seed, scenario); its interval: stratified "
            "bootstrap of the seeds within each scenario; the mean (untrimmed: it keeps the episodes where a policy "
            "gives up a DG) with the same bootstrap. Secure share (stable at the horizon, every DG online): "
            "bootstrap over seeds and scenarios. P(improvement): the chance that a run of the algorithm scores above "
            f"the reference on a random scenario (ties half); an algorithm beats a reference when the whole 95 % "
            f"interval lies above 0.5. {summary['bootstrap_resamples']} bootstrap resamples.\n\n"
            + "\n".join(md_sets)
            + "\n## Learning curves (`val`)\n\n![learning curves](learning_curves.png)\n")
    if notes or failures:
        text += "\n## Notes\n\n" + "".join(f"- {n}\n" for n in notes)
        text += "".join(f"- `{f['algo']}` seed {f['seed']} failed ({f.get('stage', '?')}): {f.get('note', '')}\n"
                        for f in failures)
    return text


# ---------------------------------------------------------------- the study
def run_study(env_name: str, algos: str = "all", seeds: int = DEFAULT_SEEDS, steps: int = DEFAULT_STEPS, out=None,
              sets: str = DEFAULT_SETS, eval_n: int = DEFAULT_EVAL_N, eval_every: int = None, n: int = None,
              reps: int = None, report_only: bool = False, quiet: bool = False, trainer_args: str = "") -> dict:
    """Train and evaluate every (algorithm, seed) pair of ``algos`` x ``range(seeds)`` on task
    ``env_name`` for ``steps`` agent-steps each, then write the study's statistics and report to
    ``out`` (module docstring). ``eval_n``: val scenarios of each trainer's evaluations;
    ``eval_every``: agent-steps between them (``steps // 10`` when None); ``n``: the first ``n``
    scenarios of each set only (all when None); ``reps``: bootstrap resamples; ``trainer_args``:
    more arguments for every trainer (one string, split as a shell would); ``report_only``:
    train nothing, recompute the statistics and plots of the finished pairs in ``out`` (the
    algorithms and sets given, those of ``study.json`` when ``algos`` is "all").

    Every argument is checked before anything is written (``ValueError`` naming it). A pair
    whose trainer fails is reported in ``summary.json`` and the report and the others go on;
    ``RuntimeError`` when every pair failed. Returns the summary (``summary.json``'s content)
    with ``"pairs"``: what happened to each pair (trained, skipped, evaluated, failed).
    """
    from .atomic import check_out_path
    from .envs import info_for

    if out is None:
        raise ValueError("out: the study's output folder is needed")
    for name, value in (("seeds", seeds), ("steps", steps), ("eval_n", eval_n)):
        _positive(name, value)
    _positive("n", n, allow_none=True)
    _positive("reps", reps, allow_none=True)
    _positive("eval_every", eval_every, allow_none=True)
    if algos.strip() != "all":
        unknown = [a.strip() for a in algos.split(",") if a.strip() and a.strip() not in ALGOS]
        if unknown:
            raise ValueError(f"algos: unknown algorithm {unknown[0]!r}; known: {', '.join(ALGOS)}, or all")
    check_out_path(out, "dir")
    info = info_for(env_name)
    env_name = info.name
    set_list = parse_sets(sets, env_name)
    out = Path(out)
    config = _read_json(out / "study.json") if (out / "study.json").is_file() else None
    if report_only:
        if config is None or config.get("format") != FORMAT:
            raise ValueError(f"out: {out} holds no study (no study.json); --report-only reports an existing one")
        if config.get("env") != env_name:
            raise ValueError(f"out: {out} is a study of {config.get('env')}, not {env_name}")
        names = None if algos.strip() == "all" else parse_algos(algos, info.version)[0]
        return make_report(out, env_name, set_list, names, reps)
    names, skipped = parse_algos(algos, info.version)
    eval_every = eval_every or max(1, steps // EVALS_PER_RUN)
    try:
        extra = shlex.split(trainer_args or "")
    except ValueError as exc:
        raise ValueError(f"trainer_args: {trainer_args!r} cannot be split ({exc})") from None
    want = {"format": FORMAT, "schema_version": SCHEMA, "env": env_name, "case": info.case, "steps": steps,
            "eval_n": eval_n, "eval_every": eval_every, "n": n, "trainer_args": extra}
    if config is not None:
        for key in ("env", "steps", "eval_n", "eval_every", "n", "trainer_args"):
            if config.get(key) != want[key]:
                raise ValueError(f"out: {out} holds a study with {key} = {config.get(key)!r}, this one asks for "
                                 f"{want[key]!r}; give another --out")
    elif out.exists() and any(out.iterdir()):
        raise ValueError(f"out: {out} is a folder that holds no study (no study.json); give a new or empty one")
    out.mkdir(parents=True, exist_ok=True)
    if config is None:
        _write_json(out / "study.json", want)
    for set_name in set_list:
        if not (out / "references" / set_name / "done.json").is_file():
            _say(quiet, f"references (fixed-pss, mas) on {set_name}")
        run_references(env_name, out, set_name, n)
    bar = None
    pairs = [(a, s) for a in names for s in range(seeds)]
    results = []
    try:
        if not quiet:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(pairs), desc=f"study {env_name}", unit="pair")
        for algo, seed in pairs:
            if bar is not None:
                bar.set_postfix_str(f"{algo} seed {seed}")
            res = run_pair(env_name, algo, seed, steps, out, set_list, n, eval_n, eval_every, quiet, extra)
            results.append(res)
            if res["status"] == "failed":
                _say(quiet, f"{algo} seed {seed} failed ({res['stage']}): {res['note']}")
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    failures = [r for r in results if r["status"] == "failed"]
    if len(failures) == len(results):
        raise RuntimeError(f"every pair failed; first: {failures[0]['algo']} seed {failures[0]['seed']}: "
                           f"{failures[0]['note']}")
    summary = make_report(out, env_name, set_list, names, reps, failures, skipped)
    summary["pairs"] = [{k: r.get(k) for k in ("algo", "seed", "status", "note")} for r in results]
    return summary


def cmd_study(args) -> int:
    """The ``dgenv study`` command (see :func:`add_cli`): exit 0 when every pair finished, 1 when
    one or more failed (reported; when all did, one line and no report), 2 on refused input."""
    try:
        summary = run_study(args.env, args.algos, args.seeds, args.steps, args.out, args.sets, args.eval_n,
                            args.eval_every, args.n, args.reps, args.report_only, args.quiet, args.trainer_args)
    except RuntimeError as exc:
        print(f"dgenv: error: study: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    for set_name, block in summary["sets"].items():
        for algo, d in block["algorithms"].items():
            print(f"{set_name}: {algo}: score IQM {_iv_text(d['score_iqm'], '.1f')}, secure share "
                  f"{_iv_text(d['secure_share'], '.3f')}, P(impr. over fixed PSS) "
                  f"{_iv_text(d['prob_improvement_vs_fixed-pss'], '.3f')}, over the MAS "
                  f"{_iv_text(d['prob_improvement_vs_mas'], '.3f')}")
    for p in summary.get("pairs", []):
        if p["status"] == "failed":
            print(f"failed: {p['algo']} seed {p['seed']}: {p['note']}")
    print(f"wrote {Path(args.out) / 'report.md'}")
    return 1 if any(p["status"] == "failed" for p in summary.get("pairs", [])) else 0


def add_cli(sub) -> None:
    """Register ``dgenv study ENV --algos A,B --seeds K --steps N --out DIR [--sets S] [--eval-n K]
    [--eval-every N] [--n N] [--reps R] [--trainer-args ARGS] [--report-only] [--quiet]``."""
    p = sub.add_parser("study", help=HELP,
                       description="Train every (algorithm, seed) pair, evaluate its val-best checkpoint on frozen "
                                   "sets against fixed PSS and the MAS, and report rliable statistics "
                                   "(docs/study.md). Rerun to resume: finished pairs are skipped.")
    p.add_argument("env", help="environment: case, module (ieee37_3mt_v1) or Gymnasium id")
    p.add_argument("--algos", default="all",
                   help=f"comma separated: {', '.join(ALGOS)}; 'all': every one whose trainer imports and trains "
                        f"this task (default: all)")
    p.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, help="training seeds 0..K-1 per algorithm")
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS, help="agent-steps of training per run")
    p.add_argument("--out", required=True, help="output folder (a rerun into it resumes the study)")
    p.add_argument("--sets", default=DEFAULT_SETS, help="comma-separated frozen sets to evaluate on")
    p.add_argument("--eval-n", dest="eval_n", type=int, default=DEFAULT_EVAL_N,
                   help="val scenarios of each evaluation during training")
    p.add_argument("--eval-every", dest="eval_every", type=int, default=None,
                   help=f"agent-steps between val evaluations during training (default: steps / {EVALS_PER_RUN})")
    p.add_argument("--n", type=int, default=None, help="only the first N scenarios of each set (default: all)")
    p.add_argument("--reps", type=int, default=None, help="bootstrap resamples of every interval (default: 2000)")
    p.add_argument("--trainer-args", dest="trainer_args", default="",
                   help="more arguments for every trainer, one quoted string (e.g. \"--n-envs 8\"); a rerun into "
                        "the same --out must give the same (default: none)")
    p.add_argument("--report-only", dest="report_only", action="store_true",
                   help="train nothing: recompute the statistics, report and plots from the finished runs in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar or progress lines")
    p.set_defaults(func=cmd_study)
