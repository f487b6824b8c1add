"""The ship's ``isolate`` action: disconnect a generator and open the bus-tie in one instant, so
the other side keeps its generator through a fault the ship loses with any fixed controller."""

import numpy as np
import pytest

from dgenv.envs import aens_v0, ieee37_3mt_v0
from dgenv.envs.vector import DGVectorEnv
from dgenv.scenarios import Scenario, fault

K = 5                                 # the default settings table


def _fault_near_bus_1(t_clear=0.2):
    return Scenario("near-1", "aens", (fault(1, 2, 0.1, t_clear, "keep"),))


def _play(env, act_for_gp, t_act=0.12):
    """One episode: G_P takes ``act_for_gp`` at t = ``t_act`` s, everything else keeps."""
    obs, infos = env.reset(seed=0, options={"scenario": _fault_near_bus_1()})
    masks = []
    k = 0
    while env.agents:
        acts = {a: 0 for a in env.agents}
        if abs(k * 0.02 - t_act) < 1e-9 and "G_P" in env.agents:
            acts["G_P"] = act_for_gp
        _, _, _, _, infos = env.step(acts)
        masks.append({a: infos[a]["action_mask"].copy() for a in infos})
        k += 1
    return infos, masks, env.core


def test_isolating_the_faulted_side_saves_the_other_generator():
    env = aens_v0.parallel_env(isolate=True, f_limits_hz=None)
    assert env.action_space("G_P").n == K + 3                           # keep, 5 settings, disconnect, isolate
    iso = K + 2
    infos, masks, core = _play(env, iso)
    assert infos["G_S"]["verdict"] == "stable" and infos["G_S"]["connected"]
    assert not core.connected[0, env.possible_agents.index("G_P")]             # G_P left with its side
    sim = core.entry[0].sim
    assert not sim._cond[0].line_on[sim.system.net.line_index["TIE"]]    # the bus-tie is open
    assert masks[10]["G_S"][iso] == 0 and masks[10]["G_S"][K + 1] == 1   # the tie is open: isolate no more
    plain, _, _ = _play(aens_v0.parallel_env(isolate=True, f_limits_hz=None), K + 1)
    assert plain["G_S"]["verdict"] != "stable"                            # disconnecting alone does not save it
    kept, _, _ = _play(aens_v0.parallel_env(f_limits_hz=None), 0)
    assert kept["G_S"]["verdict"] != "stable"                             # nor does keeping the case's settings


def test_isolate_is_masked_like_a_disconnection_and_reset_closes_the_tie():
    vec = DGVectorEnv("aens", num_envs=2, isolate=True, scenarios=[_fault_near_bus_1()])
    vec.reset(seed=0)
    c = vec.core
    assert c.mask[:, :, K + 2].all()                                      # legal at the start
    _, _, te, tr, info = vec.step(np.array([[K + 2, 0], [0, 0]]))
    assert c.tie_open.tolist() == [True, False] and not info["invalid_action"].any()
    assert c.mask[0, :, K + 2].sum() == 0 and c.mask[1, :, K + 2].all()
    _, _, _, _, info = vec.step(np.array([[0, K + 2], [0, 0]]))         # slot 0: the tie is open already
    assert info["invalid_action"][0].tolist() == [False, True] and c.connected[0, 1]
    c.reset_slots([0], [_fault_near_bus_1()])
    assert not c.tie_open[0] and c.mask[0, :, K + 2].all()


@pytest.mark.parametrize("bad, match", [
    (lambda: ieee37_3mt_v0.parallel_env(isolate=True), "isolate: case ieee37_3mt has no bus-tie"),
    (lambda: aens_v0.parallel_env(isolate=True, action_mode="continuous"), "isolate"),
    (lambda: aens_v0.parallel_env(isolate=True, allow_disconnect=False), "isolate"),
    (lambda: aens_v0.parallel_env(isolate="yes"), "isolate: must be True or False"),
])
def test_bad_isolate_options_raise(bad, match):
    with pytest.raises(ValueError, match=match):
        bad().reset(seed=0)


def test_without_the_option_the_action_space_is_unchanged():
    env = aens_v0.parallel_env()
    assert env.action_space("G_P").n == K + 2
    env.reset(seed=0)
    assert env.core.iso_action == -1
