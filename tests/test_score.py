"""dgenv.score and dgenv.envs.cost: the episode cost, the normalised score and its statistics."""

import numpy as np
import pytest

from dgenv.envs.cost import RIDE_THROUGH_V, cost_weights, episode_cost, j_cost_kwh, trip_permitted, update_held
from dgenv.score import family_bootstrap, iqm, normalised_scores, prob_improvement, share


def test_trip_permitted_follows_category_iii():
    held0 = [0.0] * len(RIDE_THROUGH_V)
    assert not trip_permitted(1.0, held0, 60.0, 60.0)          # continuous operation: must stay
    assert not trip_permitted(0.3, [0.5, 0.5, 0.5, 0.0], 60.0, 60.0)   # below 0.5 pu for 0.5 s < 1 s
    assert trip_permitted(0.3, [1.0, 1.0, 1.0, 0.0], 60.0, 60.0)       # held 1 s: permitted
    assert trip_permitted(1.25, held0, 60.0, 60.0)             # above 1.2 pu: cease to energise
    assert trip_permitted(1.0, held0, 56.9, 60.0) and trip_permitted(1.0, held0, 61.9, 60.0)
    assert not trip_permitted(1.0, held0, 57.1, 60.0)
    assert trip_permitted(1.0, held0, 47.0, 50.0) and not trip_permitted(1.0, held0, 49.0, 50.0)


def test_update_held_counts_continuous_time():
    held = np.zeros((2, len(RIDE_THROUGH_V)))
    for v in (0.4, 0.4, 0.6):
        update_held(held, np.array([v, 1.0]), 0.02)
    assert held[0, 0] == 0.0                     # 0.6 pu ends the below-0.5 run
    assert held[0, 1] == pytest.approx(0.06)     # below 0.7 since the first sample
    assert np.all(held[1] == 0.0)


def test_cost_weights_and_cost():
    w = cost_weights("ieee37_3mt", [0.125, 0.125, 0.125], 5.0)
    assert w.w_j == pytest.approx(1e4 * 0.125 / 3.6)           # w_speed / w_offline x mean MW, kWh per pu^2 s
    ship = cost_weights("aens", [0.05, 0.05], 5.0)
    assert ship.w_j == pytest.approx(200 * 0.05 / 3.6)
    jc = j_cost_kwh([1e-4, 1e-2, 0.0], [0.125, 0.125, 0.125], w)
    assert jc[0] == pytest.approx(w.w_j * 1e-4)
    assert jc[1] == pytest.approx(0.125 * 5.0 / 3.6)            # capped at the DG's whole-horizon generation
    c = episode_cost({"e_gen_kwh": 0.1, "e_ns_kwh": 0.01, "j_cost_kwh": float(jc.sum()), "rt_trip_kwh": 0.2}, w)
    assert c == pytest.approx(0.1 + 0.2 + 10 * 0.01 + jc.sum())
    with pytest.raises(ValueError, match="horizon"):
        cost_weights("ieee37_3mt", [0.1], 0.0)


def test_normalised_score_anchors():
    fixed, oracle, worst = np.array([1.0, 1.0, 1.0, 1.0]), np.array([0.5, 0.5, 0.5, 1.0]), np.array([3.0] * 4)
    cost = np.array([1.0, 0.5, 2.0, 1.0])
    s = normalised_scores(cost, fixed, oracle, worst)
    assert s[0] == 0.0 and s[1] == pytest.approx(100.0)
    assert s[2] == pytest.approx(-50.0)                          # half way to the lower anchor
    assert s[3] == 0.0                                           # no headroom: fixed and oracle tie at 0
    assert normalised_scores([9.0], [1.0], [0.5], [3.0])[0] == -100.0     # floored
    assert normalised_scores([0.25], [1.0], [0.5], [3.0])[0] == pytest.approx(150.0)   # beats the search
    with pytest.raises(ValueError, match="shape"):
        normalised_scores([1.0], [1.0, 2.0], [1.0], [1.0])


def test_iqm_and_probability_of_improvement():
    assert iqm([0, 1, 2, 3, 100, -100, 1, 2]) == pytest.approx(np.mean([1, 1, 2, 2]))   # sorted, middle half
    assert prob_improvement([1, 2, 3], [0, 2, 4]) == pytest.approx((1 + 0.5 + 0) / 3)
    sh = share([True, False, True, True])
    assert sh["value"] == 0.75 and sh["lo"] < 0.75 < sh["hi"]


def test_family_bootstrap_resamples_families():
    # two families: one of 9 identical scenarios (value 0), one of a single scenario (value 1);
    # resampling families (not scenarios) gives means 0, 0.1 or 1 only, and a wide interval
    x = np.array([0.0] * 9 + [1.0])
    fam = ["a"] * 9 + ["b"]
    value, lo, hi = family_bootstrap(np.mean, [x], fam, seed=1, resamples=500)
    assert value == pytest.approx(0.1)
    assert lo == 0.0 and hi == 1.0


def test_tracker_charges_a_trip_to_the_horizon():
    """A DG tripped at t = 0.2 s in an undisturbed feeder: its generation from then to the
    horizon, once more for tripping inside the ride-through region, and no load lost."""
    from dgenv.envs import make_parallel
    from dgenv.scenarios import Scenario
    from dgenv.score import CostTracker

    scn = Scenario(id="quiet", case="ieee37_3mt", disturbances=())
    env = make_parallel("ieee37_3mt", scenarios=[scn], agent_death=False)
    obs, infos = env.reset(seed=0)
    core = env.unwrapped.core
    tr = CostTracker(core)
    tr.start([0])
    trip = core.K + 1
    for k in range(core.cfg.n_steps):
        acts = {a: (trip if (k == 10 and a == "MT1") else 0) for a in env.agents}
        env.step(acts)
        tr.after_step([0])
    t = tr.terms(0)
    p0 = tr.p0[0, 0]
    assert p0 > 0.1
    assert t["trips"] == 1 and t["rt_trips"] == 1 and t["e_ns_kwh"] == 0.0
    assert t["e_gen_kwh"] == pytest.approx(p0 * (5.0 - 0.2) / 3.6, rel=1e-9)
    assert t["rt_trip_kwh"] == pytest.approx(p0 * 5.0 / 3.6, rel=1e-9)
    assert t["cost"] == pytest.approx(t["e_gen_kwh"] + t["rt_trip_kwh"] + t["j_cost_kwh"])
