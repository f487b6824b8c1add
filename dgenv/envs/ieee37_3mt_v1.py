"""The v1 task of case ``ieee37_3mt`` (its documentation: :data:`__doc__`, built by
:func:`dgenv.envs.v1.task_module` from the facts below)."""

from .v1 import task_module

globals().update(task_module(
    "ieee37_3mt", "IEEE37ThreeMTEnvV1",
    agents='``MT1``, ``MT2``, ``MT3`` (microturbines: ROWEN prime mover, LFPI load-following PI, SEXS, IEEEST).',
    pss_table="K = 5: PSS off, the case's PSS, the 3 distinct GPSO designs of each MT in ``controller_db_ieee37_3mt.json``",
    obs_size=29))
