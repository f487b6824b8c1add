"""Rewards, penalties and the IEEE 1547-2018 voltage ride-through envelope.

Reward of agent ``i`` for one control interval ``[t, t + T]`` (horizon ``H``)::

    r_i = - w_speed * (J_LCA,i(t + T) - J_LCA,i(t))          while its DG is connected
          - w_disconnect                                    in the interval it disconnects
          - w_offline * (H - t - T)                         in that interval too, when a
                                                            disconnection is final (no
                                                            reconnection): the lost generation
          - w_offline * T                                   per interval spent disconnected,
                                                            when reconnection is allowed
          - w_voltage * (time outside the ride-through envelope in the interval, s)
          - w_instability                                   when the episode ends by loss of
                                                            synchronism, voltage collapse,
                                                            frequency or divergence (every agent
                                                            connected during the interval; with
                                                            ``failure_shared=True`` every agent
                                                            of the episode, tripped ones
                                                            included); in a system without an
                                                            infinite bus (the ship) the last
                                                            DG's disconnection is a blackout: a
                                                            voltage collapse

``J_LCA,i = integral (omega_i - 1)^2 dt`` is dissertation eq. 4.7 (pu^2 s), integrated by the
engine at every step (``Simulator.j_speed``, trapezoidal). The default ``w_speed = 1e4`` reads
it in percent^2 s, so that a cleared feeder fault gives terms of order 0.1-1 and the penalties
below are comparable (the ship: ``w_speed 200``, :data:`CASE_W_SPEED`, from the case profiles
:data:`dgenv.cases.profiles.PROFILES`). Defaults: ``w_speed 1e4``,
``w_disconnect 1``, ``w_offline 1`` per second, ``w_voltage 10`` per second, ``w_instability 10``.

**Disconnection against failure**: a disconnected DG's rotor is no longer part of
the system, so its J_LCA stops counting; what a disconnection costs is the generation it takes
away. That cost is ``w_offline`` per second offline in both modes: charged interval by interval
when the DG may come back, and up front (the rest of the horizon) when it may not. A DG that
trips at the first interval of a 5 s episode pays ``1 + 4.98 = 5.98``, more than riding through
a typical cleared fault (J terms ~0.1-3) but less than the ``w_instability = 10`` of a failure:
tripping pays only when loss of synchronism is more likely than not, as IEEE 1547's "trip when
you cannot ride through" intends. A flat trip cost of 1 alone would spare a tripping agent every
later speed and instability penalty, and PPO then learns to disconnect early (train/README.md).

**Cooperative failure penalty** (opt-in: the environment option ``failure_shared``,
``EnvConfig.failure_shared``, default False, unitless switch). By default a failure charges
``w_instability`` only to the agents whose DG was connected during the failing interval, so a DG
that tripped earlier escapes it: on the ship, where 78 % of the ``test`` episodes fail with any
fixed controller, the first generator to trip pays about 6 and leaves the failure's 10 to the
one that stays, and PPO learned to trip (``train/README.md``). With ``failure_shared=True`` a
failure charges ``w_instability`` to every agent still in the episode, tripped ones included: a
team penalty, so tripping buys no way out of a failure it does not prevent. A tripped
agent only stays in the episode with ``agent_death=False`` (it is then kept in ``env.agents``,
masked to "keep", reward 0 until the failure's ``w_instability``) or ``allow_reconnect=True``;
``failure_shared=True`` with ``agent_death=True`` and no reconnection raises ``ValueError``
naming the field, since a terminated agent can receive no later reward. Stable episodes and
episodes without a trip before the failure get the same rewards either way; episodes, verdicts
and every benchmark metric other than the reward are unchanged. The default is False, so that the
numbers and policies computed with the per-agent penalty keep their meaning; the policy trained
with ``failure_shared=True`` is documented in ``train/README.md``.

**Ride-through envelope** (:func:`envelope`; evaluated by ``core_kernels.ride_through_sample``): IEEE Std
1547-2018, abnormal operating performance **Category II**, Table 15 (voltage ride-through requirements) with the default
clearing times of Table 14 for the bands where Table 15 requires no ride-through. A sample is
*outside the envelope* when the terminal voltage has been continuously

- below 0.45 pu for more than 0.16 s (Table 15: 0.30-0.45 pu permissive operation 0.16 s;
  below 0.30 pu cease to energise; Table 14 UV2 0.45 pu / 0.16 s),
- below 0.65 pu for more than 0.32 s (0.45-0.65 pu permissive operation 0.32 s),
- below v for more than ``3 + 8.7 (v - 0.65)`` s, for v = 0.66, 0.67 ... 0.88 pu (0.65-0.88 pu
  mandatory operation, linear from 3 s at 0.65 pu to 5 s at 0.88 pu; evaluated on a 0.01 pu
  grid, so the envelope is met up to 0.09 s late),
- above 1.10 pu for more than 1 s, above 1.15 pu for more than 0.5 s, above 1.175 pu for
  more than 0.2 s (Table 15, permissive operation), above 1.20 pu for more than 0.16 s
  (cease to energise; Table 14 OV2 1.20 pu / 0.16 s).

Times are counted in samples of the observation window (``obs_sample_period``): a sample
beyond a threshold adds one period to that threshold's counter, a sample inside resets it.
Only connected DGs are assessed (a disconnected DG has nothing to ride through).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..cases.profiles import PROFILES
from .options import DEFAULTS

_UNDER = [(0.45, 0.16), (0.65, 0.32)] + [(round(v, 2), 3.0 + 8.7 * (round(v, 2) - 0.65))
                                         for v in np.arange(0.66, 0.8801, 0.01)]
_OVER = [(1.10, 1.0), (1.15, 0.5), (1.175, 0.2), (1.20, 0.16)]


@dataclass(frozen=True)
class RewardWeights:
    """Reward weights (see the module docstring); all must be finite and >= 0."""

    w_speed: float = DEFAULTS["w_speed"]
    w_disconnect: float = DEFAULTS["w_disconnect"]
    w_offline: float = DEFAULTS["w_offline"]
    w_voltage: float = DEFAULTS["w_voltage"]
    w_instability: float = DEFAULTS["w_instability"]

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ValueError(f"{name}: must be a finite number >= 0, got {v!r}")


CASE_W_SPEED = {case: p.w_speed for case, p in PROFILES.items() if p.w_speed is not None}
"""Per-case default ``w_speed`` (``CaseProfile.w_speed``) where 1e4 misreads the case: the
ship's generators (H = 0.1 s, no infinite bus) swing about 60 times more than the feeder's
microturbines (fixed PSS on the ``test`` sets: mean J_LCA per DG 5.6e-3 pu^2 s on ``aens``
against 9.5e-5 on ``ieee37_3mt``), so 1e4 made the speed term of a ship episode about 55 per
agent and dwarfed a failure's 10; 200 puts it at about 1 per agent, as on the feeder."""


def default_weights(case: str, **given) -> RewardWeights:
    """The reward weights of ``case`` (:data:`CASE_W_SPEED`) with the ``given`` ones on top."""
    if "w_speed" not in given and case in CASE_W_SPEED:
        given["w_speed"] = CASE_W_SPEED[case]
    return RewardWeights(**given)


def envelope() -> tuple:
    """``(under_v, under_t, over_v, over_t)``: thresholds (pu) and allowed times (s), as arrays."""
    return (np.array([v for v, _ in _UNDER]), np.array([t for _, t in _UNDER]),
            np.array([v for v, _ in _OVER]), np.array([t for _, t in _OVER]))
