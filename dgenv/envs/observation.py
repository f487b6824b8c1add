"""Observation channels of the agents and of the global state, with their normalisation.

A local control agent measures only its own DG (dissertation Figs. 3.24-3.25: terminal voltage,
speed and power at its bus). Its observation is a float32 vector, channel by channel:

====================  ======  ===================================================================
channel               count   value
====================  ======  ===================================================================
``vt[k]``             W       terminal voltage, ``(V - 1 pu) / 0.1 pu``
``dw[k]``             W       rotor speed deviation, ``(omega - 1 pu) / 0.01 pu`` (0 for a fuel cell)
``p[k]``              W       real power out of the terminal, pu on the DG's own rating ``Sn``
``q[k]``              W       reactive power out of the terminal, pu on ``Sn``
``connected``         1       1 while the DG's breaker is closed, else 0
``setting[j]``        K or P  discrete mode: one-hot of the setting in force (K entries);
                              continuous mode: the controller parameters in force, scaled to
                              [-1, 1] within the bounds (P entries: 3 for a PSS, 4 for a SOFC)
``t_since``           1       time since the first disturbance began / horizon (0 before it)
``les[j]``            A - 1   opt-in (``emergency_obs=True``): the other agents' local emergency
                              signals, in agent order, 1 when sent
``ges``               1       opt-in: the global emergency signal (every agent has sent its LES)
====================  ======  ===================================================================

``k = 0 .. W-1`` runs from the oldest to the newest sample of the window; samples are
``obs_sample_period`` apart and the newest is taken at the end of the control interval. Before
the first interval every sample holds the initial operating point. While the DG is
disconnected the measurements are those on the machine side of its breaker (the machine's own
voltage, zero power). Every channel is clipped to ``[-OBS_CLIP, OBS_CLIP]``; a non-finite sample
(a simulation that diverged during the interval) is replaced by the last finite one.

The global state (``state()``, for centralised critics; also the observation of the
centralised Gymnasium environment) is every agent's local observation without the opt-in
channels, in agent order, followed by: the LES of every agent (A), the GES (1), each agent's
rotor (or inverter) angle relative to the reference, ``(delta - delta_ref) / pi`` (A; the
reference is the infinite bus where there is one, else the mean angle of the connected
synchronous machines), the largest angle separation between connected synchronous machines
of one island / 180 degrees (1), and the episode time / horizon (1).
"""

from __future__ import annotations

from .core_kernels import OBS_CLIP, V_SCALE, W_SCALE  # the compiled builders own the constants

__all__ = ["OBS_CLIP", "V_SCALE", "W_SCALE", "ObservationSpec"]


class ObservationSpec:
    """Channel layout of one environment (see the module docstring).

    Parameters
    ----------
    agents : list of str
        Agent ids, in order.
    setting_sizes : dict
        ``{agent: number of setting channels}`` (K in discrete mode, P in continuous mode).
    window : int
        Samples per measured quantity, ``W``.
    emergency : bool
        Whether the opt-in LES/GES channels are part of the local observation.
    """

    def __init__(self, agents, setting_sizes: dict, window: int, emergency: bool):
        self.agents = list(agents)
        self.window = int(window)
        self.emergency = bool(emergency)
        self.setting_sizes = dict(setting_sizes)
        n = len(self.agents)
        self.base_size = {a: 4 * self.window + 2 + self.setting_sizes[a] for a in self.agents}
        self.size = {a: self.base_size[a] + (n if self.emergency else 0) for a in self.agents}
        self.state_size = sum(self.base_size.values()) + 2 * n + 3

    def channel_names(self, agent) -> list:
        """Names of the local channels of ``agent``, in order."""
        w = self.window
        names = [f"{q}[{k}]" for q in ("vt", "dw", "p", "q") for k in range(w)]
        names += ["connected"] + [f"setting[{j}]" for j in range(self.setting_sizes[agent])] + ["t_since"]
        if self.emergency:
            names += [f"les[{o}]" for o in self.agents if o != agent] + ["ges"]
        return names

    def state_names(self) -> list:
        """Names of the global state channels, in order."""
        out = []
        for a in self.agents:
            out += [f"{a}.{c}" for c in self.channel_names(a)[:self.base_size[a]]]
        out += [f"les[{a}]" for a in self.agents] + ["ges"]
        out += [f"angle[{a}]" for a in self.agents] + ["max_separation", "t"]
        return out
