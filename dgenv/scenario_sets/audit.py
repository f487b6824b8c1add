"""Open-loop check of scenarios: simulate them with the case's fixed controllers, no agent.

Scenarios are grouped by operating point; each group runs as one batched
:class:`~dgenv.sim.engine.Simulator` on :func:`dgenv.scenarios.system_for` of that point, with
each scenario's events added to its own batch slot. The verdict is
:func:`dgenv.metrics.verdict` (island aware) at ``t_end``. Missing controllers are not
modelled here: without agents every DG keeps its fixed controller.
"""

from __future__ import annotations

from collections import defaultdict

from ..metrics import verdict
from ..scenarios import system_for
from ..sim.engine import Simulator
from .calibration import RECORD_S, T_END


def open_loop_verdicts(scenarios, t_end: float = T_END, chunk: int = 256) -> list:
    """The verdict dict of each scenario (same order), simulated open loop to ``t_end`` s."""
    groups = defaultdict(list)
    for k, scn in enumerate(scenarios):
        groups[scn.operating_point].append(k)
    out = [None] * len(scenarios)
    for op, members in groups.items():
        system = system_for(*op)
        probe = Simulator(system, record="none")
        every = max(1, int(round(RECORD_S / probe.dt)))
        for start in range(0, len(members), chunk):
            part = members[start:start + chunk]
            sim = Simulator(system, batch=len(part), dt=probe.dt, record="gens", record_every=every)
            for b, k in enumerate(part):
                sim.add_events(scenarios[k].sim_events(system.net), scenarios=[b])
            traj = sim.run(t_end)
            for b, k in enumerate(part):
                out[k] = verdict(sim, traj, b)
    return out
