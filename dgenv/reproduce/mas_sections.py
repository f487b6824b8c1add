"""Section 4.4.2 with the reference multi-agent system: "classified and adapted" against "no
controller in the database", and the global agent learning the missing one.

Case ``ieee37_3mt``, the frozen set ``section-4.4.2`` (faults at the first-named bus of lines
1-2, 4-5 and 8-9, 100-200 ms, both clearing modes; each once with every controller stored and
once with none: ``docs/scenarios.md``). For a "missing" scenario the episode runs with the local
agents finding no stored controller; the global agent then designs one by GPSO (a small swarm,
:data:`SWARM`) into a copy of the shipped database, and the episode is run again: the
self-learning loop of sections 3.5 and 4.4 (Appendix E's "design the controllers ... load_con").
"""

from __future__ import annotations

import copy
import os

import numpy as np

from ..scenarios import get_set
from .common import md_table, progress, write_json, write_text

CASE = "ieee37_3mt"
SWARM = dict(n_particles=20, max_iter=10, stall_iter=4)   # the global agent's own defaults: with the
#   5 % damping check, 12 x 5 found nothing feasible in most classes (1-8 % of the box is damped)


def run(out_dir: str, arch: str = "modern", swarm: dict = None, limit: int = None) -> dict:
    """The study; ``limit``: only the first ``limit`` scenarios of the set (smoke tests)."""
    from dgenv.agents_reference import GlobalControlAgent, MASPolicy, mas_env, run_episode, shipped_database

    from ..baselines.classifier import load_shipped

    os.makedirs(out_dir, exist_ok=True)
    scenarios = get_set("section-4.4.2", CASE)[:limit]
    env = mas_env(CASE, scenarios=scenarios)
    clf = {a: load_shipped(CASE, a, arch) for a in env.possible_agents}
    base_db = shipped_database(CASE)
    rows, results = [], []
    for s in progress(scenarios, "section-4.4.2: MAS episodes (GPSO after a missing one)"):
        db = copy.deepcopy(base_db)
        gca = GlobalControlAgent(CASE, db, learn_unknown=True, **dict(SWARM, **(swarm or {})))
        policy = MASPolicy(env, db, clf, gca=gca if s.missing_controllers else None)
        first = run_episode(env, policy, s.id)
        rec = {"scenario": s.id, "mode": dict(s.meta).get("mode"), "database": dict(s.meta).get("database"),
               "j_sum": float(sum(first["j_lca"].values())), "les": sum(first["les"].values()),
               "verdict": first["episode_verdict"],
               "classified": [first["reports"][a]["line"] for a in env.possible_agents]}
        if s.missing_controllers:
            learned = first["learned"]
            rec["learned"] = learned.get("action")
            policy.gca = None
            again = _rerun_with_learned(env, policy, s, run_episode)
            rec.update(j_sum_after=float(sum(again["j_lca"].values())), verdict_after=again["episode_verdict"],
                       les_after=sum(again["les"].values()))
        results.append(rec)
        label = s.id.split("section-4.4.2/")[1]
        rows.append([label, f"{rec['j_sum']:.3g}", str(rec["les"]), rec["verdict"],
                     rec.get("learned", "-"), f"{rec['j_sum_after']:.3g}" if "j_sum_after" in rec else "-",
                     rec.get("verdict_after", "-")])
    checks, text = _report(results, rows)
    write_text(os.path.join(out_dir, "report.md"), text)
    write_json(os.path.join(out_dir, "summary.json"), {"results": results, "checks": checks})
    return {"results": results, "checks": checks}


def _rerun_with_learned(env, policy, s, run_episode):
    """The same disturbance after learning: the designed entries are now the DGs' own."""
    from ..scenarios import Scenario

    learned = Scenario(s.id.replace("/missing", "/found"), s.case, s.disturbances, s.load_scale, s.dispatch_scale,
                       s.substation_x_scale)
    return run_episode(env, policy, next(x for x in env.unwrapped.cfg.scenarios if x.id == learned.id))


def _report(results, rows):
    keep = [r for r in results if r["mode"] == "keep"]
    found = {r["scenario"].replace("/found", ""): r for r in keep if r["database"] == "found"}
    missing = [r for r in keep if r["database"] == "missing"]
    better = [r["j_sum"] > found[r["scenario"].replace("/missing", "")]["j_sum"] * (1 + 1e-3) for r in missing
              if r["scenario"].replace("/missing", "") in found]
    learned = [r["j_sum_after"] < r["j_sum"] for r in missing if "j_sum_after" in r]
    trip_lost = [r["verdict"] != "stable" for r in results if r["mode"] == "trip"]
    checks = {"every scenario ran to a verdict": all(r["verdict"] != "running" for r in results)}
    findings = {
        "line kept: a missing controller costs J (missing > found)": f"{sum(better)} of {len(better)}",
        "line kept: after the global agent learns it, J falls (after < before)": f"{sum(learned)} of {len(learned)}",
        "line opened (PST's trip): episodes lost": f"{sum(trip_lost)} of {len(trip_lost)}",
        "LES sent (scenario: count)": ", ".join(f"{r['scenario'].split('section-4.4.2/')[1]}: {r['les']}"
                                                for r in results if r["les"]) or "none",
    }
    table = md_table(["scenario", "J_LCA sum", "LES", "verdict", "global agent", "J after learning",
                      "verdict after"], rows)
    text = f"""# Section 4.4.2 with the reference multi-agent system

Command: `dgenv reproduce section-4.4.2 --out DIR`. Case `ieee37_3mt`, scenario set
`section-4.4.2` (`docs/scenarios.md`); reference MAS (`docs/agents.md`) with the shipped
classifiers and controller database; for the "missing" scenarios the database has no entry
for any DG, and the global agent designs one after the episode (GPSO, {SWARM['n_particles']}
particles, up to {SWARM['max_iter']} generations), then the disturbance is run again.

{table}

## Findings
""" + "\n".join(f"- {k}: {v}" for k, v in findings.items()) + """

The dissertation (section 4.4.2, Figs. 4.29-4.34): without a stored controller the local agents
disconnect and send LES, the global agent designs, and after adaptation the MTs ride through;
"it was impossible to tolerate such disturbances without adapting the setting of the
controllers". With this suite's standard models and the line kept, the MTs ride through these
faults even without an adapted controller (their CCTs are 0.20-0.62 s), so a missing controller
only raises J_LCA and no LES is sent; the learning loop still lowers J. With the line opened
(PST's clearing) a fault on the trunk islands the MTs with more load than they carry, and no
controller setting saves them: frequency protection ends those episodes. The exception is the
fault near bus 4 with line 4-5 opened, which isolates MT1 and MT2 (the dissertation's words for
this fault): with their stored controllers they ride it through in the island; without them
both local agents see the violation persist, disconnect and send their LES, as in the
dissertation; the global agent's GPSO then finds no setting that keeps the islanded pair inside
the guided constraints, and after restoring the stored entry the episode is stable again.
"""
    return checks, text


# ---------------------------------------------------------------------------------------------
# Shared runner of the MAS reproductions of sections 4.4.1 (ieee37_2mt) and chapter 5 (aens):
# ``dgenv.reproduce.section_4_4_1`` and ``dgenv.reproduce.chapter_5``. Section 4.4.2 above keeps
# its own loop (and its output); these add per-agent records, a CSV, figures and the
# dissertation's claims checked one by one.
# ---------------------------------------------------------------------------------------------

def _tail_dev(res, k) -> float:
    """Largest |speed deviation| (pu, as observed) of agent ``k`` in the episode's last second."""
    t = np.asarray(res["t"], dtype=float)
    dw = np.asarray(res["speed_dev"], dtype=float)[:, k]
    m = (t > t[-1] - 1.0) & np.isfinite(dw)
    return float(np.abs(dw[m]).max()) if m.any() else None


def _agent_record(res, agent, scenario) -> dict:
    rep = res["reports"][agent]
    fc = scenario.fault_class
    named = None if rep["line"] is None else f"{rep['line'][0]}-{rep['line'][1]}"
    return {"j_lca": float(res["j_lca"][agent]), "les": bool(res["les"][agent]), "named": named,
            "confidence": None if rep["confidence"] is None else float(rep["confidence"]), "code": rep["code"],
            "named_right": named is not None and fc is not None and named == f"{fc[0]}-{fc[1]}",
            "recorded": rep["t_on"] is not None, "applied": rep["found"] is not None, "unknown": bool(rep["unknown"]),
            "state": rep["state"], "verdict": res["verdict"][agent],
            "tail_dev": _tail_dev(res, list(res["reports"]).index(agent))}


def _episode_record(res, scenario, agents) -> dict:
    return {"agents": {a: _agent_record(res, a, scenario) for a in agents},
            "j_sum": float(sum(res["j_lca"][a] for a in agents)), "les": int(sum(bool(res["les"][a]) for a in agents)),
            "verdict": res["episode_verdict"], "t_end": float(res["t"][-1])}


def run_mas_set(set_name: str, case: str, *, arch: str = "modern", swarm: dict = None, limit: int = None,
                gca_options: dict = None, env_options: dict = None, traces=lambda s: False, data_dir=None) -> list:
    """Every scenario of the frozen set ``set_name`` of ``case`` (the first ``limit``) under the
    reference MAS with the shipped classifiers (``arch``) and controller database: for a
    "missing" scenario the local agents find no stored controller, the global agent (GPSO,
    :data:`SWARM` updated by ``swarm``, ``gca_options`` for :class:`GlobalControlAgent`) designs
    after the episode into a copy of the database, and the disturbance is run again with every
    entry readable (the scenario's "found" twin). One record per scenario; ``traces(s)``: keep
    the speed deviations of that scenario's runs (``"traces"``) for the figures; ``env_options``:
    passed to :func:`dgenv.agents_reference.mas_env` (e.g. ``f_limits_hz``); ``data_dir``: read the
    classifiers and the database (the shipped file names) from there instead of ``dgenv/data``."""
    import time

    from dgenv.agents_reference import GlobalControlAgent, MASPolicy, mas_env, run_episode, shipped_database

    from ..baselines.classifier import load_shipped

    full = get_set(set_name, case)
    chosen = full[:limit]
    by_id = {s.id: s for s in full}
    twin = {s.id: by_id[s.id.replace("/missing", "/found")] for s in chosen if s.missing_controllers}
    listed = {}
    for s in list(chosen) + list(twin.values()):
        listed.setdefault(s.id, s)
    env = mas_env(case, scenarios=tuple(listed.values()), **(env_options or {}))
    agents = list(env.possible_agents)
    if data_dir is None:
        clf = {a: load_shipped(case, a, arch) for a in agents}
        base_db = shipped_database(case)
    else:
        from dgenv.agents_reference.mas import SHIPPED_DB

        from ..baselines.classifier import load_classifier, shipped_path
        from ..baselines.controller_db import ControllerDB

        clf = {a: load_classifier(os.path.join(data_dir, os.path.basename(shipped_path(case, a, arch))))
               for a in agents}
        base_db = ControllerDB.load(os.path.join(data_dir, SHIPPED_DB[case]), case=case)
    out = []
    for s in progress(chosen, f"{set_name}: MAS episodes (GPSO after a missing one)"):
        t0 = time.perf_counter()
        db = copy.deepcopy(base_db)
        gca = GlobalControlAgent(case, db, learn_unknown=True, **dict(SWARM, **(swarm or {})), **(gca_options or {}))
        policy = MASPolicy(env, db, clf, gca=gca if s.missing_controllers else None)
        first = run_episode(env, policy, s.id)
        meta, fc = dict(s.meta), s.fault_class
        rec = {"scenario": s.id, "label": s.id.split(f"{set_name}/")[1], "line": f"{fc[0]}-{fc[1]}",
               "duration_ms": int(round(1000 * (s.t_cleared - s.t_disturbance))), "mode": meta.get("mode"),
               "database": meta.get("database"), "paper": bool(meta.get("paper")), "cct_s": meta.get("cct_s"),
               "band": s.tags[0] if s.tags else None, "missing": list(s.missing_controllers)}
        rec.update(_episode_record(first, s, agents))
        if traces(s):
            rec["traces"] = {"first": {"t": first["t"], "speed_dev": first["speed_dev"]}}
        if s.missing_controllers:
            learned = first["learned"] or {}
            rec["learned"] = learned.get("action")
            rec["designed"] = learned.get("designed", [])
            rec["ges"] = bool(learned.get("ges"))
            rec["gca_J"], rec["gca_J_before"] = learned.get("J"), learned.get("J_before")
            policy.gca = None
            again = run_episode(env, policy, twin[s.id].id)
            rec["after"] = _episode_record(again, s, agents)
            if traces(s):
                rec["traces"]["after"] = {"t": again["t"], "speed_dev": again["speed_dev"]}
        rec["wall_s"] = round(time.perf_counter() - t0, 2)
        out.append(rec)
    return out


def _fmt_j(x) -> str:
    return f"{x:.3g}"


def _verdict(ep) -> str:
    return ep["verdict"] if ep["verdict"] == "stable" else f"{ep['verdict']} at {ep['t_end']:.2f} s"


def result_rows(results, agents) -> list:
    """Markdown rows: one per scenario (``*``: the dissertation's printed clearing time)."""
    rows = []
    for r in results:
        ag = r["agents"]
        named = " / ".join("-" if ag[a]["named"] is None else f"{ag[a]['named']} ({ag[a]['confidence']:.2f})"
                           for a in agents)
        verdict = _verdict(r)
        after = r.get("after")
        rows.append([r["line"], f"{r['duration_ms']} ms{' *' if r['paper'] else ''}", r["mode"], r["database"],
                     " / ".join(_fmt_j(ag[a]["j_lca"]) for a in agents),
                     " / ".join("on" if ag[a]["les"] else "off" for a in agents), named, verdict,
                     r.get("learned") or "-",
                     " / ".join(_fmt_j(after["agents"][a]["j_lca"]) for a in agents) if after else "-",
                     _verdict(after) if after else "-"])
    return rows


RESULT_HEADER = ("line", "clearing", "line cleared", "database", "J_LCA ({agents})", "LES", "line named (confidence)",
                 "verdict", "global agent", "J_LCA after learning", "verdict after")


def result_table(results, agents) -> str:
    head = [h.format(agents=" / ".join(agents)) for h in RESULT_HEADER]
    return md_table(head, result_rows(results, agents))


def write_agent_csv(path, results, agents) -> None:
    """One row per scenario, run (``first``; ``after`` learning for the missing ones) and agent."""
    import csv
    import io

    cols = ["scenario", "line", "duration_ms", "mode", "database", "paper", "run", "agent", "j_lca", "les",
            "named_line", "confidence", "code", "named_right", "stored_setting_applied", "agent_state",
            "agent_verdict", "tail_speed_dev_pu", "episode_verdict", "episode_t_end_s", "global_agent"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in results:
        for run, ep in (("first", r), ("after", r.get("after"))):
            if ep is None:
                continue
            for a in agents:
                x = ep["agents"][a]
                w.writerow([r["scenario"], r["line"], r["duration_ms"], r["mode"], r["database"], int(r["paper"]),
                            run, a, f"{x['j_lca']:.8g}", int(x["les"]), x["named"] or "",
                            "" if x["confidence"] is None else f"{x['confidence']:.4f}",
                            "" if x["code"] is None else x["code"], int(x["named_right"]), int(x["applied"]),
                            x["state"], x["verdict"], "" if x["tail_dev"] is None else f"{x['tail_dev']:.3g}",
                            ep["verdict"], f"{ep['t_end']:.3f}",
                            (r.get("learned") or "") if run == "first" else ""])
    write_text(path, buf.getvalue())


def plot_speeds(path, results, agents, title) -> bool:
    """Speed deviation of every agent in the runs that kept traces: one panel per (line, mode);
    found (solid), missing (dashed), after learning (dotted). False when nothing to plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    have = [r for r in results if "traces" in r]
    if not have:
        return False
    panels = list(dict.fromkeys((r["line"], r["duration_ms"], r["mode"]) for r in have))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.6), squeeze=False, sharey=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, key in zip(axes[0], panels):
        for r in (r for r in have if (r["line"], r["duration_ms"], r["mode"]) == key):
            runs = [("first", "-" if r["database"] == "found" else "--", r["database"])]
            if "after" in r["traces"]:
                runs.append(("after", ":", "after learning"))
            for run, style, label in runs:
                tr = r["traces"][run]
                dw = np.asarray(tr["speed_dev"], dtype=float)
                for k, a in enumerate(agents):
                    ax.plot(tr["t"], dw[:, k], style, color=colors[k % len(colors)], lw=1.1,
                            label=f"{a} {label}")
        ax.set_title(f"line {key[0]}, {key[1]} ms, line {key[2]}", fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("speed deviation (pu, as observed: clipped at 0.1)", fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6)
    return _save_figure(fig, path, title)


def plot_j_vs_clearing(path, results, agents, title) -> bool:
    """J_LCA (sum over the agents) against the clearing time, per line and clearing mode; open
    markers where the episode was lost (J then counts only until the loss)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not results:
        return False
    modes = list(dict.fromkeys(r["mode"] for r in results))
    fig, axes = plt.subplots(1, len(modes), figsize=(5.2 * len(modes), 3.8), squeeze=False)
    for ax, mode in zip(axes[0], modes):
        for line in dict.fromkeys(r["line"] for r in results):
            for db, style in (("found", "-o"), ("missing", "--s")):
                rs = sorted((r for r in results if r["mode"] == mode and r["line"] == line and r["database"] == db),
                            key=lambda r: r["duration_ms"])
                if not rs:
                    continue
                x = [r["duration_ms"] for r in rs]
                y = [max(r["j_sum"], 1e-9) for r in rs]
                (ln,) = ax.plot(x, y, style, label=f"{line} {db}", ms=5)
                lost = [(xi, yi) for xi, yi, r in zip(x, y, rs) if r["verdict"] != "stable"]
                if lost:
                    ax.plot(*zip(*lost), "x", color="k", ms=8)
        ax.set_yscale("log")
        ax.set_xlabel("fault duration (ms)")
        ax.set_ylabel(f"J_LCA, sum over {', '.join(agents)} (pu^2 s)")
        ax.set_title(f"line {mode} (x: episode lost)", fontsize=9)
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=6)
    return _save_figure(fig, path, title)


def stable(ep) -> bool:
    """Whether an episode record ended stable (None: not run)."""
    return ep is not None and ep["verdict"] == "stable"


def scenario_key(r) -> str:
    """``line/duration ms/mode`` of a result row (the report's short name)."""
    return f"{r['line']}/{r['duration_ms']}ms/{r['mode']}"


def split_results(results) -> tuple:
    """``(paper, missing, found, missing printed, found printed)`` rows of a MAS study."""
    paper = [r for r in results if r["paper"]]
    return (paper, [r for r in results if r["database"] == "missing"],
            [r for r in results if r["database"] == "found"],
            [r for r in paper if r["database"] == "missing"], [r for r in paper if r["database"] == "found"])


def cct_text(v) -> str:
    if v == "inf" or v == float("inf"):
        return "none: stable at every clearing tried, to 1 s"
    return f"{1000 * v:.0f} ms" if v > 0 else "none: lost at any clearing"


def ccts(results) -> str:
    """The critical clearing times of the rows' (line, mode) pairs, as text."""
    c = {}
    for r in results:
        v = r.get("cct_s")
        if isinstance(v, (int, float)) or v == "inf":
            c[(r["line"], r["mode"])] = v
    return ", ".join(cct_text(v) + f" ({k[0]}, line {k[1]})" for k, v in sorted(c.items())) or "n/a"


def _save_figure(fig, path, title) -> bool:
    import matplotlib.pyplot as plt

    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


CLASSIFIED_AND_ADAPTED = ("Classified and adapted: the disturbance is classified by the neural network, the local "
                          "agents adapt the controller, and both local and global goals are satisfied")


def adaptation_measures(found_paper, agents) -> tuple:
    """``(applied, text)`` for the "classified and adapted" finding: per printed scenario with a
    stored controller whether every agent applied its stored setting, and the measured line
    naming and application shares as text."""
    right = {a: [r["agents"][a]["named_right"] for r in found_paper] for a in agents}
    applied = [all(r["agents"][a]["applied"] for a in agents) for r in found_paper]
    text = ("printed scenarios: line named right by " + ", ".join(f"{a} {share(v)}" for a, v in right.items())
            + f"; stored setting applied by both in {share(applied)}")
    return applied, text


def stored_vs_fixed(missing, found) -> tuple:
    """The "with the MAS no longer a problem" comparison: ``(pairs, lower, learned, gain)``.

    ``pairs``: (stored controllers, fixed PSS) results of the same scenario (:func:`scenario_key`),
    both stable; ``lower``: whether the stored setting's J_LCA is not above the fixed PSS's;
    ``learned``: whether the global agent's learned setting lowers it (pairs stable after
    learning); ``gain``: text " (J_LCA change min to max %)", or "" without pairs."""
    pairs = []
    for r in missing:
        f = next((x for x in found if scenario_key(x) == scenario_key(r)), None)
        if f is not None and stable(f) and stable(r):
            pairs.append((f, r))
    lower = [f["j_sum"] <= m["j_sum"] for f, m in pairs]
    learned = [m["after"]["j_sum"] < m["j_sum"] for _, m in pairs if stable(m.get("after"))]
    pct = [100 * (f["j_sum"] / m["j_sum"] - 1) for f, m in pairs if m["j_sum"] > 0]
    gain = f" (J_LCA change {min(pct):+.1f} to {max(pct):+.1f} %)" if pct else ""
    return pairs, lower, learned, gain


def write_outputs(out_dir: str, text: str, results, claims, checks, meta: dict) -> dict:
    """Write a MAS study's ``report.md`` and ``summary.json`` (``meta``, then the results without
    their traces, the findings and the checks); return what the study's ``run`` returns."""
    write_text(os.path.join(out_dir, "report.md"), text)
    slim = [{k: v for k, v in r.items() if k != "traces"} for r in results]
    write_json(os.path.join(out_dir, "summary.json"), {**meta, "results": slim, "findings": claims, "checks": checks})
    return {"results": slim, "findings": claims, "checks": checks}


def claim(text: str, source: str, holds, measured: str, explanation: str = "") -> dict:
    """One of the dissertation's findings: ``holds`` True, False, or None (not tested here)."""
    return {"claim": text, "source": source, "holds": holds, "measured": measured, "explanation": explanation}


def claims_table(claims) -> str:
    mark = {True: "holds", False: "does not hold", None: "not tested"}
    return md_table(["#", "the dissertation's finding", "where", "here", "measured", "why not / note"],
                    [[k + 1, c["claim"], c["source"], mark[c["holds"]], c["measured"], c["explanation"] or "-"]
                     for k, c in enumerate(claims)])


def pipeline_checks(results, claims) -> dict:
    """What the CLI's exit status reflects: the run itself, and an explanation for every
    finding that does not hold (the findings themselves are ``claims``)."""
    checks = {"every scenario ran to a verdict": bool(results) and all(
        r["verdict"] != "running" and r.get("after", {"verdict": "x"})["verdict"] != "running" for r in results),
              "J_LCA finite and non-negative everywhere": all(
        np.isfinite(x["j_lca"]) and x["j_lca"] >= 0 for r in results for ep in (r, r.get("after")) if ep
        for x in ep["agents"].values()),
              "every finding that does not hold is explained": all(c["explanation"] for c in claims
                                                                    if c["holds"] is False)}
    return checks


def share(xs) -> str:
    xs = list(xs)
    return f"{sum(bool(x) for x in xs)} of {len(xs)}"


def misses(results, agents) -> str:
    """The classification misses of the episodes, e.g. ``G_S: 1-2 unrecognised x20``."""
    from collections import Counter

    c = Counter()
    for r in results:
        for a in agents:
            x = r["agents"][a]
            if x["recorded"] and not x["named_right"]:
                c[(a, r["line"], x["named"] or "unrecognised")] += 1
    return "; ".join(f"{a}: {line} {'named ' + got if got != 'unrecognised' else got} x{n}"
                     for (a, line, got), n in sorted(c.items())) or "none"
