"""A case's tasks come from its case file and its profile alone: no module per task. Shown on
``ieee37_3mt_ends``, the ``ieee37_3mt`` feeder with its microturbines moved to the ends of three
laterals (buses 26, 31, 35)."""

import importlib
import pickle
from pathlib import Path

import numpy as np
import pytest

import dgenv.envs as E
from dgenv.cases import load_case
from dgenv.cases.profiles import PROFILES
from dgenv.scenario_sets.calibration import table_path
from dgenv.sim.engine import Simulator

ENVS_DIR = Path(E.__file__).parent


@pytest.mark.parametrize("info", list(E.ENVS.values()) + list(E.ENVS_V1.values()), ids=lambda i: i.name)
def test_every_task_module_is_made_from_its_profile(info):
    mod = importlib.import_module(f"dgenv.envs.{info.name}")
    assert mod.__spec__.origin == "dgenv.cases.profiles"
    assert not (ENVS_DIR / f"{info.name}.py").exists()
    cls = getattr(mod, PROFILES[info.case].env_class_name(info.version))
    assert cls.__module__ == mod.__name__ and cls.CASE == info.case
    assert mod.parallel_env().metadata["name"] == info.name
    assert PROFILES[info.case].title.split(",")[0] in mod.__doc__
    assert pickle.loads(pickle.dumps(cls)) is cls                   # the class pickles by its module


def test_an_unknown_task_is_still_an_import_error():
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("dgenv.envs.ieee37_9mt_v0")


def _lines(case):
    return {(r["bus1"], r["bus2"]): (r["r"], r["x"]) for r in case.records("Line")}


def test_ends_case_moves_only_the_microturbines():
    base, ends = load_case("ieee37_3mt"), load_case("ieee37_3mt_ends")
    assert [r["p0"] for r in base.records("PQ")] == [r["p0"] for r in ends.records("PQ")]
    feeder = {k: v for k, v in _lines(base).items() if max(k) < 100}
    assert feeder == {k: v for k, v in _lines(ends).items() if max(k) < 100}
    steps = {k[0]: k[1] for k in _lines(ends) if 100 < k[0] < 200}    # MT terminal bus -> feeder bus
    assert sorted(steps.values()) == [26, 31, 35]
    for model in ("GENROU", "ROWEN", "LFPI", "SEXS", "IEEEST"):
        strip = [{k: v for k, v in r.items() if k not in ("idx", "bus", "gen", "syn", "gov", "avr", "name")}
                 for r in base.records(model)]
        assert strip == [{k: v for k, v in r.items() if k not in ("idx", "bus", "gen", "syn", "gov", "avr", "name")}
                         for r in ends.records(model)], model
    sim = Simulator(ends, record="none")
    assert np.abs(sim.derivatives(0)).max() < 1e-9


def _cct(case):
    import csv

    rows = [r for r in csv.reader(open(table_path(case))) if not r[0].startswith("#")][1:]
    return {tuple(r[:8]): float(r[8]) for r in rows if r[:4] == ["1.0", "1.0", "1.0", "0"]}


def test_the_placement_changes_the_critical_clearing_times():
    """The calibrated CCT tables (nominal point, bolted three-phase faults) of the two placements
    differ by more than 20 ms on several lines, both ways: the sets of the new case are its own."""
    a, b = _cct("ieee37_3mt"), _cct("ieee37_3mt_ends")
    assert a.keys() == b.keys()
    diff = np.array([b[k] - a[k] for k in a if np.isfinite(a[k]) and np.isfinite(b[k])])
    assert (diff > 0.02).sum() >= 3 and (diff < -0.02).sum() >= 3


def test_sets_and_schedules_are_shipped_for_the_new_case():
    from dgenv.scenarios import get_set
    from dgenv.time_only import load_schedule, shipped_path

    sizes = {name: len(get_set(name, "ieee37_3mt_ends")) for name in ("train", "val", "test", "test-ood")}
    assert sizes["train"] == 600 and sizes["val"] == 100 and sizes["test"] == 200 and sizes["test-ood"] > 0
    for version in (0, 1):
        sched = load_schedule(shipped_path(f"ieee37_3mt_ends_v{version}"), "ieee37_3mt_ends", version)
        assert sched["agents"] == ["MT1", "MT2", "MT3"]
