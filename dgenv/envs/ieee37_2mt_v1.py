"""The v1 task of case ``ieee37_2mt`` (its documentation: :data:`__doc__`, built by
:func:`dgenv.envs.v1.task_module` from the facts below)."""

from .v1 import task_module

globals().update(task_module(
    "ieee37_2mt", "IEEE37TwoMTEnvV1",
    agents='``MT1``, ``MT2`` (microturbines: ROWEN prime mover, LFPI load-following PI, SEXS, IEEEST).',
    pss_table="K = 8: PSS off, the case's PSS, 6 of the 17 distinct GPSO designs of each MT in ``controller_db_ieee37_2mt.json``",
    obs_size=32))
