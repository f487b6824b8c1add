"""The v1 task of case ``ieee37_mt_sofc`` (its documentation: :data:`__doc__`, built by
:func:`dgenv.envs.v1.task_module` from the facts below)."""

from .v1 import task_module

globals().update(task_module(
    "ieee37_mt_sofc", "IEEE37MTSOFCEnvV1",
    agents='``MT1`` (microturbine: ROWEN, LFPI, SEXS, IEEEST) and ``FC1`` (solid oxide fuel cell with its inverter).',
    pss_table='K = 5, the v0 default table (no controller database for this case): for ``FC1`` the PI-gain table (a fuel cell has no PSS)',
    obs_size=29))
