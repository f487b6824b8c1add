"""The v0 task of case ``ieee37_mt_sofc`` (its documentation: :data:`__doc__`, built by
:func:`dgenv.envs.task_modules.task_module` from the options table and the case's profile)."""

from .task_modules import task_module

globals().update(task_module("ieee37_mt_sofc", "IEEE37MTSOFCEnv", 0))
