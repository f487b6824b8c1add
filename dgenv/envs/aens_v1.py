"""The v1 task of case ``aens`` (its documentation: :data:`__doc__`, built by
:func:`dgenv.envs.v1.task_module` from the facts below)."""

from .v1 import task_module

globals().update(task_module(
    "aens", "AENSEnvV1",
    agents="``G_P``, ``G_S`` (gas-turbine generators: ROWEN with Rowen's droop governor RGOV, SEXS, IEEEST; the motors are no agents).",
    pss_table="K = 8: PSS off, the case's PSS, 6 distinct GPSO designs of each generator in ``controller_db_aens.json``",
    obs_size=32))
