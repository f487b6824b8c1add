"""Speed measurements of dgenv, each a JSON-ready record with the machine it ran on
(``dgenv bench [--env|--gpso|--train|--cold-start] --json``):

- :mod:`dgenv.speed.simulator` (``dgenv bench``): the simulator against ANDES on the same
  IEEE-37 (3 MT) fault, single-scenario time, batched throughput and accuracy;
- :mod:`dgenv.speed.environments` (``dgenv bench --env``): environment steps per second with
  random actions, one parallel env and the vector env, v0 and v1 tasks;
- :mod:`dgenv.speed.gpso` (``dgenv bench --gpso``): the GPSO design of three PSSs and one
  generation's batched evaluation against one by one;
- :mod:`dgenv.speed.training` (``dgenv bench --train``, also ``python -m dgenv.speed --train``):
  the native batched PPO against the SB3 shared PPO on one task;
- :mod:`dgenv.speed.cold_start` (``dgenv bench --cold-start``): seconds to the first
  environment step and to a 5 s ``dgenv simulate``, from an empty numba cache and warm.

:mod:`dgenv.speed.common` holds what they share (:func:`~dgenv.speed.common.machine`,
:class:`~dgenv.speed.common.Stages`). Nothing is imported here, so that ``dgenv --help`` and the
other commands do not load the measurements.
"""
