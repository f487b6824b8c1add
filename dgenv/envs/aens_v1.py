"""The v1 task of case ``aens`` (its documentation: :data:`__doc__`, built by
:func:`dgenv.envs.task_modules.task_module` from the options table and the case's profile)."""

from .task_modules import task_module

globals().update(task_module("aens", "AENSEnvV1", 1))
