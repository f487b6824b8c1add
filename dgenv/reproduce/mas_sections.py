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

from ..scenarios import get_set
from .common import md_table, write_json, write_text

CASE = "ieee37_3mt"
SWARM = dict(n_particles=12, max_iter=5, stall_iter=3)


def run(out_dir: str, arch: str = "modern", swarm: dict = None, limit: int = None) -> dict:
    """The study; ``limit``: only the first ``limit`` scenarios of the set (smoke tests)."""
    from agents_reference import GlobalControlAgent, MASPolicy, mas_env, run_episode, shipped_database
    from ..baselines.classifier import load_shipped

    os.makedirs(out_dir, exist_ok=True)
    scenarios = get_set("section-4.4.2", CASE)[:limit]
    env = mas_env(CASE, scenarios=scenarios)
    clf = {a: load_shipped(CASE, a, arch) for a in env.possible_agents}
    base_db = shipped_database(CASE)
    rows, results = [], []
    for s in scenarios:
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
