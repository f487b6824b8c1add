"""The compiled kernels of :mod:`dgenv.envs.core_v1`: the bookkeeping of the v1 step (action
decoding, the references' ramps, masks, the synchro-check, the lever observation channels,
rewards) and the cost ledger's charges (:mod:`dgenv.envs.cost_reward`).

Like :mod:`dgenv.envs.core_kernels` these loops hold no device physics: they turn actions into
parameter values and records into RL quantities. Numba caches them by this file only, so every
column index they read is passed in as an argument.
"""

from __future__ import annotations

import math

import numpy as np

from ..sim.jit import jit
from .core_kernels import COMPILE_PART

_jit = jit(part=COMPILE_PART)

FAM_GOV, FAM_EXC, FAM_MACH = 0, 1, 2


@_jit
def decode(idx, act, mask, offs, alive, brk_code, fuel_levels, vref_offsets, ref0, floor, setting,
           invalid, disc, reco, kset, isolating, iso_code, fuel_target, vref_offset):
    """v1 discrete actions ``act[b, a] = [pss, fuel, vref, breaker]`` of slots ``idx`` (in place).

    ``mask[b, a]``: the four components' masks concatenated (component ``j`` starts at
    ``offs[j]``). A masked choice of a live agent is ignored (``invalid``). ``kset[b, a]``: the
    PSS setting to apply (-1: none, else also stored in ``setting``); ``disc`` / ``reco``: the
    breaker actions (``brk_code[c]``: the breaker choice's v0 action, ``iso_code`` the isolate
    one, flagged in ``isolating``; -1: not available); ``fuel_target``: the power reference's
    target (``max(floor, fuel_levels[f - 1] * ref0)``); ``vref_offset``: ``vref_offsets[v - 1]``.
    """
    for i in range(idx.shape[0]):
        b = idx[i]
        for a in range(act.shape[1]):
            live = alive[b, a]
            bad = False
            p, f, v, c = act[b, a, 0], act[b, a, 1], act[b, a, 2], act[b, a, 3]
            kset[b, a] = -1
            if live and mask[b, a, offs[0] + p] != 0:
                if p > 0:
                    kset[b, a] = p - 1
                    setting[b, a] = p - 1
            else:
                bad = True
            if live and mask[b, a, offs[1] + f] != 0:
                if f > 0:
                    fuel_target[b, a] = max(floor[b, a], fuel_levels[f - 1] * ref0[b, a])
            else:
                bad = True
            if live and mask[b, a, offs[2] + v] != 0:
                if v > 0:
                    vref_offset[b, a] = vref_offsets[v - 1]
            else:
                bad = True
            code = brk_code[c]
            disc[b, a] = False
            reco[b, a] = False
            isolating[b, a] = False
            if code >= 0 and live and mask[b, a, offs[3] + c] != 0:
                if code == iso_code:
                    isolating[b, a] = True
                    disc[b, a] = True
                elif c == 1:
                    disc[b, a] = True
                elif c == 2:
                    reco[b, a] = True
            elif c != 0 or not live:
                bad = True
            invalid[b, a] = live and bad


@_jit
def write_levers(bs, slots, fam_f, col_f, fam_v, col_v, cap_col, gov, exc, mach, fuel_ref, target, ref0, floor,
                 rate, interval, vref0, voff, cap_rows, margin):
    """Move each agent's power reference towards its target by at most ``rate[a] * (ref0 -
    floor) * interval``, within ``[floor, ref0]``, and write it and the voltage reference
    ``vref0 + voff`` into the parameter arrays (``fam_*``: 0 gov, 1 exc, 2 mach; ``col_*``
    the columns). Where ``cap_col[a] >= 0`` (an LFPI) also its fuel-demand ceiling: the case's
    ``umax`` at the pre-fault reference, else ``slope * ref + intercept`` within ``[umin +
    margin, umax]`` (``cap_rows[b, a] = slope, intercept, umin, umax``)."""
    for i in range(bs.shape[0]):
        b = bs[i]
        for a in range(slots.shape[0]):
            g = slots[a]
            lo, hi = floor[b, a], ref0[b, a]
            step = rate[a] * max(hi - lo, 0.0) * interval
            d = min(max(target[b, a] - fuel_ref[b, a], -step), step)
            r = min(max(fuel_ref[b, a] + d, lo), hi)
            fuel_ref[b, a] = r
            if fam_f[a] == FAM_GOV:
                gov[b, g, col_f[a]] = r
            else:
                mach[b, g, col_f[a]] = r
            if cap_col[a] >= 0:
                umax = cap_rows[b, a, 3]
                cap = umax
                if r < hi - 1e-12:
                    cap = min(max(cap_rows[b, a, 0] * r + cap_rows[b, a, 1], cap_rows[b, a, 2] + margin), umax)
                gov[b, g, cap_col[a]] = cap
            vr = vref0[b, a] + voff[b, a]
            if fam_v[a] == FAM_EXC:
                exc[b, g, col_v[a]] = vr
            else:
                mach[b, g, col_v[a]] = vr


@_jit
def gather_masks(idx, mask, gather, out):
    """``out[b, a, j] = mask[b, a, gather[j]]`` for the slots ``idx`` (``gather[j] == mask.shape[2]``:
    0, a choice that does not exist)."""
    n = mask.shape[2]
    for i in range(idx.shape[0]):
        b = idx[i]
        for a in range(mask.shape[1]):
            for j in range(gather.shape[0]):
                k = gather[j]
                out[b, a, j] = mask[b, a, k] if k < n else 0


@_jit
def sync_column(bs, alive, connected, steps, off_since, interval, delay, status, st_ok, is_sofc, slots, cur,
                lab_tab, bus_tab, inf_tab, omega_all, x, mach, vbus, gen_bus, win, fn, cols, lim, mask, col):
    """The reconnect column ``mask[b, a, col]`` of the disconnected live agents of slots ``bs``
    (``EpisodeCore._sync_ok``): the reconnect delay has passed, the scenario runs, and for a
    synchronous machine IEEE 1547-2018 Table 5 holds: slip ``|omega - omega_ref| * fn <=
    lim[0]`` Hz (``omega_ref`` 1 with the infinite bus in the island, else the mean speed of its
    connected machines), ``||E| - |V|| <= lim[1]`` pu and phase difference ``<= lim[2]`` degrees
    between the subtransient EMF and the bus voltage. ``cols``: the machine columns GD1, GQ1
    and the state columns delta, e1q, e1d, e2d, e2q."""
    gd1c, gq1c, xd, xe1q, xe1d, xe2d, xe2q = cols[0], cols[1], cols[2], cols[3], cols[4], cols[5], cols[6]
    for i in range(bs.shape[0]):
        b = bs[i]
        for a in range(slots.shape[0]):
            if not alive[b, a] or connected[b, a]:
                continue
            ok = steps[b] * interval - off_since[b, a] >= delay - 1e-9 and status[b] == st_ok
            if ok and not is_sofc[a]:
                g = slots[a]
                k = cur[b]
                own = bus_tab[k, g]
                cnt = 0
                w_sum = 0.0
                for h in range(lab_tab.shape[1]):
                    if lab_tab[k, h] == own:
                        cnt += 1
                        w_sum += omega_all[b, h]
                has_inf = inf_tab[k, g]
                if not has_inf and cnt == 0:
                    ok = False
                else:
                    w_ref = 1.0 if has_inf else w_sum / cnt
                    gd1, gq1 = mach[b, g, gd1c], mach[b, g, gq1c]
                    psi2d = gd1 * x[b, g, xe1q] + (1.0 - gd1) * x[b, g, xe2d]
                    psi2q = gq1 * x[b, g, xe1d] + (1.0 - gq1) * x[b, g, xe2q]
                    emf = complex(psi2q, psi2d) * complex(math.sin(x[b, g, xd]), -math.cos(x[b, g, xd]))
                    vb = vbus[b, gen_bus[g]]
                    dphi = abs((math.atan2(emf.imag, emf.real) - math.atan2(vb.imag, vb.real) + math.pi)
                               % (2.0 * math.pi) - math.pi)
                    ok = (abs(win[b, a, 1, win.shape[3] - 1] - w_ref) * fn[a] <= lim[0]
                          and abs(abs(emf) - abs(vb)) <= lim[1] and dphi * 180.0 / math.pi <= lim[2])
            mask[b, a, col] = 1 if ok else 0


@_jit
def lever_channels(discrete, setting, params, sizes_p, fuel_ref, ref0, floor, voff, vref_max, out):
    """The setting block and the ``fuel``, ``vref`` channels of every slot into ``out``
    ``(N, A, S)``: discrete one-hot of the setting (or the scaled parameters), then the power
    reference in ``[-1, 1]`` over ``[floor, ref0]`` and the voltage offset over ``[0, vref_max]``."""
    for b in range(out.shape[0]):
        for a in range(out.shape[1]):
            k = sizes_p[a] - 2
            for j in range(out.shape[2]):
                out[b, a, j] = 0.0
            for j in range(k):
                if discrete:
                    out[b, a, j] = 1.0 if setting[b, a] == j else 0.0
                else:
                    out[b, a, j] = params[b, a, j]
            span = ref0[b, a] - floor[b, a]
            out[b, a, k] = 2.0 * (fuel_ref[b, a] - floor[b, a]) / span - 1.0 if span > 0 else 1.0
            out[b, a, k + 1] = 2.0 * voff[b, a] / vref_max - 1.0


def as_array(values, dtype) -> np.ndarray:
    """A contiguous array of ``values`` (the compiled functions' argument form)."""
    return np.ascontiguousarray(np.asarray(values, dtype=dtype))


@_jit
def charge_interval(idx, dead_mw, j_lca, p0, w_j, cap_kwh_per_mw, w_ens, kwh_per_mws, interval, win, new, period,
                    limits, below, connected, held, jcost, step_own, step_team, e_ns, j_sum, j_cost_sum):
    """One interval's J and dead-load charges of slots ``idx`` (``dgenv.envs.cost_reward``), in place.

    Load not served ``dead_mw[b] * interval`` (kWh into ``e_ns``, ``w_ens`` per kWh into
    ``step_team``); each DG's capped J term ``min(w_j * J, cap_kwh_per_mw * P0)``
    (``dgenv.envs.cost.j_cost_kwh``), its increment into ``step_own``; the ride-through timers
    ``held[b, a, j]`` advanced by the interval's last ``new`` voltage samples of the window
    (``dgenv.envs.cost.update_held``: ``+period`` while beyond ``limits[j]``, below it where
    ``below[j]``, else 0) and cleared while the DG is disconnected.
    """
    W = win.shape[3]
    for i in range(idx.shape[0]):
        b = idx[i]
        ens = dead_mw[b] * interval * kwh_per_mws
        e_ns[b] += ens
        step_team[b] += w_ens * ens
        js = 0.0
        cs = 0.0
        for a in range(j_lca.shape[1]):
            jc = min(w_j * j_lca[b, a], cap_kwh_per_mw * max(p0[b, a], 0.0))
            step_own[b, a] += jc - jcost[b, a]
            jcost[b, a] = jc
            js += j_lca[b, a]
            cs += jc
            for r in range(W - new, W):
                v = win[b, a, 0, r]
                for j in range(limits.shape[0]):
                    bad = v < limits[j] if below[j] else v > limits[j]
                    held[b, a, j] = held[b, a, j] + period if bad else 0.0
            if not connected[b, a]:
                for j in range(limits.shape[0]):
                    held[b, a, j] = 0.0
        j_sum[b] = js
        j_cost_sum[b] = cs


@_jit
def switching_charges(idx, disc, reco, t, v_pu, f_hz, fn, held, p0, horizon, kwh_per_mws, w_gen, rt_s, v_cease,
                      f_band, t_min, step_own, e_gen, rt_kwh):
    """The breaker charges of slots ``idx`` ordered at ``t[b]`` s (``dgenv.envs.cost_reward``), in
    place: ``+-w_gen * P0 * (H - t)`` for a disconnection / reconnection, and ``w_gen * P0 *
    rt_s`` for a disconnection the ride-through rule does not permit
    (``dgenv.envs.cost.trip_permitted``: permitted when the voltage is not finite or above
    ``v_cease``, the frequency outside ``f_band * fn / 60``, or a timer ``held[b, a, j]`` has
    reached ``t_min[j]``)."""
    for i in range(idx.shape[0]):
        b = idx[i]
        left = max(horizon - t[b], 0.0)
        for a in range(disc.shape[1]):
            if not (disc[b, a] or reco[b, a]):
                continue
            sign = 1.0 if disc[b, a] else -1.0
            kwh = sign * p0[b, a] * left * kwh_per_mws
            step_own[b, a] += w_gen * kwh
            e_gen[b] += kwh
            if not disc[b, a]:
                continue
            v, f, scale = v_pu[b, a], f_hz[b, a], fn[a] / 60.0
            ok = not math.isfinite(v) or v > v_cease or not (f_band[0] * scale <= f <= f_band[1] * scale)
            for j in range(t_min.shape[0]):
                ok = ok or held[b, a, j] >= t_min[j] - 1e-9
            if not ok:
                rt = p0[b, a] * rt_s * kwh_per_mws
                step_own[b, a] += w_gen * rt
                rt_kwh[b] += rt


@_jit
def close_rewards(idx, step_own, step_team, own, team, scale, rewards, joint):
    """Add the interval's charges of slots ``idx`` to the running totals and write the rewards:
    ``rewards[b, a] = -(step_own[b, a] + step_team[b]) / scale``, ``joint[b] = -(sum_a
    step_own[b, a] + step_team[b]) / scale``."""
    for i in range(idx.shape[0]):
        b = idx[i]
        s = step_team[b]
        team[b] += s
        for a in range(step_own.shape[1]):
            own[b, a] += step_own[b, a]
            rewards[b, a] = -(step_own[b, a] + step_team[b]) / scale
            s += step_own[b, a]
        joint[b] = -s / scale
