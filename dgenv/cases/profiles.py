"""The profile of each shipped environment case: everything about a case that is not in its case file.

A case's environment is its case file (``dgenv/cases/data/<case>.json``, the network and the
devices) plus one :class:`CaseProfile` here: the environment's names and title, the default
scenario list's faults, the bus-tie, the per-case reward defaults, the operating points of the
scenario-set calibration and of ``test-ood``, the shipped controller database and classifier
files (``dgenv/data``), and which benches and stores include the case. The tables the rest of
the package reads are derived from :data:`PROFILES`:

- ``dgenv.envs.defaults``: ``ENVS``, ``ENVS_V1`` (``env_module``, ``gym_name``, ``title``),
  ``CASE_BUS_TIE`` (``bus_tie``), :func:`~dgenv.envs.defaults.default_scenarios` (``default_faults``);
- ``dgenv.envs.reward.CASE_W_SPEED`` (``w_speed``), ``dgenv.envs.cost_reward.REWARD_SCALE``
  (``reward_scale``);
- ``dgenv.envs.task_docs.TASKS`` (``agents``, ``dgs``, ``where``, ``k_v1``, ``pss_v1``,
  ``controller_db``), ``dgenv.envs.pss_table.database_path`` (``controller_db``);
- ``dgenv.scenario_sets.calibration.OPERATING_POINTS`` (``operating_points``),
  ``dgenv.scenario_sets.ood.OOD_POINTS`` and ``IN_RANGE_POINTS`` (``ood_points``,
  ``ood_in_range_points``), ``dgenv.scenario_sets.store.CASES`` and ``SET_CASES``
  (``scenario_sets``, ``named_sets``), the case of each ``dgenv.scenario_sets.named.SECTION_FAULTS``
  set (``named_sets``);
- ``dgenv.speed.environments.CASES`` (``speed_bench``), the per-case speeds of
  ``dgenv.speed.simulator`` (``sim_bench_line``);
- ``dgenv.baselines.classifier_data.FEEDER_CASES`` and ``NETWORK_CASES`` (``classifier_classes``),
  ``dgenv.baselines.classifier.shipped_path`` (:func:`classifier_file`; the shipped ones:
  ``classifier_agents``), ``dgenv.agents_reference.mas.SHIPPED_DB`` (``controller_db``).

This module is data and small accessors only; it imports only the standard library (nothing
from the scenario sets, the environments, the baselines or the agents), so that the data flows
one way: case data, simulator, scenarios, environments, policies. ``tests/test_case_profiles.py`` checks
each derived table against the profiles and that every file a profile names is shipped.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product
from pathlib import Path

#: the package folder ``dgenv/``; a profile's files are relative to it (:meth:`CaseProfile.files`)
PACKAGE_DIR = Path(__file__).resolve().parent.parent
#: ``(load_scale, dispatch_scale, substation_x_scale)`` of the case as its file stands
NOMINAL = (1.0, 1.0, 1.0)
#: the classifier architectures shipped for every DG of :attr:`CaseProfile.classifier_agents`
SHIPPED_CLASSIFIER_ARCHS = ("table-4.7", "modern")
#: :attr:`CaseProfile.classifier_classes`: the 22 lines of Table B.1 / Appendix E, or the rule
#: "first line of each fault bus" applied to the case's own network
CLASSIFIER_CLASSES = ("table-b1", "network")


@dataclass(frozen=True, kw_only=True)
class CaseProfile:
    """What the package needs to know about one case besides its case file.

    Operating points are ``(load_scale, dispatch_scale, substation_x_scale)`` triples
    (dimensionless factors on the case file's loads, DG dispatch and substation reactance).
    File names are relative to ``dgenv/data``.
    """

    case: str                     #: case file ``dgenv/cases/data/<case>.json``
    title: str                    #: the environments' title (module docstrings, ``EnvInfo.title``)
    env_module: str               #: PettingZoo module stem: ``dgenv.envs.<env_module>_v0`` / ``_v1``
    gym_name: str                 #: Gymnasium id stem: ``dgenv/<gym_name>-v0`` / ``-v1``
    env_class: str                #: the v0 task's environment class (v1: the same with ``V1``)
    agents: tuple                 #: ``(agent id, controller model)`` of each DG agent, in order
    dgs: str                      #: what the DGs are (task docstrings, ``## Description``)
    where: str                    #: the dissertation's place for the case
    #: the default scenario list: bolted three-phase faults ``((a, b), t_on s, t_off s)`` at the
    #: ``a`` end of line ``a-b``, each in both clearing modes (:mod:`dgenv.envs.defaults`)
    default_faults: tuple
    bus_tie: str | None = None    #: ``Line`` idx the ``isolate`` action opens, or None (no bus-tie)
    #: v0 ``w_speed`` (reward per pu^2 s of J_LCA) where the global default misreads the case;
    #: None: the default of :data:`dgenv.envs.options.DEFAULTS`
    w_speed: float | None = None
    reward_scale: float           #: v1 ``reward_scale``: kWh-equivalent per reward unit
    k_v1: int                     #: settings per agent of the v1 PSS table (:mod:`dgenv.envs.pss_table`)
    pss_v1: str                   #: where the v1 table's rows come from (task docstrings; the database named after)
    controller_db: str | None = None   #: shipped GPSO controller database (``dgenv/data``), or None
    classifier_agents: tuple = ()      #: DGs with shipped classifiers (:data:`SHIPPED_CLASSIFIER_ARCHS` each)
    classifier_classes: str       #: one of :data:`CLASSIFIER_CLASSES`
    operating_points: tuple       #: the calibrated grid of the CCT tables and the drawn sets
    ood_points: tuple = ()        #: ``test-ood``'s points outside :attr:`operating_points`
    ood_in_range_points: tuple = ()    #: ``test-ood``'s points on the grid
    scenario_sets: bool = True    #: ships ``train``/``val``/``test``/``test-ood`` (``dgenv/scenario_sets``)
    named_sets: tuple = ()        #: the dissertation's own sets shipped for the case
    speed_bench: bool = True      #: measured by ``dgenv bench --env`` (:mod:`dgenv.speed.environments`)
    #: line ``(a, b)`` of the 50 ms fault of the simulator bench's per-case speeds, or None
    sim_bench_line: tuple | None = None

    def __post_init__(self):
        if self.classifier_classes not in CLASSIFIER_CLASSES:
            raise ValueError(f"{self.case}: classifier_classes must be one of {CLASSIFIER_CLASSES}, "
                             f"got {self.classifier_classes!r}")

    def env_class_name(self, version: int) -> str:
        """The environment class name of task ``version`` (0 or 1)."""
        return self.env_class + ("V1" if version == 1 else "")

    def env_name(self, version: int) -> str:
        """The PettingZoo module name of task ``version`` (0 or 1)."""
        return f"{self.env_module}_v{version}"

    def gym_id(self, version: int) -> str:
        """The Gymnasium id of task ``version`` (0 or 1)."""
        return f"dgenv/{self.gym_name}-v{version}"

    def classifier_files(self) -> tuple:
        """The shipped classifier weight files (``.pt``; each with its ``.json`` sidecar)."""
        return tuple(classifier_file(self.case, g, a) for g in self.classifier_agents
                     for a in SHIPPED_CLASSIFIER_ARCHS)

    def files(self) -> tuple:
        """Every file the profile names, relative to ``dgenv/``: the case file, the controller
        database, the classifiers and their sidecars."""
        out = [f"cases/data/{self.case}.json"]
        if self.controller_db:
            out.append(f"data/{self.controller_db}")
        for pt in self.classifier_files():
            out += [f"data/{pt}", f"data/{pt[:-len('.pt')]}.json"]
        return tuple(out)


def classifier_file(case: str, gen: str, arch: str) -> str:
    """The file name (in ``dgenv/data``) of the shipped classifier of ``case``/``gen``/``arch``."""
    return f"classifier_{case}_{gen}_{arch}.pt"


_MT = "microturbine (ROWEN prime mover, LFPI load-following PI, SEXS exciter, IEEEST stabiliser)"
# the feeders' calibrated grid. ieee37_3mt: MTs at 78 % of their turbines, so dispatch 0.8-1.2
# is feasible; ieee37_2mt and ieee37_mt_sofc run their MT at 95 % of its turbine: dispatch up to
# 1.05 (99.75 %, the PI's limit)
_FEEDER_GRID = tuple(product((0.8, 1.0, 1.2), (0.8, 1.0, 1.2), (1.0, 2.0, 3.0)))
_FEEDER_GRID_95 = tuple(product((0.8, 1.0, 1.2), (0.8, 1.0, 1.05), (1.0, 2.0, 3.0)))
# test-ood: load 0.6 / 1.4, dispatch 0.6, substation impedance 4 x, one combined stress
_FEEDER_OOD = ((0.6, 1.0, 1.0), (1.4, 1.0, 1.0), (1.0, 0.6, 1.0), (1.0, 1.0, 4.0), (1.4, 1.05, 4.0))
# also dispatch 1.25 (and the combined stress at 1.2): the MTs of ieee37_3mt and ieee37_3mt_ends
# run at 78 % of their turbines
_FEEDER_OOD_78 = ((0.6, 1.0, 1.0), (1.4, 1.0, 1.0), (1.0, 0.6, 1.0), (1.0, 1.25, 1.0), (1.0, 1.0, 4.0),
                  (1.4, 1.2, 4.0))

#: the profiles, in the order of the environments (and of every per-case table derived from them)
PROFILES = {p.case: p for p in (
    CaseProfile(
        case="ieee37_2mt", env_module="ieee37_2mt", gym_name="IEEE37-2MT",
        env_class="IEEE37TwoMTEnv",
        title="IEEE 37-node feeder, microturbines at buses 13 and 36 (section 4.4.1)",
        agents=(("MT1", "IEEEST"), ("MT2", "IEEEST")), dgs=f"each agent a {_MT}", where="section 4.4.1",
        # dissertation section 4.4.1
        default_faults=(((30, 31), 0.1, 0.2), ((1, 2), 0.1, 0.15), ((10, 11), 0.1, 0.15)),
        reward_scale=0.05,
        k_v1=8, pss_v1="PSS off, the case's PSS, 6 of the 17 distinct GPSO designs of each MT",
        controller_db="controller_db_ieee37_2mt.json", classifier_agents=("MT1", "MT2"),
        classifier_classes="table-b1",
        operating_points=_FEEDER_GRID_95, ood_points=_FEEDER_OOD,
        ood_in_range_points=(NOMINAL, (0.8, 0.8, 2.0), (1.2, 1.05, 3.0)),
        named_sets=("section-4.4.1",),
    ),
    CaseProfile(
        case="ieee37_3mt", env_module="ieee37_3mt", gym_name="IEEE37-3MT",
        env_class="IEEE37ThreeMTEnv",
        title="IEEE 37-node feeder, three microturbines at buses 6, 12, 15 (sections 4.2, 4.4.2, 4.5)",
        agents=(("MT1", "IEEEST"), ("MT2", "IEEEST"), ("MT3", "IEEEST")), dgs=f"each agent a {_MT}",
        where="sections 4.2, 4.4.2 and 4.5",
        # dissertation section 4.4.2
        default_faults=(((1, 2), 0.1, 0.2), ((4, 5), 0.1, 0.2), ((8, 9), 0.1, 0.2)),
        reward_scale=0.05,
        k_v1=5, pss_v1="PSS off, the case's PSS, the 3 distinct GPSO designs of each MT",
        controller_db="controller_db_ieee37_3mt.json", classifier_agents=("MT1", "MT2", "MT3"),
        classifier_classes="table-b1",
        operating_points=_FEEDER_GRID,
        ood_points=_FEEDER_OOD_78,
        ood_in_range_points=(NOMINAL, (0.8, 0.8, 2.0), (1.2, 1.2, 3.0)),
        named_sets=("table-4.8", "table-4.8-trip", "section-4.4.2"),
        sim_bench_line=(4, 5),
    ),
    CaseProfile(
        case="ieee37_mt_sofc", env_module="ieee37_mt_sofc", gym_name="IEEE37-MT-SOFC",
        env_class="IEEE37MTSOFCEnv",
        title="IEEE 37-node feeder, microturbine at bus 11 and fuel cell at bus 13 (section 4.3)",
        agents=(("MT1", "IEEEST"), ("FC1", "SOFC")),
        dgs=f"`MT1` a {_MT}, `FC1` a solid oxide fuel cell with its inverter (PI gains of its power "
            "conditioning unit)",
        where="section 4.3",
        # dissertation section 4.3.3
        default_faults=(((30, 31), 0.1, 0.15), ((4, 5), 0.1, 0.12)),
        reward_scale=0.05,
        k_v1=5, pss_v1="the v0 default table (no controller database for this case); for `FC1` its PI-gain "
                       "table (a fuel cell has no PSS)",
        classifier_classes="table-b1",
        operating_points=_FEEDER_GRID_95, ood_points=_FEEDER_OOD,
        ood_in_range_points=(NOMINAL, (0.8, 0.8, 2.0), (1.2, 1.05, 3.0)),
        sim_bench_line=(4, 5),
    ),
    CaseProfile(
        case="aens", env_module="aens", gym_name="AENS",
        env_class="AENSEnv",
        title="All-electric naval ship, two gas-turbine generators (chapter 5)",
        agents=(("G_P", "IEEEST"), ("G_S", "IEEEST")),
        dgs="each agent a gas-turbine generator (ROWEN with Rowen's droop governor RGOV, SEXS, IEEEST); "
            "the propulsion motors `IM_P`, `IM_S` are machines of the simulation, not agents",
        where="chapter 5",
        # chapter 5 (section 5.4.1): 0.1-0.2 s near bus 1 and near bus 3; also cleared in 20 ms
        # (inside the ship's CCT)
        default_faults=(((1, 2), 0.1, 0.2), ((3, 4), 0.1, 0.2), ((1, 2), 0.1, 0.12), ((3, 4), 0.1, 0.12)),
        # docs/cases.md: the ship's two sides are joined by a normally closed tie between the
        # main switchboards, buses 1 and 11
        bus_tie="TIE",
        # the ship's generators (H = 0.1 s, no infinite bus) swing about 60 times more than the
        # feeder's microturbines: dgenv.envs.reward.CASE_W_SPEED
        w_speed=200.0,
        reward_scale=0.2,
        k_v1=8, pss_v1="PSS off, the case's PSS, 6 distinct GPSO designs of each generator",
        controller_db="controller_db_aens.json", classifier_agents=("G_P", "G_S"),
        classifier_classes="network",
        # no substation; the starboard generator is the PV (dispatch), the port one the slack,
        # each turbine 59 kW: the points keep both at or below 55 kW (93 %)
        operating_points=tuple((lo, d, 1.0) for lo, d in ((0.8, 0.9), (0.8, 1.0), (0.8, 1.1), (0.9, 0.9),
                                                          (0.9, 1.0), (0.9, 1.1), (1.0, 0.9), (1.0, 1.0),
                                                          (1.0, 1.1), (1.1, 1.1))),
        # only below the grid: load 0.6 / 0.7, dispatch 0.6 / 0.8 (both turbines within 59 kW)
        ood_points=((0.6, 0.6, 1.0), (0.7, 0.8, 1.0), (0.6, 1.0, 1.0)),
        ood_in_range_points=(NOMINAL, (0.8, 0.9, 1.0), (1.1, 1.1, 1.0)),
        named_sets=("chapter-5",),
        sim_bench_line=(3, 4),
    ),
    CaseProfile(
        case="ieee37_3mt_ends", env_module="ieee37_3mt_ends", gym_name="IEEE37-3MT-ENDS",
        env_class="IEEE37ThreeMTEndsEnv",
        title="IEEE 37-node feeder, three microturbines at the lateral ends, buses 26, 31, 35",
        agents=(("MT1", "IEEEST"), ("MT2", "IEEEST"), ("MT3", "IEEEST")), dgs=f"each agent a {_MT}",
        where="sections 4.2 and 4.4.2, with the microturbines moved to the ends of three laterals",
        # the disturbances of section 4.4.2, for a comparison with ieee37_3mt
        default_faults=(((1, 2), 0.1, 0.2), ((4, 5), 0.1, 0.2), ((8, 9), 0.1, 0.2)),
        reward_scale=0.05,
        k_v1=5, pss_v1="the v0 default table (no controller database for this case)",
        classifier_classes="table-b1",
        operating_points=_FEEDER_GRID,
        ood_points=_FEEDER_OOD_78,
        ood_in_range_points=(NOMINAL, (0.8, 0.8, 2.0), (1.2, 1.2, 3.0)),
        speed_bench=False,
    ),
)}


def profile(case: str) -> CaseProfile:
    """The :class:`CaseProfile` of ``case``; ValueError naming it and the known cases otherwise."""
    try:
        return PROFILES[case]
    except (KeyError, TypeError):
        raise ValueError(f"case {case!r}: no profile (known cases: {', '.join(PROFILES)})") from None


def cases_where(field: str) -> tuple:
    """The cases whose profile's ``field`` is set (true, non-empty, not None), in profile order."""
    return tuple(c for c, p in PROFILES.items() if getattr(p, field) not in (None, False, ()))


def named_set_case(name: str) -> str:
    """The case that ships the dissertation set ``name`` (:attr:`CaseProfile.named_sets`)."""
    owners = [c for c, p in PROFILES.items() if name in p.named_sets]
    if len(owners) != 1:
        known = [n for p in PROFILES.values() for n in p.named_sets]
        raise ValueError(f"named set {name!r}: {'shipped by ' + ', '.join(owners) if owners else 'unknown'} "
                         f"(named sets: {', '.join(known)})")
    return owners[0]


__all__ = ["CLASSIFIER_CLASSES", "NOMINAL", "PACKAGE_DIR", "PROFILES", "SHIPPED_CLASSIFIER_ARCHS", "CaseProfile",
           "cases_where", "classifier_file", "named_set_case", "profile"]
