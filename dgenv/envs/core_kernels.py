"""The compiled kernels of :mod:`dgenv.envs.core`: the per-step bookkeeping of the environments
(windows, indices, checks, observations), shared with :mod:`dgenv.envs.core_v1`.

These loops only turn the engine's records into the RL quantities of ``docs/environments.md``
(the J_LCA increments, the ride-through and collapse counters, the angle checks, rewards,
episode ends and the observation vectors); they hold no device physics. They are compiled
because at one scenario per step the same work in NumPy costs several times the simulation.
Numba caches them by this file only, so every constant they use is defined here
(``observation`` re-exports the scales).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..sim.jit import jit

V_SCALE = 0.1        # pu of terminal voltage per unit of observation
W_SCALE = 0.01       # pu of speed per unit of observation
OBS_CLIP = 10.0      # observations are clipped to [-OBS_CLIP, OBS_CLIP]

V_RUNNING, V_STABLE, V_LOS, V_COLLAPSE, V_DIVERGED, V_ALL_OFF, V_FREQ = 0, 1, 2, 3, 4, 5, 6

COMPILE_PART = "environments"
"""The warmup's marker (``dgenv.sim.tiers.PART_MARKER``) for the environments' compiled bookkeeping
(here and in ``core_v1_kernels``): a first run that calls it switches to compiled code once it is
written."""
_jit = jit(part=COMPILE_PART)
_jit_internal = jit(internal=True, part=COMPILE_PART)
"""For a function called from compiled code only (``dgenv.sim.jit.jit``: no Python or C wrappers)."""


class StepSettings(NamedTuple):
    """The constants of :func:`post_step`, one set per environment configuration."""

    period: float            # s, observation sample period
    v_collapse: float        # pu, terminal voltage below which a collapse is timed
    t_collapse: float        # s, how long it may last
    los_deg: float           # deg, rotor-angle separation that is a loss of synchronism
    n_steps: float           # control intervals to the horizon
    w_speed: float           # reward weights (dgenv.envs.reward)
    w_disconnect: float
    w_offline: float
    w_voltage: float
    w_instability: float
    allow_reconnect: bool
    interval: float          # s, control interval
    has_inf_any: bool        # the case has an infinite bus
    speed_lo: float          # pu, frequency band of the episode's frequency check
    speed_hi: float          # pu
    t_freq: float            # s outside the band before the episode ends; 0 disables the check
    agent_death: bool        # a tripped agent leaves the episode
    failure_shared: bool     # a failure charges every live agent, not only those connected


@_jit
def ride_through_sample(v, assessed, under, over, under_v, under_t, over_v, over_t, period):
    """Advance one DG's envelope counters by one voltage sample ``v`` (pu); True when outside.

    ``under[k]`` / ``over[k]``: seconds the voltage has been continuously below ``under_v[k]``
    / above ``over_v[k]``; outside the envelope when one exceeds its allowed time
    (``dgenv.envs.reward``). A DG not ``assessed`` (disconnected) has its counters reset.
    """
    bad = False
    for k in range(under_v.shape[0]):
        if assessed and v < under_v[k]:
            under[k] += period
            if under[k] > under_t[k] + 1e-9:
                bad = True
        else:
            under[k] = 0.0
    for k in range(over_v.shape[0]):
        if assessed and v > over_v[k]:
            over[k] += period
            if over[k] > over_t[k] + 1e-9:
                bad = True
        else:
            over[k] = 0.0
    return bad


@_jit
def post_step(idx, records, engine, episode, envelope, settings, out):
    """One control interval's bookkeeping for the stepped slots ``idx`` (see ``core.step``).
    Slot ``b`` is scenario ``b``. The arguments, grouped:

    - ``records``: ``(vt, omega, pe, qe, delta)``, the Simulator's records of the interval,
      ``(N, R, ng)``;
    - ``engine``: ``(j_speed, stopped, cur, lab_tab, inf_tab)``: the Simulator's speed integral
      and pool state per scenario, the scenarios it stopped (diverged), and per pool state the
      island label of each connected synchronous machine (-1 otherwise) and whether machine
      ``g``'s bus island holds the infinite bus;
    - ``episode``: ``(machine_slots, connected, disconnecting, live, j_prev, j_lca, win, under,
      over, collapse_t, freq_t, angle, sep_deg, steps, alive)``, the core's arrays (updated in
      place);
    - ``envelope``: ``(under_v, under_t, over_v, over_t)``, the ride-through envelope
      (``dgenv.envs.reward``);
    - ``settings``: a :class:`StepSettings`;
    - ``out``: ``(reward, terminated, truncated, outside, verdict, done)``, written at row ``b``.
    """
    vt, om, pe, qe, delta = records
    jspeed, stopped, cur, lab_tab, inf_tab = engine
    machine_slots, conn, disc, live, j_prev, j_lca, win, under, over = episode[:9]
    collapse_t, freq_t, angle, sep_deg, steps, alive = episode[9:]
    under_v, under_t, over_v, over_t = envelope
    reward, term, trunc, outside, verdict, done = out
    period, v_collapse, t_collapse = settings.period, settings.v_collapse, settings.t_collapse
    los_deg = settings.los_deg
    n_steps = settings.n_steps
    w_speed, w_disconnect, w_offline = settings.w_speed, settings.w_disconnect, settings.w_offline
    w_voltage, w_instability = settings.w_voltage, settings.w_instability
    allow_reconnect, interval, has_inf_any = settings.allow_reconnect, settings.interval, settings.has_inf_any
    speed_lo, speed_hi, t_freq = settings.speed_lo, settings.speed_hi, settings.t_freq
    agent_death = settings.agent_death
    failure_shared = settings.failure_shared
    R = vt.shape[1]
    A = machine_slots.shape[0]
    W = win.shape[3]
    ng = delta.shape[2]
    sample = np.empty(R)
    for i in range(idx.shape[0]):
        b = idx[i]
        lab = lab_tab[cur[b]]
        lab_inf = inf_tab[cur[b]]
        collapse = False
        freq = False
        for a in range(A):
            g = machine_slots[a]
            # J_LCA increment (the engine's trapezoidal integral), counted while connected
            dj = jspeed[b, g] - j_prev[b, a]
            if not math.isfinite(dj):
                dj = 0.0
            else:
                j_prev[b, a] = jspeed[b, g]
            if not conn[b, a]:
                dj = 0.0
            j_lca[b, a] += dj
            reward[b, a] = -w_speed * dj
            # observation window; a non-finite sample repeats the last finite one
            for c in range(4):
                last = win[b, a, c, W - 1]
                for r in range(R):
                    if c == 0:
                        v = vt[b, r, g]
                    elif c == 1:
                        v = om[b, r, g]
                    elif c == 2:
                        v = pe[b, r, g]
                    else:
                        v = qe[b, r, g]
                    if not math.isfinite(v):
                        v = last
                    last = v
                    sample[r] = v
                if R >= W:
                    for k in range(W):
                        win[b, a, c, k] = sample[R - W + k]
                else:
                    for k in range(W - R):
                        win[b, a, c, k] = win[b, a, c, k + R]
                    for k in range(R):
                        win[b, a, c, W - R + k] = sample[k]
                if c == 0:
                    # ride-through envelope and sustained low voltage, per sample
                    out = 0.0
                    ct = collapse_t[b, a]
                    for r in range(R):
                        v = sample[r]
                        if ride_through_sample(v, conn[b, a], under[b, a], over[b, a], under_v, under_t, over_v,
                                               over_t, period):
                            out += period
                        if conn[b, a] and v < v_collapse:
                            ct += period
                            if ct >= t_collapse - 1e-9:
                                collapse = True
                        else:
                            ct = 0.0
                    collapse_t[b, a] = ct
                    outside[b, a] = out
                    reward[b, a] -= w_voltage * out
                elif c == 1 and t_freq > 0.0:
                    # speed (frequency) beyond the ride-through limits, continuously
                    ft = freq_t[b, a]
                    for r in range(R):
                        if conn[b, a] and (sample[r] < speed_lo or sample[r] > speed_hi):
                            ft += period
                            if ft > t_freq + 1e-9:
                                freq = True
                        else:
                            ft = 0.0
                    freq_t[b, a] = ft
        # angle separation within islands (the infinite bus counts at angle 0)
        sep = 0.0
        finite = True
        for r in range(R):
            for g in range(ng):
                if lab[g] < 0:
                    continue
                if not math.isfinite(delta[b, r, g]):
                    finite = False
                    continue
                hi = delta[b, r, g]
                lo = hi
                cnt = 0
                for h in range(ng):
                    if lab[h] == lab[g] and math.isfinite(delta[b, r, h]):
                        hi = max(hi, delta[b, r, h])
                        lo = min(lo, delta[b, r, h])
                        cnt += 1
                if lab_inf[g]:
                    hi = max(hi, 0.0)
                    lo = min(lo, 0.0)
                    cnt += 1
                if cnt >= 2:
                    sep = max(sep, (hi - lo) * 180.0 / math.pi)
        if finite or sep > 0.0:
            sep_deg[b] = sep
        # agents' angles relative to their island's reference, for the global state
        for a in range(A):
            g = machine_slots[a]
            ref = 0.0
            cnt = 0
            if lab[g] >= 0:
                if not lab_inf[g]:
                    for h in range(ng):
                        if lab[h] == lab[g]:
                            ref += delta[b, R - 1, h]
                            cnt += 1
            elif not has_inf_any:
                for h in range(ng):
                    if lab[h] >= 0:
                        ref += delta[b, R - 1, h]
                        cnt += 1
            if cnt > 0:
                ref /= cnt
            rel = delta[b, R - 1, g] - ref
            if math.isfinite(rel):
                angle[b, a] = rel
        diverged = stopped[b]
        los = sep_deg[b] > los_deg
        if not has_inf_any:
            # without an infinite bus (the ship) the last DG to leave blacks the system out
            left = False
            still = False
            for a in range(A):
                left = left or disc[b, a]
                still = still or (live[b, a] and conn[b, a])
            if left and not still:
                collapse = True
        failure = diverged or los or collapse or freq
        steps[b] += 1
        any_alive = False
        any_trunc = False
        acting = False
        for a in range(A):
            if disc[b, a]:
                reward[b, a] -= w_disconnect
                if not allow_reconnect:         # final: the generation is lost for the rest of the horizon
                    reward[b, a] -= w_offline * max(n_steps - steps[b], 0.0) * interval
            if allow_reconnect and live[b, a] and not conn[b, a]:
                reward[b, a] -= w_offline * interval
            t = live[b, a] and (failure or (disc[b, a] and agent_death and not allow_reconnect))
            if t and failure and (failure_shared or conn[b, a] or disc[b, a]):   # connected in the interval, or all
                reward[b, a] -= w_instability
            tr = live[b, a] and not t and steps[b] >= n_steps
            term[b, a] = t
            trunc[b, a] = tr
            any_trunc = any_trunc or tr
            alive[b, a] = live[b, a] and not t and not tr
            any_alive = any_alive or alive[b, a]
            acting = acting or (alive[b, a] and (conn[b, a] or allow_reconnect))
        all_off = any_alive and not acting
        if all_off:                     # only disconnected agents are left and none can reconnect
            for a in range(A):
                if alive[b, a]:
                    term[b, a] = True
                    alive[b, a] = False
            any_alive = False
        done[b] = not any_alive
        if diverged:
            verdict[b] = V_DIVERGED
        elif los:
            verdict[b] = V_LOS
        elif collapse:
            verdict[b] = V_COLLAPSE
        elif freq:
            verdict[b] = V_FREQ
        elif not any_alive:
            verdict[b] = V_STABLE if any_trunc else V_ALL_OFF
        else:
            verdict[b] = V_RUNNING


@_jit_internal
def _agent_obs(win, sn, connected, discrete, setting, params, sizes_p, b, a, since, out, k):
    """Write agent ``a``'s measured, connection, setting and time channels of slot ``b`` into
    ``out`` from position ``k``; returns the next position."""
    W = win.shape[3]
    for j in range(W):
        out[k] = (win[b, a, 0, j] - 1.0) / V_SCALE
        k += 1
    for j in range(W):
        out[k] = (win[b, a, 1, j] - 1.0) / W_SCALE
        k += 1
    for j in range(W):
        out[k] = win[b, a, 2, j] / sn[a]
        k += 1
    for j in range(W):
        out[k] = win[b, a, 3, j] / sn[a]
        k += 1
    out[k] = 1.0 if connected[b, a] else 0.0
    k += 1
    for j in range(sizes_p[a]):
        if discrete:
            out[k] = 1.0 if setting[b, a] == j else 0.0
        else:
            out[k] = params[b, a, j]
        k += 1
    out[k] = since
    return k + 1


@_jit_internal
def _clip_row(out, k):
    """Clip ``out[:k]`` to ``[-OBS_CLIP, OBS_CLIP]`` (NaN -> 0) and zero the rest."""
    for j in range(out.shape[0]):
        v = out[j]
        if j >= k:
            v = 0.0
        elif not math.isfinite(v):
            v = 0.0 if math.isnan(v) else (OBS_CLIP if v > 0 else -OBS_CLIP)
        out[j] = min(max(v, -OBS_CLIP), OBS_CLIP)


@_jit_internal
def _since(steps, t_dist, interval, horizon, b):
    t = steps[b] * interval
    return (t - t_dist[b]) / horizon if t >= t_dist[b] else 0.0


@_jit
def build_obs(win, sn, connected, discrete, setting, params, sizes_p, steps, t_dist, interval, horizon,
              les, emergency, out):
    """Local observations of every slot into ``out`` (N, A, S_max) (``observation`` module)."""
    N, A = win.shape[0], win.shape[1]
    for b in range(N):
        since = _since(steps, t_dist, interval, horizon, b)
        ges = 1.0
        for a in range(A):
            if not les[b, a]:
                ges = 0.0
        for a in range(A):
            row = out[b, a]
            k = _agent_obs(win, sn, connected, discrete, setting, params, sizes_p, b, a, since, row, 0)
            if emergency:
                for o in range(A):
                    if o != a:
                        row[k] = 1.0 if les[b, o] else 0.0
                        k += 1
                row[k] = ges
                k += 1
            _clip_row(row, k)


@_jit
def build_state(win, sn, connected, discrete, setting, params, sizes_p, steps, t_dist, interval, horizon,
                les, angle, sep_deg, out):
    """Global state of every slot into ``out`` (N, state_size) (``observation`` module)."""
    N, A = win.shape[0], win.shape[1]
    for b in range(N):
        since = _since(steps, t_dist, interval, horizon, b)
        row = out[b]
        k = 0
        for a in range(A):
            k = _agent_obs(win, sn, connected, discrete, setting, params, sizes_p, b, a, since, row, k)
        ges = 1.0
        for a in range(A):
            row[k] = 1.0 if les[b, a] else 0.0
            if not les[b, a]:
                ges = 0.0
            k += 1
        row[k] = ges
        k += 1
        for a in range(A):
            row[k] = angle[b, a] / math.pi
            k += 1
        row[k] = sep_deg[b] / 180.0
        row[k + 1] = steps[b] * interval / horizon
        _clip_row(row, k + 2)


@_jit
def decode_discrete(idx, act, mask, alive, K, setting, invalid, disc, reco, kset):
    """Discrete actions ``act[b, a]`` of slots ``idx`` -> setting, disconnect, reconnect (in place).

    A masked action of a live agent is ignored (``invalid``); ``kset[b, a]`` is the setting
    to apply (-1: none), also stored in ``setting``.
    """
    for i in range(idx.shape[0]):
        b = idx[i]
        for a in range(act.shape[1]):
            x = act[b, a]
            ok = alive[b, a] and mask[b, a, x] != 0
            invalid[b, a] = alive[b, a] and not ok
            if not ok:
                x = 0
            kset[b, a] = x - 1 if 1 <= x <= K else -1
            if kset[b, a] >= 0:
                setting[b, a] = kset[b, a]
            disc[b, a] = x == K + 1
            reco[b, a] = x == K + 2


@_jit
def base_masks(idx, alive, connected, K, allow_reconnect, mask):
    """Action masks of slots ``idx``: keep always; settings while in the episode and connected
    (or able to reconnect); disconnect while connected; the reconnect column (if any) cleared
    (the caller sets it)."""
    for i in range(idx.shape[0]):
        b = idx[i]
        for a in range(alive.shape[1]):
            for j in range(mask.shape[2]):
                mask[b, a, j] = 0
            mask[b, a, 0] = 1
            if alive[b, a] and (connected[b, a] or allow_reconnect):
                for j in range(1, K + 1):
                    mask[b, a, j] = 1
                if connected[b, a]:
                    mask[b, a, K + 1] = 1


@_jit
def reset_rows(idx, k0, steps, done, alive, connected, les, setting, off_since, j_prev, j_lca, collapse_t, freq_t,
               under, over, angle, sep_deg):
    """An episode's start for the slots ``idx`` (``core.reset_slots``): counters and flags back to
    their initial values, every agent alive, connected, on setting ``k0``."""
    for i in range(idx.shape[0]):
        b = idx[i]
        steps[b] = 0
        done[b] = False
        sep_deg[b] = 0.0
        for a in range(alive.shape[1]):
            alive[b, a] = True
            connected[b, a] = True
            les[b, a] = False
            setting[b, a] = k0
            off_since[b, a] = 0.0
            j_prev[b, a] = 0.0
            j_lca[b, a] = 0.0
            collapse_t[b, a] = 0.0
            freq_t[b, a] = 0.0
            angle[b, a] = 0.0
            under[b, a] = 0.0
            over[b, a] = 0.0


@_jit
def write_pss_settings(pss, bs, slots, table, k):
    """``pss[bs[i], slots[a], :] = table[a, k[i, a]]`` wherever ``k[i, a] >= 0`` (a setting change;
    -1 keeps the one in force): the discrete action of stabiliser agents, all at once."""
    for i in range(bs.shape[0]):
        for a in range(slots.shape[0]):
            if k[i, a] >= 0:
                pss[bs[i], slots[a], :] = table[a, k[i, a]]


@_jit
def apply_switching(idx, disc, reco, connected, off_since, les, steps, control_interval):
    """Breaker actions of the stepped slots ``idx``: ``disc`` opens (the agent's LES is raised
    and its disconnection time, s, recorded), ``reco`` closes (the LES cleared)."""
    for i in range(idx.shape[0]):
        b = idx[i]
        for a in range(connected.shape[1]):
            if disc[b, a]:
                connected[b, a] = False
                off_since[b, a] = steps[b] * control_interval
                les[b, a] = True
            if reco[b, a]:
                connected[b, a] = True
                les[b, a] = False
