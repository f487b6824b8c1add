"""The v1 episode core: every DG agent sets its stabiliser, power reference, voltage reference and breaker.

:class:`EpisodeCoreV1` is :class:`~dgenv.envs.core.EpisodeCore` (same slots, physics, episode
ends and records) with the v1 action layout and the cost reward (``docs/environments.md``, "v1"):

- **discrete** actions ``(N, A, 4)`` ints, per agent ``[pss, fuel, vref, breaker]``:
  ``pss`` 0 keep, ``k = 1..K`` setting ``k - 1`` of the v1 table (:mod:`dgenv.envs.pss_table`);
  ``fuel`` 0 hold, ``1..5`` the targets of :data:`dgenv.envs.levers.FUEL_LEVELS`; ``vref`` 0
  hold, ``1..4`` the offsets of :data:`dgenv.envs.levers.VREF_OFFSETS`; ``breaker`` 0 keep, 1
  disconnect, 2 reconnect (synchro-check), 3 isolate (only with a bus-tie and ``isolate``);
- **continuous** actions ``(N, A, Pmax + 3)`` floats in [-1, 1]: the controller parameters in
  ``[b, a, :P_a]`` (as v0), the fuel target in ``[b, a, Pmax]`` (-1 the floor, +1 the pre-fault
  reference), the voltage-reference offset in ``[b, a, Pmax + 1]`` (-1: +0, +1: +VREF_MAX pu),
  the breaker channel in ``[b, a, Pmax + 2]`` (v0's thresholds).

Masks (discrete): ``mask_v1[b, a]`` concatenates the four components' masks (``K + 1``, 6, 5
and 3 or 4 entries). Rewards: :mod:`dgenv.envs.cost_reward`; ``StepResult.joint`` holds the
centralised reward (minus the episode cost's increment / ``reward_scale``).
"""

from __future__ import annotations

import math

import numpy as np

from ..sim import layout as L
from ..sim.engine import ST_OK
from . import core_kernels as kernels, core_v1_kernels as kernels_v1
from .core import (
    SYNC_DF_HZ,
    SYNC_DPHI_DEG,
    SYNC_DV_PU,
    VERDICT_COLLAPSE,
    VERDICT_DIVERGED,
    VERDICT_FREQ,
    VERDICT_LOS,
    EpisodeCore,
)
from .cost_reward import CostLedger
from .levers import (
    FD_MARGIN,
    FUEL_LEVELS,
    N_FUEL,
    N_VREF,
    VREF_MAX,
    VREF_OFFSETS,
    fuel_cap_rows,
    lever_specs,
    reference_rows,
)
from .observation import ObservationSpec
from .pss_table import v1_settings

FAILURES = (VERDICT_LOS, VERDICT_COLLAPSE, VERDICT_DIVERGED, VERDICT_FREQ)
_FAMILY = {"gov": kernels_v1.FAM_GOV, "exc": kernels_v1.FAM_EXC, "mach": kernels_v1.FAM_MACH}
_EMF_COLS = np.array([L.M_GD1, L.M_GQ1, L.X_DELTA, L.X_E1Q, L.X_E1D, L.X_E2D, L.X_E2Q], dtype=np.int64)
_SYNC_LIMITS = np.array([SYNC_DF_HZ, SYNC_DV_PU, SYNC_DPHI_DEG])
COMPONENTS = ("pss", "fuel", "vref", "breaker")        # the discrete action's components, in order


class V1Spec(ObservationSpec):
    """The v0 channels with the setting block followed by ``fuel`` and ``vref`` (module docstring)."""

    def channel_names(self, agent) -> list:
        names = super().channel_names(agent)
        k = names.index("t_since")
        names[k - 2:k] = ["fuel", "vref"]
        return names


class EpisodeCoreV1(EpisodeCore):
    """``n`` v1 episode slots of the case of ``cfg`` (module docstring); ``reward_scale`` kWh
    per reward unit."""

    def __init__(self, cfg, n: int, reward_scale: float):
        if cfg.settings is None:
            cfg.settings = v1_settings(cfg.scenarios[0].system())
        super().__init__(cfg, n)
        self.version = 1
        self.reward_scale = float(reward_scale)
        self.specs = lever_specs(self.system0, self.machine_slots)
        self.rate = np.array([s.fuel_rate for s in self.specs])
        i64 = np.int64
        self._fam_f = np.array([_FAMILY[s.fuel_family] for s in self.specs], dtype=i64)
        self._col_f = np.array([s.fuel_col for s in self.specs], dtype=i64)
        self._fam_v = np.array([_FAMILY[s.vref_family] for s in self.specs], dtype=i64)
        self._col_v = np.array([s.vref_col for s in self.specs], dtype=i64)
        cap = L.COLUMNS["LFPI"]["umax"]
        self._cap_col = np.array([cap if s.has_cap else -1 for s in self.specs], dtype=i64)
        self._slots = self.machine_slots.astype(i64)
        self._levels = np.array(FUEL_LEVELS, dtype=float)
        self._offsets = np.array(VREF_OFFSETS, dtype=float)
        self.n_brk = 4 if self.iso_action >= 0 else 3
        self.nvec = np.array([self.K + 1, N_FUEL, N_VREF, self.n_brk], dtype=np.int64)
        self.mask_offsets = np.cumsum(self.nvec)[:-1]
        col_reco = self.K + 2 if cfg.allow_reconnect else self.n_actions        # n_actions: a zero column
        brk_cols = [0, self.K + 1, col_reco] + ([self.iso_action] if self.iso_action >= 0 else [])
        self._gather = np.array(list(range(self.K + 1)) + [0] + [1] * (N_FUEL - 1) + [0] + [1] * (N_VREF - 1)
                                + brk_cols, dtype=np.int64)
        self._offs = np.r_[0, self.mask_offsets].astype(np.int64)
        ends = np.cumsum(self.nvec)
        self._slices = [(int(lo), int(hi)) for lo, hi in zip(self._offs, ends)]
        self._brk_code = np.array([0, self.K + 1, col_reco if cfg.allow_reconnect else -1]
                                  + ([self.iso_action] if self.iso_action >= 0 else []), dtype=np.int64)
        base = self.K if self.discrete else self.P
        sizes = {a: int(np.broadcast_to(base, self.A)[i]) + 2 for i, a in enumerate(self.agents)}
        self.spec = V1Spec(self.agents, sizes, cfg.obs_window, cfg.emergency_obs)
        self.sizes_p = np.array([sizes[a] for a in self.agents], dtype=np.int64)
        self._alloc_v1()

    def _alloc_v1(self):
        n, A, cfg = self.n, self.A, self.cfg
        smax = max(self.spec.size.values())
        self._obs_e = np.zeros((n, A, smax))
        self._obs_l = np.zeros((n, A, max(self.spec.base_size.values())))
        self._state = np.zeros((n, self.spec.state_size))
        self.obs_par = np.zeros((n, A, int(self.sizes_p.max())))
        self.mask_v1 = np.zeros((n, A, int(self.nvec.sum())), dtype=np.int8)
        self.ref0 = np.zeros((n, A))
        self.floor = np.zeros((n, A))
        self.vref0 = np.zeros((n, A))
        self.cap_rows = np.zeros((n, A, 4))            # LFPI ceiling: slope, intercept, umin, umax
        self.p0_mw = np.zeros((n, A))
        self.fuel_ref = np.zeros((n, A))
        self.fuel_target = np.zeros((n, A))
        self.vref_offset = np.zeros((n, A))
        self._dead = np.zeros(n)
        self._x0 = np.zeros((n, A, self.Pmax + 1))
        self.ledger = CostLedger(cfg.case, n, A, cfg.horizon, cfg.control_interval, self.fn)

    # ---------------- episodes ----------------
    def reset_slots(self, slots, scenarios) -> None:
        super().reset_slots(slots, scenarios)
        slots = np.array([int(b) for b in slots], dtype=np.int64)
        for e, bs in self._groups(slots):
            rows = getattr(e, "v1_rows", None)
            if rows is None:
                ref0, floor, vref0 = reference_rows(e.system, self.specs, self.machine_slots)
                caps = fuel_cap_rows(e.system, self.specs, self.machine_slots)
                rows = e.v1_rows = (ref0, floor, vref0, e.init[2] * e.system.case.mva, np.stack(caps, axis=-1))
            self.ref0[bs], self.floor[bs], self.vref0[bs], self.p0_mw[bs], self.cap_rows[bs] = rows
        self.fuel_ref[slots] = self.ref0[slots]
        self.fuel_target[slots] = self.ref0[slots]
        self.vref_offset[slots] = 0.0
        self.ledger.reset(slots, self.p0_mw[slots])

    # ---------------- actions ----------------
    def apply_discrete(self, idx, act):
        """Decode v1 discrete actions ``act`` (``(N, A, 4)`` ints; rows ``idx`` are read).

        Returns ``(invalid, disconnect, reconnect, setting k or -1)``, each ``(N, A)``, as v0.
        """
        n, A = self.n, self.A
        act = np.asarray(act)
        if act.shape != (n, A, 4) or not np.issubdtype(act.dtype, np.integer):
            raise ValueError(f"actions: expected integers of shape ({n}, {A}, 4) [pss, fuel, vref, breaker], got "
                             f"{act.dtype} array of shape {act.shape}")
        rows = act[idx]
        if (rows < 0).any() or (rows >= self.nvec).any():
            raise ValueError(f"actions: component values must lie in 0..nvec - 1, nvec = {self.nvec.tolist()}")
        invalid = np.zeros((n, A), dtype=bool)
        disc = np.zeros((n, A), dtype=bool)
        reco = np.zeros((n, A), dtype=bool)
        k = np.full((n, A), -1, dtype=np.int64)
        kernels_v1.decode(idx, act.astype(np.int64, copy=False), self.mask_v1, self._offs, self.alive, self._brk_code,
                          self._levels, self._offsets, self.ref0, self.floor, self.setting, invalid, disc, reco, k,
                          self.isolating, self.iso_action, self.fuel_target, self.vref_offset)
        self._before_switching(idx, disc, reco)
        return invalid, disc, reco, k

    def apply_continuous(self, idx, x):
        """Decode v1 continuous actions ``x`` (``(N, A, Pmax + 3)``; rows ``idx`` are read).

        Returns ``(invalid, disconnect, reconnect)`` as v0."""
        P = self.Pmax
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n, self.A, P + 3):
            raise ValueError(f"actions: expected shape ({self.n}, {self.A}, {P + 3}) [parameters, fuel, vref, "
                             f"breaker], got {x.shape}")
        x0 = self._x0
        x0[:, :, :P] = x[:, :, :P]
        x0[:, :, P] = x[:, :, P + 2]
        invalid, disc, reco = super().apply_continuous(idx, x0)
        sel = slice(None) if idx.size == self.n else idx
        live = self.alive[sel]
        frac = 0.5 * (np.asarray(x[sel, :, P]) + 1.0)
        target = self.floor[sel] + frac * (self.ref0[sel] - self.floor[sel])
        self.fuel_target[sel] = np.where(live, target, self.fuel_target[sel])
        self.vref_offset[sel] = np.where(live, 0.5 * (np.asarray(x[sel, :, P + 1]) + 1.0) * VREF_MAX,
                                         self.vref_offset[sel])
        self._before_switching(idx, disc, reco)
        return invalid, disc, reco

    def _before_switching(self, idx, disc, reco):
        t = self.steps * self.cfg.control_interval
        self.ledger.switching(idx, disc & self.connected, reco, t, self.win[:, :, 0, -1],
                              self.win[:, :, 1, -1] * self.fn[None, :])

    # ---------------- step hooks ----------------
    def _write_levers(self, sim, bs) -> None:
        kernels_v1.write_levers(np.asarray(bs, dtype=np.int64), self._slots, self._fam_f, self._col_f, self._fam_v,
                                self._col_v, self._cap_col, sim.gov, sim.exc, sim.mach, self.fuel_ref, self.fuel_target,
                                self.ref0, self.floor, self.rate, self.cfg.control_interval, self.vref0,
                                self.vref_offset, self.cap_rows, FD_MARGIN)

    def _after_advance(self, e, bs, tr) -> None:
        self._dead[bs] = self.ledger.dead_mw(e, bs)

    def _finish_step(self, idx, res):
        led, cfg = self.ledger, self.cfg
        new = min(cfg.samples_per_step, cfg.obs_window)
        led.charge_interval(idx, self._dead, self.j_lca, self.win, new, cfg.obs_sample_period, self.connected)
        ended = idx[self.done[idx]]
        if ended.size:
            left = cfg.horizon - self.steps[ended] * cfg.control_interval
            early = left > 1e-9
            if early.any():
                bs = ended[early]
                failed = np.array([self.verdict[b] in FAILURES for b in bs.tolist()])
                led.charge_end([self.entry[b] for b in bs.tolist()], bs, left[early], failed, self.connected[bs])
        joint = np.zeros(self.n)
        kernels_v1.close_rewards(idx, led.step_own, led.step_team, led.own, led.team, self.reward_scale, res.rewards,
                                 joint)
        res.joint = joint
        return res

    # ---------------- masks ----------------
    def _update_masks(self, idx):
        cfg, K = self.cfg, self.K
        kernels.base_masks(idx, self.alive, self.connected, K, cfg.allow_reconnect, self.mask)
        if not cfg.allow_disconnect:
            self.mask[idx, :, K + 1] = 0
        if self.iso_action >= 0:
            self.mask[idx, :, self.iso_action] = self.mask[idx, :, K + 1] * ~self.tie_open[idx][:, None]
        if cfg.allow_reconnect:
            self._sync_masks(idx)
        kernels_v1.gather_masks(idx, self.mask, self._gather, self.mask_v1)

    def _sync_masks(self, idx):
        """The reconnect column of the disconnected live agents of slots ``idx``: the conditions
        of ``EpisodeCore._sync_ok`` (delay, IEEE 1547-2018 Table 5 synchro-check), compiled."""
        cfg = self.cfg
        for pool, bs, _ in self._pool_groups(self._groups(idx)):
            if not (self.alive[bs] & ~self.connected[bs]).any():
                continue
            pool.ensure(bs)
            sim = pool.sim
            kernels_v1.sync_column(np.asarray(bs, dtype=np.int64), self.alive, self.connected, self.steps,
                                   self.off_since, cfg.control_interval, cfg.reconnect_delay, sim.status, ST_OK,
                                   self.is_sofc, self._slots, sim._cur, pool.lab, pool.bus_lab, pool.lab_inf,
                                   self.omega_all, sim.x, sim.mach, self.vbus, pool.system.gen_bus.astype(np.int64),
                                   self.win, self.fn, _EMF_COLS, _SYNC_LIMITS, self.mask, self.K + 2)

    def flat_masks(self) -> np.ndarray:
        """The v1 masks of every slot, ``(N, A, sum(nvec))`` int8: per agent the four
        components' masks concatenated."""
        return self.mask_v1

    # ---------------- observations ----------------
    def _fill_obs_par(self):
        kernels_v1.lever_channels(self.discrete, self.setting, self.params, self.sizes_p, self.fuel_ref, self.ref0,
                                  self.floor, self.vref_offset, VREF_MAX, self.obs_par)

    def local_obs(self, emergency: bool = None) -> np.ndarray:
        cfg = self.cfg
        emergency = cfg.emergency_obs if emergency is None else emergency
        out = self._obs_e if emergency else self._obs_l
        self._fill_obs_par()
        kernels.build_obs(self.win, self.sn, self.connected, False, self.setting, self.obs_par, self.sizes_p,
                          self.steps, self.t_dist, cfg.control_interval, cfg.horizon, self.les, emergency, out)
        return out.astype(np.float32)

    def state_obs(self) -> np.ndarray:
        cfg = self.cfg
        self._fill_obs_par()
        kernels.build_state(self.win, self.sn, self.connected, False, self.setting, self.obs_par, self.sizes_p,
                            self.steps, self.t_dist, cfg.control_interval, cfg.horizon, self.les, self.angle,
                            self.sep_deg, self._state)
        return self._state.astype(np.float32)

    # ---------------- infos ----------------
    def component_masks(self, b: int, a: int) -> tuple:
        """Agent ``a``'s masks of slot ``b``, one int8 array per component (``COMPONENTS``)."""
        row = self.mask_v1[b, a]
        return tuple(row[lo:hi].copy() for lo, hi in self._slices)

    def infos(self, b: int, invalid=None, outside=None) -> list:
        res = super().infos(b, invalid, outside)
        led = self.ledger
        terms = {k: float(v[b]) for k, v in led.terms.items()}
        for a, d in enumerate(res):
            if self.discrete:
                d["action_mask"] = self.component_masks(b, a)
                d["action_mask_flat"] = self.mask_v1[b, a].copy()
            d["fuel_ref"] = float(self.fuel_ref[b, a])
            d["vref_offset"] = float(self.vref_offset[b, a])
            d["cost_terms"] = terms
            d["own_cost"] = float(led.own[b, a])
            d["team_cost"] = float(led.team[b])
        return res


def is_finite_scale(value) -> float:
    """``reward_scale`` validated: a finite number > 0 (kWh per reward unit)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value) or value <= 0:
        raise ValueError(f"reward_scale: must be a finite number > 0 (kWh per reward unit), got {value!r}")
    return float(value)


__all__ = ["COMPONENTS", "EpisodeCoreV1", "V1Spec", "is_finite_scale"]
