"""The v1 reward: the episode cost of :mod:`dgenv.envs.cost`, charged control interval by interval.

The episode cost (kWh-equivalent, :func:`dgenv.envs.cost.episode_cost`) is split into terms of
each agent's own DG and terms of the team, and each interval's increment is charged as

``r_i = -(own_i + team) / reward_scale``

- **own_i**: ``w_gen * P0_i * (H - t)`` when DG ``i`` disconnects at ``t`` (its generation lost
  to the horizon ``H``), ``- w_gen * P0_i * (H - t)`` back when it reconnects at ``t`` (so the
  sum is ``w_gen * P0_i * T_off,i``); the increment of its J term ``min(w_j * J_LCA,i, w_gen *
  P0_i * H)`` (:func:`dgenv.envs.cost.j_cost_kwh`: J counted while connected, capped at the DG's
  whole-horizon generation); ``w_gen * P0_i * H`` once more when a disconnection was ordered
  inside the ride-through region (:func:`dgenv.envs.cost.trip_permitted` false, IEEE 1547-2018
  Category III, judged on the last voltage and frequency samples before the order and the
  timers of :func:`dgenv.envs.cost.update_held`, which restart while the DG is disconnected;
  the J cap, the timers and the trip rule are evaluated over the batch by compiled
  equivalents of the cost module's functions (:mod:`dgenv.envs.core_v1_kernels`), tested equal to them).
- **team**, charged to every agent: ``w_ens * P_dead * T`` (the load of islands without a source,
  :func:`dgenv.envs.cost.dead_load_mw`, in the switching state at the interval's end), and
  when the episode ends at ``t_e < H``: after a failure ``w_gen * sum P0_i (H - t_e)`` over the
  DGs still connected plus ``w_ens`` times the load of the islands without the infinite bus
  (:func:`dgenv.envs.cost.blackout_load_mw`) to the horizon; after another early end the load
  not served to the horizon. Both follow the scenario's switching still pending (a fault still
  to be cleared by opening its line changes the islands).

So ``sum_i own_i + team`` summed over the episode is the episode cost (the centralised views'
reward is minus its increment / ``reward_scale``), while each agent's return is minus its own
terms and the whole team's. ``P0_i`` is DG ``i``'s real power at the episode's start (MW, at
least 0); the weights are the benchmark's (:func:`dgenv.envs.cost.case_weights`: ``cost_weights``
at the case's nominal dispatch, fixed per case).
"""

from __future__ import annotations

import numpy as np

from ..cases.profiles import PROFILES
from . import core_v1_kernels as kernels_v1
from .cost import (
    F_RIDE_THROUGH_HZ,
    KWH_PER_MWS,
    RIDE_THROUGH_V,
    V_CEASE,
    blackout_load_mw,
    case_weights,
    dead_load_mw,
    remaining_load_mws,
)

#: default kWh-equivalent per reward unit (a typical episode return of 1-10 in magnitude), per
#: case (``CaseProfile.reward_scale``, :data:`dgenv.cases.profiles.PROFILES`)
REWARD_SCALE = {case: p.reward_scale for case, p in PROFILES.items()}
TERMS = ("e_gen_kwh", "e_ns_kwh", "j_lca", "j_cost_kwh", "rt_trip_kwh")


def default_reward_scale(case: str) -> float:
    """The default ``reward_scale`` of ``case`` (kWh per reward unit)."""
    return REWARD_SCALE.get(case.split("@")[0], 0.05)


class CostLedger:
    """The episode-cost terms of ``n`` slots of ``A`` agents, and each interval's charges.

    ``terms[name]``: ``(n,)`` running totals of :data:`TERMS` (the inputs of ``episode_cost``);
    ``own``: ``(n, A)`` running own-term cost per agent; ``team``: ``(n,)`` running team cost;
    ``step_own`` / ``step_team``: the last interval's (kWh-equivalent).
    """

    def __init__(self, case: str, n: int, A: int, horizon: float, interval: float, fn_hz):
        self.n, self.A = int(n), int(A)
        self.horizon, self.T = float(horizon), float(interval)
        self.fn = np.asarray(fn_hz, dtype=float)
        self.weights = case_weights(case, horizon)
        self.p0 = np.zeros((n, A))                        # MW
        self.held = np.zeros((n, A, len(RIDE_THROUGH_V)))
        self.jcost = np.zeros((n, A))
        self.terms = {k: np.zeros(n) for k in TERMS}
        self.own = np.zeros((n, A))
        self.team = np.zeros(n)
        self.step_own = np.zeros((n, A))
        self.step_team = np.zeros(n)
        self._memo = {}
        self._limits = np.array([r[0] for r in RIDE_THROUGH_V])
        self._below = np.array([r[1] == "below" for r in RIDE_THROUGH_V])
        self._t_min = np.array([r[2] for r in RIDE_THROUGH_V])
        self._f_band = np.array(F_RIDE_THROUGH_HZ, dtype=float)

    def reset(self, idx, p0_mw) -> None:
        """Episode starts in slots ``idx`` with DG powers ``p0_mw`` (``(len(idx), A)``, MW)."""
        idx = np.asarray(idx, dtype=np.int64)
        self.p0[idx] = np.maximum(p0_mw, 0.0)
        self.held[idx] = 0.0
        self.jcost[idx] = 0.0
        for v in self.terms.values():
            v[idx] = 0.0
        self.own[idx] = 0.0
        self.team[idx] = 0.0

    def switching(self, idx, disc, reco, t, v_pu, f_hz) -> None:
        """Charges of the breaker actions ordered at ``t`` (``(n,)`` s, the interval's start):
        ``disc``, ``reco`` ``(n, A)`` bool; ``v_pu``, ``f_hz`` ``(n, A)`` the DGs' last terminal
        voltage and frequency samples. Starts this interval's charges (compiled,
        :func:`dgenv.envs.core_v1_kernels.switching_charges`)."""
        self.step_own[idx] = 0.0
        self.step_team[idx] = 0.0
        if not (disc.any() or reco.any()):
            return
        w = self.weights
        kernels_v1.switching_charges(idx, disc, reco, t, v_pu, f_hz, self.fn, self.held, self.p0, self.horizon,
                                     KWH_PER_MWS, w.w_gen, w.rt_trip_s, V_CEASE, self._f_band, self._t_min,
                                     self.step_own, self.terms["e_gen_kwh"], self.terms["rt_trip_kwh"])

    def dead_mw(self, entry, bs) -> np.ndarray:
        """Load (MW) of islands without a source in the present network state of slots ``bs``
        of ``entry`` (memoised per network state: a table over the Simulator's state pool)."""
        sim = entry.sim
        cur = sim._cur[bs]
        tab = getattr(entry, "v1_dead", None)
        top = int(cur.max()) + 1 if len(bs) else 0
        if tab is None or tab.size < top:
            grown = np.full(max(top, 8, 0 if tab is None else 2 * tab.size), np.nan)
            if tab is not None:
                grown[:tab.size] = tab
            tab = entry.v1_dead = grown
        out = tab[cur]
        miss = np.isnan(out)
        if miss.any():
            for i in np.flatnonzero(miss):
                k = int(cur[i])
                if np.isnan(tab[k]):
                    tab[k] = dead_load_mw(entry.system, sim._cond[int(bs[i])])
            out = tab[cur]
        return out

    def charge_interval(self, idx, dead_mw, j_lca, win, new: int, period: float, connected) -> None:
        """This interval's J and dead-load charges for slots ``idx`` (compiled,
        :func:`dgenv.envs.core_v1_kernels.charge_interval`): ``dead_mw`` ``(n,)`` MW, ``j_lca`` ``(n, A)``
        the DGs' J so far, ``win`` the observation windows (the last ``new`` voltage samples,
        ``period`` s apart, advance the ride-through timers), ``connected`` ``(n, A)`` after the
        interval's switching."""
        w = self.weights
        kernels_v1.charge_interval(idx, dead_mw, j_lca, self.p0, w.w_j, w.w_gen * w.rt_trip_s * KWH_PER_MWS, w.w_ens,
                                   KWH_PER_MWS, self.T, win, int(new), float(period), self._limits, self._below,
                                   connected, self.held, self.jcost, self.step_own, self.step_team,
                                   self.terms["e_ns_kwh"], self.terms["j_lca"], self.terms["j_cost_kwh"])

    def charge_end(self, entries, bs, left, failed, connected) -> None:
        """The rest of the horizon of the episodes that ended early in slots ``bs`` (``entries``
        their Simulator entries; ``left`` ``(len,)`` s to the horizon, ``failed`` ``(len,)``
        bool, ``connected`` ``(len, A)``)."""
        w = self.weights
        gen = (self.p0[bs] * connected).sum(axis=1) * np.where(failed, left, 0.0) * KWH_PER_MWS
        self.terms["e_gen_kwh"][bs] += gen
        self.step_team[bs] += w.w_gen * gen
        for e, b, t_left, bad in zip(entries, bs.tolist(), left.tolist(), failed.tolist()):
            ens = remaining_load_mws(e, b, t_left, self._blackout if bad else self._dead_load) * KWH_PER_MWS
            self.terms["e_ns_kwh"][b] += ens
            self.step_team[b] += w.w_ens * ens

    def _blackout(self, system, cond) -> float:
        """:func:`blackout_load_mw`, memoised per system and network state."""
        key = (0, system, cond)
        mw = self._memo.get(key)
        if mw is None:
            mw = self._memo[key] = blackout_load_mw(system, cond)
        return mw

    def _dead_load(self, system, cond) -> float:
        """:func:`dead_load_mw`, memoised per system and network state."""
        key = (1, system, cond)
        mw = self._memo.get(key)
        if mw is None:
            mw = self._memo[key] = dead_load_mw(system, cond)
        return mw
