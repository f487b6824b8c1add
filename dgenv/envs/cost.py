"""The benchmark's episode cost: lost generation, energy not served, J_LCA and ride-through trips.

One number per episode, in kWh-equivalent, that a controller should make small and that
giving up cannot make small. It is the score's cost (:mod:`dgenv.score`) and, per control
interval, the reward of the v1 tasks. Every term is charged to the horizon ``H``:

``cost = w_gen * E_gen + w_ens * E_ns + sum_i min(w_j * J_i, w_gen * P0_i * H)``
``+ sum over trips inside the ride-through region of w_gen * P0_i * H``

- ``E_gen`` (kWh): generation lost, ``sum_i P0_i * T_off,i`` with ``P0_i`` DG ``i``'s real power at
  the episode's start and ``T_off,i`` the time from its disconnection to the horizon. A failure
  (loss of synchronism, voltage collapse, frequency out of range, divergence) at ``t_f`` loses
  every DG still connected from ``t_f`` (protection would clear a collapsed or out-of-step
  unit), so a failure is charged like a disconnection of everything left, to the horizon.
- ``E_ns`` (kWh): load energy not served, ``sum_b P_b * T_dead,b`` over the load buses (motors
  included) whose island has no source (no infinite bus and no connected DG), counted every
  control interval from the network's switching state, and from a failure at ``t_f`` on, every
  load of an island without the infinite bus (a blackout). Voltage depressions during a fault
  are not counted (the same for every policy). ``w_ens = 10`` per kWh: an interrupted customer
  is valued well above the generation lost (value-of-lost-load estimates are 50-200 times the
  energy price; 10 is deliberately conservative so that the DG terms still matter).
- ``J_LCA`` (pu^2 s): ``sum_i integral (omega_i - 1)^2 dt`` while connected (dissertation
  eq. 4.7). ``w_j`` converts it with the environments' own exchange rate between speed deviation
  and offline time (``w_speed / w_offline`` of :mod:`dgenv.envs.reward`: 1e4 s per pu^2 s on the
  feeders, 200 on the ship) at the case's mean DG dispatch: ``w_j = (w_speed / w_offline) *
  mean_i P0_i / 3600`` kWh per pu^2 s. A DG's J term is capped at its whole-horizon generation
  ``w_gen * P0_i * H``: a DG cannot cost more by its swings than losing it would. Without the cap
  an island whose frequency drifts for seconds before its protection clears it (``(omega - 1)^2``
  of 0.05^2 for 3 s: 0.0075 pu^2 s, 2.6 kWh-eq. on ``ieee37_3mt``, five times the DGs' whole
  generation) made tripping everything at the onset the cheapest schedule on average.
- Ride-through trips: a disconnection ordered while the DG's terminal voltage and frequency lie
  in a region where IEEE Std 1547-2018 (abnormal operating performance Category III, Tables 16
  and 19) requires the DG to ride through costs its whole-horizon generation once more,
  ``P0_i * H``. A trip is permitted (no charge) only when the voltage is above 1.20 pu (cease to
  energise), or has been held below 0.50 pu for 1 s, below 0.70 pu for 10 s, below 0.88 pu for
  20 s or above 1.10 pu for 12 s (Table 16's minimum ride-through times), or the frequency is
  outside 57.0-61.8 Hz (Table 19's mandatory-operation band, scaled to the case's nominal
  frequency). Within a 5 s episode that leaves, in practice: trips at above 1.2 pu, trips after
  a second below 0.5 pu, and trips out of a frequency excursion.

Failures are not charged beyond what they lose: what makes a failure expensive is the generation
and load it takes with it, the same currency as a trip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

W_GEN = 1.0                 # per kWh of DG generation lost
W_ENS = 10.0                # per kWh of load energy not served
#: IEEE 1547-2018 Category III voltage ride-through (Table 16): (threshold pu, side, minimum ride-through s)
RIDE_THROUGH_V = ((0.50, "below", 1.0), (0.70, "below", 10.0), (0.88, "below", 20.0), (1.10, "above", 12.0))
V_CEASE = 1.20              # above: cease to energise, a trip is permitted at once
F_RIDE_THROUGH_HZ = (57.0, 61.8)   # Table 19, at 60 Hz nominal: outside it a trip is permitted
KWH_PER_MWS = 1.0 / 3.6


@dataclass(frozen=True)
class CostWeights:
    """Weights of :func:`episode_cost` (module docstring): ``w_gen``, ``w_ens`` per kWh, ``w_j``
    kWh per pu^2 s, ``rt_trip_s`` s of the DG's power charged for a trip inside the ride-through
    region (the horizon)."""

    w_gen: float
    w_ens: float
    w_j: float
    rt_trip_s: float

    def to_dict(self) -> dict:
        return {"w_gen": self.w_gen, "w_ens": self.w_ens, "w_j_kwh_per_pu2s": self.w_j, "rt_trip_s": self.rt_trip_s}


def cost_weights(case: str, p0_mw, horizon: float) -> CostWeights:
    """The weights for ``case`` with DG dispatch ``p0_mw`` (MW, one per DG) and ``horizon`` s."""
    from .reward import default_weights

    if not np.isfinite(horizon) or horizon <= 0:
        raise ValueError(f"horizon: must be a positive number of seconds, got {horizon!r}")
    w = default_weights(case)
    p = np.asarray(p0_mw, dtype=float)
    mean_mw = float(np.mean(np.maximum(p, 0.0))) if p.size else 0.0
    return CostWeights(W_GEN, W_ENS, (w.w_speed / w.w_offline) * mean_mw * KWH_PER_MWS, float(horizon))


def nominal_dg_mw(case: str) -> np.ndarray:
    """Real power (MW) of every power-flow generator not at an infinite bus, at the nominal point."""
    from ..scenarios import system_for

    s = system_for(case)
    inf = {s.net.bus_ids[i] for i in s.infinite_bus}
    return np.array([s.pf.gen_s[r["idx"]].real * s.case.mva for m in ("PV", "Slack") for r in s.case.records(m)
                     if r["bus"] not in inf])


def case_weights(case: str, horizon: float) -> CostWeights:
    """The cost weights of ``case`` (fixed per case: ``w_j`` at the nominal dispatch)."""
    return cost_weights(case, nominal_dg_mw(case), horizon)


def trip_permitted(v_pu: float, held_s, f_hz: float, f_nominal_hz: float) -> bool:
    """Whether IEEE 1547-2018 Category III lets a DG trip now (module docstring).

    ``v_pu``: terminal voltage now; ``held_s``: for each row of :data:`RIDE_THROUGH_V`, the time
    (s) the voltage has been continuously beyond that row's threshold; ``f_hz``: the DG's
    frequency now, ``f_nominal_hz`` the case's nominal frequency.
    """
    if not np.isfinite(v_pu) or v_pu > V_CEASE:
        return True
    scale = f_nominal_hz / 60.0
    if not F_RIDE_THROUGH_HZ[0] * scale <= f_hz <= F_RIDE_THROUGH_HZ[1] * scale:
        return True
    return any(h >= t_min - 1e-9 for h, (_, _, t_min) in zip(held_s, RIDE_THROUGH_V))


def update_held(held: np.ndarray, v: np.ndarray, period: float) -> None:
    """Advance the continuous-violation timers ``held`` (``(..., len(RIDE_THROUGH_V))``, s) by one
    voltage sample ``v`` (pu, shape ``held.shape[:-1]``) taken ``period`` s after the last."""
    for j, (limit, side, _) in enumerate(RIDE_THROUGH_V):
        bad = v < limit if side == "below" else v > limit
        held[..., j] = np.where(bad, held[..., j] + period, 0.0)


def dead_load_mw(system, cond) -> float:
    """Load (MW, motors included) on buses whose island has no source in network state ``cond``
    (a ``Condition`` of :mod:`dgenv.sim.system`: lines, load scales and machines switched in)."""
    labels = system.islands(cond.line_on)
    gen_on = np.array(cond.gen_on, dtype=bool)
    live = set(labels[system.infinite_bus].tolist()) | set(labels[system.gen_bus[gen_on]].tolist())
    return _load_mw(system, cond, lambda i: labels[i] not in live)


def blackout_load_mw(system, cond) -> float:
    """Load (MW) of every island without the infinite bus in ``cond`` (what a failure there loses)."""
    labels = system.islands(cond.line_on)
    grid = set(labels[system.infinite_bus].tolist())
    return _load_mw(system, cond, lambda i: labels[i] not in grid)


def remaining_load_mws(entry, b: int, left: float, load_mw) -> float:
    """MW s of the load ``load_mw(system, condition)`` of scenario ``b`` of ``entry`` from now to
    ``left`` s ahead, following the scenario's pending line, load and machine switching."""
    sim, sys_ = entry.sim, entry.system
    t, t_end = sim.t, sim.t + left
    cond, total = sim._cond[b], 0.0
    for t_a, act in sim._pending[b]:
        if act[0] not in ("line", "load", "gen"):
            continue
        if t_a >= t_end:
            break
        if t_a > t:
            total += load_mw(sys_, cond) * (t_a - t)
            t = t_a
        cond = sys_.apply(cond, act)
    return total + load_mw(sys_, cond) * max(t_end - t, 0.0)


def _load_mw(system, cond, dead) -> float:
    mva = system.case.mva
    scale = cond.load_scale
    total = 0.0
    for ld in system.case.records("PQ"):
        i = system.net.bus_index[ld["bus"]]
        if dead(i):
            total += max(float(ld["p0"]), 0.0) * float(scale[i]) * mva
    return total


def j_cost_kwh(j_per_dg, p0_mw, weights: CostWeights) -> np.ndarray:
    """Each DG's J term, kWh-eq.: ``min(w_j * J_i, w_gen * P0_i * H)`` (``J_i`` pu^2 s, ``P0_i`` MW;
    arrays over the DGs, or with leading batch axes)."""
    j = np.asarray(j_per_dg, dtype=float)
    cap = weights.w_gen * np.maximum(np.asarray(p0_mw, dtype=float), 0.0) * weights.rt_trip_s * KWH_PER_MWS
    return np.minimum(weights.w_j * j, cap)


def episode_cost(terms: dict, weights: CostWeights) -> float:
    """The cost (kWh-equivalent) of an episode's ``terms``: ``e_gen_kwh``, ``e_ns_kwh``,
    ``j_cost_kwh`` (the capped J terms summed over the DGs, :func:`j_cost_kwh`) and
    ``rt_trip_kwh`` (the summed ``P0_i * rt_trip_s`` of the trips inside the ride-through region,
    kWh)."""
    return float(weights.w_gen * (terms["e_gen_kwh"] + terms["rt_trip_kwh"]) + weights.w_ens * terms["e_ns_kwh"]
                 + terms["j_cost_kwh"])
