"""Scenario data: validation, JSON round trip, operating points at rest, events on the network."""

import json

import numpy as np
import pytest

from dgenv.scenarios import Disturbance, Scenario, fault, load_step, system_for
from dgenv.sim.engine import Simulator


def test_round_trip_and_hashing():
    s = Scenario("s1", "ieee37_3mt", (load_step(0.1, 1.1), fault(4, 5, 0.1, 0.22, "keep", code=1, x=0.01)),
                 load_scale=1.1, missing_controllers=("MT1",), tags=("near-critical",), meta={"cct": 0.2})
    back = Scenario.from_dict(json.loads(json.dumps(s.to_dict())))
    assert back == s and hash(back) == hash(s)
    assert s.fault_class == (4, 5, 1) and s.t_disturbance == 0.1 and s.t_cleared == pytest.approx(0.22)


@pytest.mark.parametrize("kwargs, message", [
    (dict(kind="fault", t_on=0.1, t_off=0.2, a=4, b=5, code=7), "code"),
    (dict(kind="fault", t_on=0.2, t_off=0.1, a=4, b=5, code=0), "t_off"),
    (dict(kind="fault", t_on=0.1, t_off=0.2, a=4, b=5, code=0, mode="open"), "mode"),
    (dict(kind="fault", t_on=0.1, a=4, b=5, code=0), "clearing time"),
    (dict(kind="quake", t_on=0.1), "kind"),
    (dict(kind="load_step", t_on=-1.0), "t_on"),
])
def test_bad_disturbances_name_the_field(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Disturbance(**kwargs)


def test_bad_scenarios_name_the_field():
    with pytest.raises(ValueError, match="load_scale"):
        Scenario("x", "ieee37_3mt", load_scale=0.0)
    with pytest.raises(ValueError, match="unknown field"):
        Scenario.from_dict({"id": "x", "case": "ieee37_3mt", "load": 1.0})
    with pytest.raises(ValueError, match="bus 99"):
        Scenario("x", "ieee37_3mt", (fault(99, 5, 0.1, 0.2),)).sim_events(system_for("ieee37_3mt").net)


def test_operating_points_start_at_rest_and_differ():
    base = system_for("ieee37_3mt")
    heavy = system_for("ieee37_3mt", 1.2, 0.9, 2.0)
    assert system_for("ieee37_3mt", 1.2, 0.9, 2.0) is heavy                    # cached
    sim = Simulator(heavy, record="gens")
    assert np.abs(sim.derivatives(0)).max() < 1e-8
    p_sub = lambda s: sum(v.real for v in s.pf.gen_s.values())               # noqa: E731
    assert p_sub(heavy) > p_sub(base)                                        # more load, less DG
    assert heavy.pf.vm(1) < base.pf.vm(1)                                    # weaker substation
