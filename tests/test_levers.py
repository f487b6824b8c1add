"""The v1 levers act on the physics: fuel runback, field forcing, reconnection through the
synchro-check, and the ship's isolate action."""

import numpy as np
import pytest

from dgenv.envs import aens_v1, ieee37_3mt_v0, ieee37_3mt_v1
from dgenv.envs.levers import FD_MARGIN
from dgenv.scenarios import Scenario, fault
from dgenv.sim import layout as L
from dgenv.sim.models import lfpi, rowen, sexs

FAR = Scenario("far", "ieee37_3mt", (fault(8, 9, 0.1, 0.15, "keep"),))
QUIET = Scenario("quiet", "ieee37_3mt", ())


def _run(env, scenario, act_for, probe):
    """One episode; ``act_for(k, agent)`` -> action, ``probe(core, sim)`` recorded after each step."""
    env.reset(seed=0, options={"scenario": scenario})
    out, k = [], 0
    while env.agents:
        env.step({a: act_for(k, a) for a in env.agents})
        out.append(probe(env.core, env.core.entry[0].sim))
        k += 1
    return out


def _mech_tn(sim, g):
    """ROWEN mechanical torque of slot ``g`` (pu of the turbine rating)."""
    gp, x = sim.gov[0, g], sim.x[0, g]
    return gp[rowen.C_AF2] + gp[rowen.C_BF2] * x[L.X_GOV + 3] + gp[rowen.C_CF2] * (1.0 - x[L.X_OMEGA])


def test_fuel_runback_lowers_the_mechanical_power_within_the_rate_and_stops_at_the_floor():
    env = ieee37_3mt_v1.parallel_env()
    rec = _run(env, FAR, lambda k, a: np.array([0, 5 if (k == 0 and a == "MT1") else 0, 0, 0]),
               lambda c, s: (s.gov[0, 0, lfpi.C_PREF], s.gov[0, 0, lfpi.C_UMAX], _mech_tn(s, 0),
                             s.gov[0, 1, lfpi.C_PREF]))
    core = env.core
    ref, cap, pm, other = (np.array(v) for v in zip(*rec))
    ref0, floor, rate, T = core.ref0[0, 0], core.floor[0, 0], core.rate[0], core.cfg.control_interval
    assert 0 < floor < 0.01 < ref0                                   # the no-load power of Table C.1's ROWEN
    steps = np.diff(np.r_[ref0, ref])
    assert (steps <= 1e-12).all() and (-steps <= rate * (ref0 - floor) * T + 1e-12).all()
    n_ramp = int(np.ceil(1.0 / (rate * T)))                           # 0.66 s: the fuel path's lags
    assert ref[n_ramp - 2] > floor and (ref[n_ramp:] == floor).all()  # reaches the floor, then stays
    assert cap[n_ramp:] == pytest.approx(np.full(cap.size - n_ramp, 0.001 + FD_MARGIN))  # the PI ceiling at the floor
    assert pm[0] > 0.75                                              # loaded at the start
    assert (-np.diff(pm) <= rate * (ref0 - floor) * T).all()          # unloads no faster than the ramp
    assert pm[-1] == pytest.approx(floor, abs=5e-4) and pm.min() > floor - 5e-4   # and stops at the floor
    assert (other == core.ref0[0, 1]).all()                          # MT2 held its reference


def test_fuel_hold_keeps_the_case_references():
    env = ieee37_3mt_v1.parallel_env()
    rec = _run(env, FAR, lambda k, a: np.zeros(4, int),
               lambda c, s: (s.gov[0, :3, lfpi.C_PREF].copy(), s.gov[0, :3, lfpi.C_UMAX].copy()))
    sys0 = env.core.system0
    assert all(np.array_equal(r, sys0.gov[:3, lfpi.C_PREF]) and np.array_equal(u, sys0.gov[:3, lfpi.C_UMAX])
               for r, u in rec)


def test_vref_raise_forces_the_field_up_to_the_exciter_ceiling():
    def field(level):
        env = ieee37_3mt_v1.parallel_env(horizon=2.0)
        return np.array(_run(env, QUIET, lambda k, a: np.array([0, 0, level if k == 0 else 0, 0]),
                             lambda c, s: (s.x[0, 0, L.X_EXC + 1], c.win[0, 0, 0, -1]))), env.core.system0

    held, sys0 = field(0)
    small, _ = field(2)                                          # +0.05 pu
    full, _ = field(4)                                           # +0.15 pu
    emax, vf0 = sys0.exc[0, sexs.C_EMAX], sys0.x0[0, L.X_EXC + 1]
    assert full[:, 0].max() == pytest.approx(emax, abs=1e-9) and (full[:, 0] <= emax + 1e-9).all()
    assert (full[-10:, 0] >= emax - 1e-9).all()                  # held at the ceiling, not passed
    assert held[:, 0] == pytest.approx(np.full(len(held), vf0), abs=1e-6)   # hold: nothing moves
    assert vf0 + 0.5 < small[:, 0].max() < emax - 0.1           # a small raise stays below it
    assert small[-1, 1] > held[-1, 1] + 0.004                    # and raises the terminal voltage


def test_reconnection_only_when_the_synchro_check_passes():
    """MT1 runs back to no load, disconnects at 2 s and asks to reconnect every interval: the
    masked attempts are ignored (flagged invalid) until the IEEE 1547 check passes, then the
    breaker closes; the vectorised check equals the scalar one of the v0 core throughout."""
    env = ieee37_3mt_v1.parallel_env(horizon=2.5)
    core = env.core
    env.reset(seed=0, options={"scenario": FAR})
    log, k = [], 0
    while env.agents:
        acts = {a: np.zeros(4, int) for a in env.agents}
        if k == 0:
            acts["MT1"] = np.array([0, 5, 0, 0])
        elif k == 100:
            acts["MT1"] = np.array([0, 0, 0, 1])
        elif k > 100 and not core.connected[0, 0]:
            acts["MT1"] = np.array([0, 0, 0, 2])
        off = not core.connected[0, 0]
        legal = bool(core.mask_v1[0, 0, -1])
        scalar = core._sync_ok(core.entry[0], 0, 0) if off else None
        _, _, _, _, infos = env.step(acts)
        log.append((k, off, legal, scalar, bool(core.connected[0, 0]), infos["MT1"]["invalid_action"]))
        k += 1
    tries = [r for r in log if r[0] > 100 and r[1]]
    assert all(r[2] == r[3] for r in tries)                       # the vectorised check is the scalar one
    refused = [r for r in tries if not r[2]]
    closed = [r for r in tries if r[4]]
    assert refused and all(r[5] and not r[4] for r in refused)    # refused: ignored and flagged
    assert len(closed) == 1 and closed[0][2] and not closed[0][5]  # the first legal try closes the breaker
    assert closed[0][0] >= 100 + round(0.1 / 0.02)                # not before reconnect_delay
    assert infos["MT1"]["verdict"] == "stable" and infos["MT1"]["connected"]
    t_off = (closed[0][0] - 100) * 0.02                            # the reconnection refunds the rest
    assert infos["MT1"]["cost_terms"]["e_gen_kwh"] == pytest.approx(core.ledger.p0[0, 0] * t_off / 3.6, rel=1e-9)


def test_isolate_on_aens_v1_saves_the_other_generator():
    scn = Scenario("near-1", "aens", (fault(1, 2, 0.1, 0.2, "keep"),))

    def play(breaker):
        env = aens_v1.parallel_env(f_limits_hz=None)
        env.reset(seed=0, options={"scenario": scn})
        k = 0
        while env.agents:
            acts = {a: np.zeros(4, int) for a in env.agents}
            if k == 6 and "G_P" in env.agents:                    # t = 0.12 s, 20 ms into the fault
                acts["G_P"] = np.array([0, 0, 0, breaker])
            _, _, _, _, infos = env.step(acts)
            k += 1
        return infos, env.core

    infos, core = play(3)
    assert infos["G_S"]["verdict"] == "stable" and infos["G_S"]["connected"] and not infos["G_P"]["connected"]
    assert core.tie_open[0] and core.mask_v1[0, 1, -1] == 0      # the tie is open: no second isolate
    plain, _ = play(1)
    assert plain["G_S"]["verdict"] != "stable"                    # disconnecting alone does not save it


def test_v0_is_untouched_by_the_v1_options():
    env = ieee37_3mt_v0.parallel_env()
    assert env.action_space("MT1").n == 7 and env.observation_space("MT1").shape == (27,)
    assert not env.cfg.allow_reconnect and env.cfg.agent_death
    with pytest.raises(TypeError, match="reward_scale"):
        ieee37_3mt_v0.parallel_env(reward_scale=1.0)


def test_ship_runback_moves_the_governor_reference_and_the_other_generator_picks_up():
    quiet = Scenario("quiet", "aens", ())
    env = aens_v1.parallel_env(horizon=2.0)
    rec = _run(env, quiet, lambda k, a: np.array([0, 5 if (k == 0 and a == "G_P") else 0, 0, 0]),
               lambda c, s: (s.gov[0, 0, rowen.C_FD0], c.win[0, :, 2, -1].copy()))
    fd0, pe = np.array([r[0] for r in rec]), np.array([r[1] for r in rec])
    core = env.core
    assert core.specs[0].fuel_model == "RGOV" and core.floor[0, 0] == 0.0
    assert fd0[0] < core.ref0[0, 0] and fd0[-1] == 0.0                # ramped to ROWEN's no-load fuel
    assert pe[-1, 0] < 0.6 * pe[0, 0] and pe[-1, 1] > 1.15 * pe[0, 1]   # G_P unloads, G_S takes the load
    assert env.core.verdict[0] == "stable"
