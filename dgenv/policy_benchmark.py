"""``dgenv benchmark``: every policy on the same frozen scenarios, with one table of metrics.

:func:`run_benchmark` runs each policy over the scenarios of a frozen set
(:func:`dgenv.scenarios.get_set`, ``test`` by default) of one environment's case, one episode per
scenario, and writes:

- ``DIR/per_episode.csv``: one row per (policy, scenario);
- ``DIR/benchmark.csv``: one row per policy (the metrics below);
- ``DIR/summary.json``: per policy the scores of :func:`score_summary` (secure and stable share,
  cost, normalised score mean and IQM, probability of improvement over ``--against``, paired cost
  difference, each with a 95 % interval; ``docs/benchmark.md``);
- ``DIR/report.md``: the same as markdown tables, with these definitions;
- ``DIR/benchmark.png``: bar charts of mean J_LCA, stable share, secure share and score IQM with
  their 95 % intervals.

The task may be v0 or v1 (``ieee37_3mt_v1``): the built-in policies act through v1's components
(:class:`dgenv.policies.EnvPolicy`); the MAS runs in its own v0 environment (its levers, settings and
breakers, are v1's too). ``fixed-pss``, the score's anchor, always runs; the oracle of a
``dgenv headroom`` file (the shipped one of the task and set by default) gives the score's 100
and an ``oracle`` row.

Policies (``--policies``, comma separated): the built-in ones (``no-pss``, ``fixed-pss``,
``ieee1547-trip``, ``all-trip``, ``time-only``, ``mas``, ``random``) and learned ones
(``ppo:PATH``, ``native:PATH``, ``maskable:PATH``, ``rllib:CHECKPOINT``), each described in
:mod:`dgenv.policies.registry`, which makes them (:func:`dgenv.policies.make_policy`); every
policy satisfies :class:`dgenv.policies.Policy`.

The discrete policies run in ``make_parallel(case, scenarios=..., agent_death=False)`` with
every other option at its default (the options the shipped PPO was trained with), except that a
learned policy runs in an environment built with the
:data:`~dgenv.policies.learned.POLICY_ENV_OPTIONS` recorded in its
``policy.json``'s ``env_options`` (``allow_disconnect=False`` for a settings-only policy, so it
cannot trip a DG here either; ``isolate=True`` for one trained with the ship's isolate action,
whose action space has that action); a learned model whose observation or action space differs raises
``ValueError``. ``--failure-shared``
(``run_benchmark(failure_shared=True)``) builds every environment, the MAS's included, with the
cooperative failure penalty (``failure_shared=True, agent_death=False``; ``dgenv.envs.reward``):
only the ``reward`` / ``return`` columns change (a failure also charges the DGs that tripped
before it); every other metric is independent of the reward, and the episodes are the same.

Metrics per episode (``per_episode.csv``) and per policy (``benchmark.csv``):

- ``j_lca``: the episode's J_LCA summed over the DGs, ``sum_i integral (omega_i - 1)^2 dt`` while
  connected (pu^2 s; the environment's ``infos[agent]["j_lca"]`` at the episode's end). An
  episode that fails early stops accumulating, so a failure can have a *small* J_LCA: read it
  together with the stable share. Per policy: the mean and a 95 % percentile-bootstrap interval
  of the mean (2,000 resamples, seeded).
- ``stable``: the verdict at the end is ``"stable"`` (the horizon reached with no failure). Per
  policy: the share and its 95 % Wilson interval.
- ``online``: DGs whose breaker is closed at the end / DGs. Per policy: the share over all DGs of
  all episodes.
- ``les``: DGs that raised their local emergency signal (a disconnection) in the episode. Per
  policy: the total and the mean per episode.
- ``ens_kwh``: energy not served, kWh: ``sum_i P0_i * T_off,i``, where ``P0_i`` is DG ``i``'s real
  power at the start of the episode (MW, from its observation's ``p`` channel times its rating)
  and ``T_off,i`` the time from its disconnection to the horizon; when the episode fails
  (a verdict other than ``"stable"`` or ``"all DGs disconnected"``) at ``t_f``, every DG still
  connected counts as lost from ``t_f`` to the horizon (the feeder's protection would clear a
  collapsed or out-of-step system). The loads stay supplied by the substation in these feeders
  (``docs/environments.md``, "Disconnection"), so this is the DG energy the feeder had to import
  instead, not load shed.
- ``decision_ms``: wall time of the policy's call per control interval (all agents together), ms.
- ``v_min_pu``: the lowest terminal voltage any connected DG saw in its observation, pu.
- ``reward``: the environment's reward summed over the agents and the episode (its default
  weights, ``dgenv.envs.reward``); per policy ``return`` is its mean with a bootstrap interval:
  the one number that weighs J_LCA, disconnections (lost generation) and failures together as
  the environment does.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from .atomic import write_csv_atomic
from .envs.observation import V_SCALE
from .policies import registry
from .policies.learned import check_task
from .policies.registry import BUILTIN_POLICIES, LEARNED_HELP

DEFAULT_POLICIES = "no-pss,fixed-pss,ieee1547-trip,all-trip,time-only,mas,random"
ANCHOR = "fixed-pss"                  # the score's 0 (run even when not asked for)
SUMMARY_SCHEMA = 1
EPISODE_FIELDS = ("policy", "scenario", "index", "verdict", "stable", "secure", "j_lca", "online", "n_dgs", "les",
                  "ens_kwh", "steps", "t_end", "decision_ms", "v_min_pu", "reward", "cost", "e_gen_kwh", "e_ns_kwh",
                  "trips", "rt_trips", "worst_kwh", "score", "family")
SUMMARY_FIELDS = ("policy", "episodes", "j_lca_mean", "j_lca_lo", "j_lca_hi", "stable_share", "stable_lo",
                  "stable_hi", "secure_share", "secure_lo", "secure_hi", "cost_mean", "online_share", "les_total",
                  "les_per_episode", "ens_kwh_mean", "ens_kwh_total",
                  "decision_ms_mean", "return_mean", "return_lo", "return_hi")
BOOTSTRAP_RESAMPLES = 2000


# ---------------------------------------------------------------- episodes
def _p0_mw(env, obs0) -> dict:
    """Every DG's real power at reset, MW (observation ``p`` channel x rating)."""
    core = env.unwrapped.core
    mva = core.system0.case.mva
    w = env.unwrapped.cfg.obs_window
    return {a: float(obs0[a][3 * w - 1]) * float(core.sn[i]) * mva for i, a in enumerate(core.agents)}


def _tracker(env):
    """The :class:`~dgenv.score.CostTracker` of ``env``'s episode core (made once per env)."""
    from .score import CostTracker

    core = env.unwrapped.core
    tr = getattr(core, "_cost_tracker", None)
    if tr is None:
        tr = core._cost_tracker = CostTracker(core)
    return tr


def run_policy_episode(env, policy, scenario, index: int = 0, seed: int = 0) -> dict:
    """One episode of ``scenario`` in ``env`` under ``policy``; the per-episode metrics of the
    module docstring (``policy`` and ``index`` fields left to the caller)."""
    from .scenario_sets.sampling import family_key

    obs, infos = env.reset(seed=seed, options={"scenario": scenario})
    tracker = _tracker(env)
    tracker.start([0])
    agents = list(env.possible_agents)
    cfg = env.unwrapped.cfg
    w, horizon = cfg.obs_window, cfg.horizon
    p0 = _p0_mw(env, obs)
    policy.start(env, infos, index)
    last = {a: dict(infos[a]) for a in agents}
    t_off = {}
    v_min = min(float(1.0 + V_SCALE * obs[a][:w].min()) for a in agents)
    steps, spent, reward = 0, 0.0, 0.0
    while env.agents:
        t0 = time.perf_counter()
        actions = policy(obs, infos)
        spent += time.perf_counter() - t0
        obs, rewards, _, _, infos = env.step(actions)
        tracker.after_step([0])
        reward += float(sum(rewards.values()))
        steps += 1
        for a, inf in infos.items():
            last[a] = inf
            if not inf["connected"] and a not in t_off:
                t_off[a] = float(inf["t"])
            if inf["connected"] and a in obs:
                v_min = min(v_min, float(1.0 + V_SCALE * obs[a][:w].min()))
    core = env.unwrapped.core
    t_end = float(core.steps[0] * cfg.control_interval)
    verdict = str(core.verdict[0])
    connected = {a: bool(last[a]["connected"]) for a in agents}
    offline = {a: horizon - t_off[a] for a in t_off}
    if verdict not in ("stable", "all DGs disconnected"):
        for a in agents:
            if connected[a]:
                offline[a] = horizon - t_end
    ens = sum(max(p0[a], 0.0) * max(s, 0.0) for a, s in offline.items()) / 3.6   # MW s -> kWh
    cost = tracker.terms(0)
    online = sum(connected.values())
    return {"scenario": scenario.id, "family": family_key(scenario), "verdict": verdict,
            "stable": verdict == "stable", "secure": verdict == "stable" and online == len(agents),
            "j_lca": float(sum(last[a]["j_lca"] for a in agents)), "online": online,
            "n_dgs": len(agents), "les": sum(bool(last[a]["les"]) for a in agents), "ens_kwh": float(ens),
            "steps": steps, "t_end": t_end, "decision_ms": 1e3 * spent / max(steps, 1), "v_min_pu": v_min,
            "reward": reward, "cost": cost["cost"], "e_gen_kwh": cost["e_gen_kwh"], "e_ns_kwh": cost["e_ns_kwh"],
            "trips": cost["trips"], "rt_trips": cost["rt_trips"], "worst_kwh": cost["worst_kwh"]}


def evaluate(env, policy, scenarios, seed: int = 0, progress=None, name: str = "") -> list:
    """``run_policy_episode`` over ``scenarios`` (episode ``i`` reset with ``seed + i``)."""
    rows = []
    for i, s in enumerate(scenarios):
        row = {"policy": name, "index": i, **run_policy_episode(env, policy, s, i, seed + i)}
        rows.append(row)
        if progress is not None:
            progress.update(1)
    return rows


# ---------------------------------------------------------------- statistics
def bootstrap_ci(x, seed: int = 0, level: float = 0.95, resamples: int = BOOTSTRAP_RESAMPLES) -> tuple:
    """Percentile-bootstrap interval of the mean of ``x`` (``(mean, mean)`` for fewer than 2)."""
    x = np.asarray(x, dtype=float)
    if len(x) < 2:
        m = float(x.mean()) if len(x) else float("nan")
        return m, m
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), (resamples, len(x)))].mean(axis=1)
    a = (1.0 - level) / 2.0
    return float(np.quantile(means, a)), float(np.quantile(means, 1.0 - a))


def wilson_ci(k: int, n: int) -> tuple:
    """Wilson 95 % interval of a share ``k / n`` (:func:`dgenv.score.wilson`)."""
    from .score import wilson

    return wilson(k, n)


def summarise(rows: list, seed: int = 0) -> dict:
    """The per-policy row of ``benchmark.csv`` from one policy's episode rows."""
    n = len(rows)
    j = [r["j_lca"] for r in rows]
    k = sum(r["stable"] for r in rows)
    lo, hi = bootstrap_ci(j, seed)
    slo, shi = wilson_ci(k, n)
    les = sum(r["les"] for r in rows)
    steps = sum(r["steps"] for r in rows)
    ret = [r["reward"] for r in rows]
    rlo, rhi = bootstrap_ci(ret, seed)
    sec = sum(r["secure"] for r in rows)
    clo, chi = wilson_ci(sec, n)
    return {"policy": rows[0]["policy"], "episodes": n, "j_lca_mean": float(np.mean(j)), "j_lca_lo": lo,
            "j_lca_hi": hi, "stable_share": k / n, "stable_lo": slo, "stable_hi": shi, "secure_share": sec / n,
            "secure_lo": clo, "secure_hi": chi, "cost_mean": float(np.mean([r["cost"] for r in rows])),
            "online_share": sum(r["online"] for r in rows) / sum(r["n_dgs"] for r in rows), "les_total": les,
            "les_per_episode": les / n, "ens_kwh_mean": float(np.mean([r["ens_kwh"] for r in rows])),
            "ens_kwh_total": float(sum(r["ens_kwh"] for r in rows)),
            "decision_ms_mean": sum(r["decision_ms"] * r["steps"] for r in rows) / max(steps, 1),
            "return_mean": float(np.mean(ret)), "return_lo": rlo, "return_hi": rhi}


# ---------------------------------------------------------------- outputs
def markdown_table(summary: list) -> str:
    """The per-policy metrics as a markdown table."""
    head = ("| policy | episodes | J_LCA mean (pu²·s) [95 % CI] | stable share [95 % CI] | DGs online | "
            "LES (total) | ENS mean (kWh) | return [95 % CI] | decision (ms/step) |\n"
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n")
    lines = [f"| {s['policy']} | {s['episodes']} | {s['j_lca_mean']:.3e} [{s['j_lca_lo']:.3e}, {s['j_lca_hi']:.3e}] | "
             f"{s['stable_share']:.3f} [{s['stable_lo']:.3f}, {s['stable_hi']:.3f}] | {s['online_share']:.3f} | "
             f"{s['les_total']} | {s['ens_kwh_mean']:.3f} | {s['return_mean']:.2f} [{s['return_lo']:.2f}, "
             f"{s['return_hi']:.2f}] | {s['decision_ms_mean']:.3f} |" for s in summary]
    return head + "\n".join(lines) + "\n"


def score_table(scores: dict, against: str) -> str:
    """The score fields (``summary.json``) as a markdown table."""
    def iv(d, fmt):
        return "-" if d is None else f"{d['value']:{fmt}} [{d['lo']:{fmt}}, {d['hi']:{fmt}}]"

    head = (f"| policy | secure share [95 % CI] | stable share [95 % CI] | cost mean, kWh-eq. [95 % CI] | score mean "
            f"[95 % CI] | score IQM [95 % CI] | P(improvement over {against}) [95 % CI] |\n"
            "| --- | --- | --- | --- | --- | --- | --- |\n")
    lines = [f"| {p} | {iv(d['secure_share'], '.3f')} | {iv(d['stable_share'], '.3f')} | {iv(d['cost_mean'], '.4f')} | "
             f"{iv(d['score_mean'], '.1f')} | {iv(d['score_iqm'], '.1f')} | {iv(d['prob_improvement'], '.3f')} |"
             for p, d in scores.items()]
    return head + "\n".join(lines) + "\n"


def _plot(summary: list, path: Path, title: str, scores: dict = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [s["policy"] for s in summary]
    x = np.arange(len(names))
    panels = [("j_lca_mean", "j_lca_lo", "j_lca_hi", "mean J_LCA, pu² s"),
              ("stable_share", "stable_lo", "stable_hi", "stable share"),
              ("secure_share", "secure_lo", "secure_hi", "secure share (stable, every DG online)")]
    rows = [dict(s) for s in summary]
    extra = [("score_mean", "score mean (fixed PSS 0, oracle 100)"), ("score_iqm", "score IQM"),
             ("prob_improvement", "P(improvement over the reference)")]
    for key, label in extra:
        if scores and all(scores[n].get(key) is not None for n in names):
            for r in rows:
                d = scores[r["policy"]][key]
                r[key], r[key + "_lo"], r[key + "_hi"] = d["value"], d["lo"], d["hi"]
            panels.append((key, key + "_lo", key + "_hi", label))
    ncol = 3
    nrow = -(-len(panels) // ncol)
    width = max(5.0, 0.6 * len(names) + 1.5)
    fig, axes = plt.subplots(nrow, ncol, figsize=(width * ncol, 4.2 * nrow), squeeze=False)
    axes = axes.ravel()
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    for ax, (key, lo, hi, label) in zip(axes, panels):
        m = np.array([r[key] for r in rows])
        err = np.array([[m[i] - rows[i][lo] for i in range(len(m))], [rows[i][hi] - m[i] for i in range(len(m))]])
        ax.bar(x, m, yerr=np.maximum(err, 0.0), capsize=4, color="tab:blue")
        ax.set_xticks(x, names, rotation=30, ha="right")
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
        if "share" in key or key == "prob_improvement":
            ax.set_ylim(0, 1.05)
    fig.suptitle(title + " (bars: 95 % intervals)")
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def _report(env_name, case, set_name, n, seed, summary, failure_shared=False, scores=None, against=ANCHOR,
            notes=None) -> str:
    shared = (" Reward with the cooperative failure penalty (`failure_shared=True`: a failure charges every DG "
              "of the episode)." if failure_shared else "")
    score_part = ""
    if scores:
        score_part = ("\n## Scores\n\n" + score_table(scores, against)
                      + "\nSecure: stable at the horizon with every DG online. Cost (`dgenv/envs/cost.py`): lost "
                        "generation + 10 x load not served, both to the horizon, + J_LCA x w_j + a DG's "
                        "whole-horizon generation for every trip inside the IEEE 1547-2018 Category III "
                        "ride-through region. Score per episode: fixed PSS 0, the headroom oracle 100, -100 at "
                        "the cost of losing everything at the onset (`dgenv/score.py`; '-' without a "
                        "headroom file). IQM: the 25 %-trimmed mean. Intervals of cost, score and "
                        "probability of improvement: percentile bootstrap over scenario families.\n")
    return (f"# Benchmark: {env_name} on the `{set_name}` set\n\n"
            f"Case `{case}`, {n} scenarios (the same for every policy), seed {seed}.{shared}\n\n"
            + markdown_table(summary)
            + "".join(f"\nNote: `{p}`: {text}.\n" for p, text in (notes or {}).items())
            + "\nDefinitions (`dgenv/policy_benchmark.py`): J_LCA is summed over the DGs and stops accumulating "
              "when an episode fails, so read it with the stable share; interval of J_LCA: percentile bootstrap of the "
              "mean; stable share: Wilson interval; DGs online: breakers closed at the end over all DGs; ENS: DG "
              "power at reset x time from disconnection (or failure) to the horizon; decision time: the policy's "
              "wall time per control interval.\n" + score_part + "\n![benchmark](benchmark.png)\n")


def load_headroom(path, scenario_ids) -> dict:
    """The oracle's per-scenario episode rows of a ``dgenv headroom`` file (``headroom.json``),
    keyed by scenario id; ``ValueError`` names a missing file, a bad format or a scenario of the
    benchmark the file does not cover."""
    from .headroom import FORMAT, SCHEMA
    from .sidecar import read_sidecar

    try:
        data = read_sidecar(path, FORMAT, SCHEMA)
    except ValueError as exc:
        raise ValueError(f"headroom: {exc} (write one with: dgenv headroom ENV --scenarios SET --out DIR)") from None
    rows = {r["scenario"]: r for r in data.get("episodes", []) if r.get("policy") == "oracle"}
    missing = [sid for sid in scenario_ids if sid not in rows]
    if missing:
        raise ValueError(f"headroom: {path} has no oracle result for {len(missing)} benchmark scenarios "
                         f"(first: {missing[0]})")
    if any("family" not in r for r in rows.values()):
        from .scenario_sets import find_scenario
        from .scenario_sets.sampling import family_key

        for sid, r in rows.items():
            r.setdefault("family", family_key(find_scenario(sid)))
    return rows


def add_scores(episodes: list, anchor_rows: list, oracle: dict = None) -> None:
    """Write each episode's normalised ``score`` (:func:`dgenv.score.normalised_scores`) against
    the anchor (fixed PSS) rows of the same scenarios and the ``oracle`` rows (by scenario id);
    without an oracle the score is None."""
    from .envs.cost import W_ENS
    from .score import normalised_scores

    fixed = {r["scenario"]: r for r in anchor_rows}
    for r in episodes:
        if oracle is None:
            r["score"] = None
            continue
        f = fixed[r["scenario"]]
        worst = max(f["worst_kwh"] + W_ENS * f["e_ns_kwh"], f["cost"])
        r["score"] = float(normalised_scores([r["cost"]], [f["cost"]], [oracle[r["scenario"]]["cost"]], [worst])[0])


def score_summary(rows: list, against_rows: list, seed: int = 0) -> dict:
    """The score fields of one policy (``summary.json``): shares with Wilson intervals; cost,
    score mean and IQM, probability of improvement and paired cost difference over the
    ``against`` policy, with intervals from a bootstrap over scenario families."""
    from .score import family_bootstrap, interval, iqm, prob_improvement, share

    fam = [r["family"] for r in rows]
    cost = [r["cost"] for r in rows]
    ref = {r["scenario"]: r["cost"] for r in against_rows}
    ref_cost = [ref[r["scenario"]] for r in rows]
    out = {"episodes": len(rows), "secure_share": share([r["secure"] for r in rows]),
           "stable_share": share([r["stable"] for r in rows]),
           "cost_mean": interval(family_bootstrap(np.mean, [cost], fam, seed)),
           "prob_improvement": interval(family_bootstrap(lambda x, y: prob_improvement(-x, -y), [cost, ref_cost],
                                                         fam, seed)),
           "paired_cost_diff": interval(family_bootstrap(lambda x, y: np.mean(x - y), [cost, ref_cost], fam, seed))}
    if all(r.get("score") is not None for r in rows):
        sc = [r["score"] for r in rows]
        out["score_mean"] = interval(family_bootstrap(np.mean, [sc], fam, seed))
        out["score_iqm"] = interval(family_bootstrap(iqm, [sc], fam, seed))
    else:
        out["score_mean"] = out["score_iqm"] = None
    return out


def run_benchmark(env_name: str, policies=DEFAULT_POLICIES, scenarios: str = "test", out_dir=None, n: int = None,
                  seed: int = 0, progress: bool = True, torch_threads: int = 1, failure_shared: bool = False,
                  against: str = ANCHOR, headroom="shipped", known: dict = None) -> dict:
    """Run every policy of ``policies`` on the scenarios of frozen set ``scenarios`` of the case of
    ``env_name`` (a case, module name or Gymnasium id; ``n``: the first ``n`` scenarios only);
    write ``out_dir``'s CSV files, report, plot and ``summary.json`` (when ``out_dir`` is given).
    ``torch_threads``: torch's intra-op threads during the run (restored afterwards; None leaves
    them), 1 by default because the learned policies' and the MAS classifiers' small networks run
    several times slower with more threads on a busy machine. ``failure_shared``: build the
    environments with the cooperative failure penalty (``failure_shared=True,
    agent_death=False``; only the reward changes). ``against``: the reference policy of the paired
    comparison (one of ``policies`` or the anchor ``fixed-pss``, which always runs). ``headroom``:
    a ``dgenv headroom`` file (``headroom.json``) for the same set: its oracle rows give the
    score's 100 and an ``oracle`` row; ``"shipped"`` (the default): the shipped file of the task
    and set (``dgenv/data/headroom/<env>__<set>.json``) when there is one; None: no oracle (the
    normalised score is then None). ``known``: ``{policy: episode rows}`` of policies already run
    on these scenarios with this ``seed`` and ``failure_shared`` (the ``"episodes"`` of an earlier
    result, e.g. the anchor's, so that a study running many checkpoints runs ``fixed-pss`` once);
    they are not run again (``ValueError`` when their scenarios are not this run's, in order).

    Returns ``{"summary": [per-policy rows], "scores": {policy: score fields}, "episodes":
    [per-episode rows], "scenarios": [ids], "notes": {policy: note}, "files": {name: path}}``.
    ``ValueError`` names a bad policy, set, ``n``, ``against`` or headroom file, and a learned
    policy recorded for another task or other options (:mod:`dgenv.policies.learned`, :func:`check_task`),
    before any episode runs; a learned policy without a ``policy.json`` runs unchecked and
    ``notes`` (and the report) say so (:data:`dgenv.policies.learned.NO_SIDECAR_NOTE`).
    """
    from .envs import info_for, make_parallel
    from .scenarios import get_set

    if out_dir is not None:
        from .atomic import check_out_path

        check_out_path(out_dir, "dir")
    names = registry.parse_policies(policies)
    info = info_for(env_name)
    case = info.case
    if not isinstance(failure_shared, (bool, np.bool_)):
        raise ValueError(f"failure_shared: must be True or False, got {failure_shared!r}")
    if failure_shared and info.version != 0:
        raise ValueError(f"failure_shared: a v0 reward option; {info.name}'s reward is the episode cost")
    if against not in names and against != ANCHOR:
        raise ValueError(f"against: {against!r} is not one of the policies ({', '.join(names)}) nor {ANCHOR}")
    shared = {"failure_shared": True, "agent_death": False} if failure_shared else {}
    if n is not None and (isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1):
        raise ValueError(f"n: must be a positive integer or None, got {n!r}")
    scns = list(get_set(scenarios, case))
    if n is not None:
        scns = scns[:int(n)]
    if isinstance(headroom, str) and headroom == "shipped":
        from .headroom import shipped_path

        path = shipped_path(env_name, scenarios) if isinstance(scenarios, str) else None
        headroom = path if path is not None and path.is_file() else None
    oracle = load_headroom(headroom, [s.id for s in scns]) if headroom is not None else None
    runs = names if ANCHOR in names else names + [ANCHOR]
    given = _known_rows(known, runs, [s.id for s in scns])
    made = [(name, registry.make_policy(name, env_name, seed)) for name in runs if name not in given]
    envs = {}

    def env_for(pol):
        opts = dict(getattr(pol, "env_options", {}))
        key = (pol.mode, tuple(sorted(opts.items())))
        if key not in envs:
            if pol.mode == "mas":
                from dgenv.agents_reference import mas_env

                envs[key] = mas_env(case, scns, **shared)
            else:
                envs[key] = make_parallel(info.name, scenarios=scns, action_mode=pol.mode,
                                          **{"agent_death": False, **opts, **shared})
        return envs[key]

    notes = {}
    try:
        for name, pol in made:
            if registry.learned_prefix(name):
                check_task(pol, env_for(pol), info.name)
                if getattr(pol, "note", None):
                    notes[name] = pol.note
    except BaseException:
        for e in envs.values():
            e.close()
        raise

    import torch

    threads = torch.get_num_threads()
    if torch_threads is not None:
        torch.set_num_threads(int(torch_threads))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(made) * len(scns), desc=f"benchmark {case}", unit="episode")
    by_policy = dict(given)
    try:
        for name, pol in made:
            by_policy[name] = evaluate(env_for(pol), pol, scns, seed, bar, name)
    finally:
        torch.set_num_threads(threads)
        if bar is not None:
            bar.close()
        for e in envs.values():
            e.close()
    shown = names + (["oracle"] if oracle is not None else [])
    if oracle is not None:
        by_policy["oracle"] = [{**oracle[s.id], "policy": "oracle", "index": i} for i, s in enumerate(scns)]
    for name in shown:
        add_scores(by_policy[name], by_policy[ANCHOR], oracle)
    episodes = [r for name in shown for r in by_policy[name]]
    summary = [summarise(by_policy[name], seed) for name in shown]
    scores = {name: score_summary(by_policy[name], by_policy[against], seed) for name in shown}
    result = {"summary": summary, "scores": scores, "episodes": episodes, "scenarios": [s.id for s in scns],
              "notes": notes, "files": {}}
    if out_dir is not None:
        from .atomic import write_text_atomic

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        files = {"benchmark.csv": out / "benchmark.csv", "per_episode.csv": out / "per_episode.csv",
                 "summary.json": out / "summary.json", "report.md": out / "report.md",
                 "benchmark.png": out / "benchmark.png"}
        write_csv_atomic(files["benchmark.csv"], SUMMARY_FIELDS, summary)
        write_csv_atomic(files["per_episode.csv"], EPISODE_FIELDS, episodes)
        write_text_atomic(files["summary.json"], json.dumps(
            _summary_json(env_name, case, scenarios, len(scns), seed, against, headroom, scores), indent=1) + "\n")
        write_text_atomic(files["report.md"], _report(env_name, case, scenarios, len(scns), seed, summary,
                                                    bool(failure_shared), scores, against, notes))
        _plot(summary, files["benchmark.png"], f"{case}, {scenarios} set, {len(scns)} scenarios", scores)
        result["files"] = {k: str(v) for k, v in files.items()}
    return result


def _known_rows(known, runs, ids) -> dict:
    """The ``known`` rows of :func:`run_benchmark` checked and copied (scores recomputed)."""
    if not known:
        return {}
    out = {}
    for name, rows in dict(known).items():
        if name not in runs:
            raise ValueError(f"known: {name!r} is not one of the policies run ({', '.join(runs)})")
        got = [r.get("scenario") for r in rows]
        if got != ids:
            raise ValueError(f"known: the rows of {name!r} are for other scenarios ({len(got)} rows, first "
                             f"{got[:1]}) than this run's ({len(ids)}, first {ids[:1]})")
        out[name] = [{k: v for k, v in r.items() if k != "score"} | {"policy": name} for r in rows]
    return out


def _shown_path(path) -> str:
    """``path`` as a summary records it: a shipped file relative to the package's folder
    (``dgenv/data/...``), another relative to the working folder when it lies inside it, else as
    given (so that results carry no machine's folders)."""
    p = Path(path).resolve()
    for root in (Path(__file__).resolve().parent.parent, Path.cwd().resolve()):
        try:
            return str(p.relative_to(root))
        except ValueError:
            continue
    return str(path)


def _summary_json(env_name, case, set_name, n, seed, against, headroom, scores) -> dict:
    from .score import case_weights

    return {"format": "dgenv-benchmark-summary", "schema_version": SUMMARY_SCHEMA, "env": env_name, "case": case,
            "scenarios": set_name, "episodes": n, "seed": seed, "against": against,
            "headroom": None if headroom is None else _shown_path(headroom),
            "cost_weights": case_weights(case, 5.0).to_dict(), "policies": scores}


def cmd_benchmark(args) -> int:
    """The ``dgenv benchmark`` command (see :func:`add_cli`). Ctrl-C: one line saying that the
    output folder is unchanged (every file is written, atomically, once all policies have run)
    and that a new run starts afresh; exit 130."""
    import sys

    try:
        res = run_benchmark(args.env, args.policies, args.scenarios, args.out, args.n, args.seed, not args.quiet,
                            failure_shared=args.failure_shared, against=args.against,
                            headroom=None if args.headroom == "none" else args.headroom)
    except KeyboardInterrupt:
        print(f"dgenv: interrupted; {args.out} is unchanged (the benchmark writes its files once every policy has "
              f"run): run it again to start afresh", file=sys.stderr)
        return 130
    print(markdown_table(res["summary"]), end="")
    print(score_table(res["scores"], args.against), end="")
    for name, text in res["notes"].items():
        print(f"note: {name}: {text}")
    print(f"wrote {res['files']['report.md']}")
    return 0


def add_cli(sub) -> None:
    """Register ``dgenv benchmark ENV --policies ... --scenarios SET --out DIR [--n N] [--seed S]
    [--failure-shared] [--against POLICY] [--headroom FILE]``."""
    p = sub.add_parser("benchmark", help="run policies on the same frozen scenarios; CSV, markdown table, plot")
    p.add_argument("env", help="environment: case, module (ieee37_3mt_v0) or Gymnasium id")
    p.add_argument("--policies", default=DEFAULT_POLICIES,
                   help=f"comma separated: {', '.join(BUILTIN_POLICIES)}, {LEARNED_HELP} (default: {DEFAULT_POLICIES})")
    p.add_argument("--scenarios", default="test", help="frozen scenario set (default: test)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--n", type=int, default=None, help="only the first N scenarios of the set")
    p.add_argument("--seed", type=int, default=0, help="seed of the random policy, env resets and bootstrap")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--failure-shared", dest="failure_shared", action="store_true",
                   help="environments with the cooperative failure penalty (failure_shared=True, agent_death=False): "
                        "a failure charges every DG of the episode; only the reward/return change")
    p.add_argument("--against", default=ANCHOR,
                   help=f"reference policy of the paired comparison (default: {ANCHOR}, which always runs)")
    p.add_argument("--headroom", default="shipped",
                   help="a dgenv headroom file (DIR/headroom.json) of the same set: the score's oracle anchor "
                        "and an 'oracle' row; default: the shipped file of the task and set, if any; 'none': no "
                        "oracle (the normalised score is not computed)")
    p.set_defaults(func=cmd_benchmark)
