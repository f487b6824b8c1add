"""Local control agent (LCA) of one DG: dissertation section 3.5.2, Figs. 3.24-3.25, Appendix E.

The agent sees only its own DG (the environment's local observation, continuous action mode)
and acts every control interval:

1. **State assessment**: terminal voltage, speed and power against their set points; a
   violation is ``|V - 1| > v_dev`` or ``|omega - 1| > w_dev`` at any sample of the window.
2. **Recording**: from the first violating sample (taken as the disturbance onset ``t_on``), the
   terminal voltage is buffered until ``t_on + 49.4 ms`` ("less than 50 msec", section 3.5 D),
   then resampled to the classifier's 80-point window (0.625 ms apart) by the model's own
   window method, the one its training data used (``FaultClassifier.window``).
3. **Classification**: the DG's neural network names the faulted line and fault type, or none.
4. **Adaptation**: the setting stored for that (line, type) in the local database (Appendix E's
   fallback through the other fault types) is applied as the PSS's (Ks, gamma, sigma); with no
   stored setting the controller in force is kept and the agent reports the disturbance as
   unknown (the global agent learns it).
5. **Protection**: if the violation persists (``|omega - 1| > w_persist`` or ``V < v_persist``)
   for ``t_persist`` seconds after the adaptation, the DG is disconnected and the environment
   raises its local emergency signal (LES).
6. **Restoration**: once the global agent requests it (:meth:`LocalControlAgent.request_restore`,
   sent by :class:`~agents_reference.mas.MASPolicy`), a disconnected agent asks every interval
   to close its breaker; the environment closes it only when its synchro-check passes (built
   with ``allow_reconnect=True``), and the agent then starts watching again.

What the observation must carry (the MAS policy builds its environment so): continuous
actions, ``obs_sample_period`` equal to the simulator's step, ``obs_window`` = samples per
control interval, so that every sample of the terminal voltage reaches the agent once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dgenv.baselines.classifier_data import SAMPLE_S, WINDOW_SAMPLES
from dgenv.envs.observation import V_SCALE, W_SCALE

ONSET, NORMAL, RECORDING, ADAPTED, DISCONNECTED = "onset", "normal", "recording", "adapted", "disconnected"


@dataclass(frozen=True)
class LCAConfig:
    """Thresholds of the local agent (pu, s). Defaults: a 10 % voltage band (the ANSI C84.1
    range A limits), 0.5 % speed (0.3 Hz, IEEE 1547's synchro-check slip); persistence:
    2 % speed (1.2 Hz) or 0.8 pu held for 1 s."""

    v_dev: float = 0.1
    w_dev: float = 0.005
    w_persist: float = 0.02
    v_persist: float = 0.8
    t_persist: float = 1.0


def pss_to_3par(fields: dict) -> tuple:
    """``(Ks, gamma, sigma)`` of IEEEST fields in the three-parameter form (T1 = T3, T2 = T4)."""
    t1, t2 = float(fields["T1"]), float(fields["T2"])
    gamma = t1 / t2
    return float(fields["KS"]), gamma, 1.0 / (t2 * math.sqrt(gamma))


class LocalControlAgent:
    """The LCA of DG ``agent``.

    ``database``: a :class:`dgenv.baselines.controller_db.ControllerDB` (the local view: the
    entries this DG can read); ``classifier``: a
    :class:`dgenv.baselines.classifier.FaultClassifier` of this DG; ``bounds``: the
    environment's continuous bounds of the IEEEST channels ``((name, lo, hi), ...)``;
    ``window``, ``sample_period``: the observation's samples per interval and their spacing (s).
    """

    def __init__(self, agent: str, database, classifier, bounds, window: int, sample_period: float,
                 config: LCAConfig = LCAConfig()):
        self.agent, self.db, self.clf, self.cfg = agent, database, classifier, config
        self.lo = np.array([b[1] for b in bounds])
        self.hi = np.array([b[2] for b in bounds])
        self.window, self.period = int(window), float(sample_period)
        self.reset()

    def reset(self) -> None:
        self.state = NORMAL
        self.t_on = None
        self.trace_t, self.trace_v = [], []
        self.prediction = None
        self.found = None
        self.target = None
        self.t_adapted = None
        self.bad_since = None
        self.unknown = False
        self.restore_requested = False
        self.log = []

    def request_restore(self, t: float) -> None:
        """The global agent's restoration request: ask to close the breaker from now on."""
        if not self.restore_requested:
            self.restore_requested = True
            self.log.append((float(t), "restoration requested by the global agent"))

    # ---------------- observation parsing ----------------
    def _parse(self, obs, t_end):
        w = self.window
        v = 1.0 + V_SCALE * obs[:w]
        dw = W_SCALE * obs[w:2 * w]
        t = t_end - self.period * np.arange(w - 1, -1, -1)
        connected = obs[4 * w] > 0.5
        params = obs[4 * w + 1:4 * w + 1 + len(self.lo)]
        return t, v, dw, connected, params

    def _scaled(self, x) -> np.ndarray:
        return np.clip(2.0 * (np.asarray(x) - self.lo) / (self.hi - self.lo) - 1.0, -1.0, 1.0)

    # ---------------- the decision ----------------
    def act(self, obs, t_end: float) -> np.ndarray:
        """Action of this interval (continuous: scaled PSS parameters, then the breaker channel);
        ``t_end``: the time (s) of the newest sample, i.e. the end of the interval just simulated."""
        t, v, dw, connected, params = self._parse(np.asarray(obs, dtype=float), t_end)
        keep = np.append(params, 0.0).astype(np.float32)
        if not connected:
            self.state = DISCONNECTED
            if self.restore_requested:
                keep[-1] = -1.0          # close the breaker (the environment's synchro-check decides)
            return keep
        if self.state == DISCONNECTED:   # back on the grid: watch for the next disturbance
            self.log.append((float(t[-1]), "reconnected (restoration)"))
            self.restore_requested = False
            self.state, self.t_on, self.trace_t, self.trace_v, self.bad_since = NORMAL, None, [], [], None
        bad = (np.abs(v - 1.0) > self.cfg.v_dev) | (np.abs(dw) > self.cfg.w_dev)
        if self.state == NORMAL and bad.any():
            k = int(np.argmax(bad))
            self.t_on = float(t[k])
            self.state = RECORDING
            self.log.append((self.t_on, "violation: recording the terminal voltage"))
        if self.state == RECORDING:
            self.trace_t += list(t)
            self.trace_v += list(v)
            if t[-1] >= self.t_on + (WINDOW_SAMPLES - 1) * SAMPLE_S - 1e-9:
                self._classify_and_adapt(t[-1])
        if self.target is not None:
            keep = np.append(self._scaled(self.target), 0.0).astype(np.float32)
        if self.state == ADAPTED:
            persist = (np.abs(dw[-1]) > self.cfg.w_persist) or (v[-1] < self.cfg.v_persist)
            if persist:
                self.bad_since = self.bad_since if self.bad_since is not None else float(t[-1])
                if t[-1] - self.bad_since >= self.cfg.t_persist:
                    self.log.append((float(t[-1]), "violation persists: disconnect, LES"))
                    keep[-1] = 1.0
                    self.state = DISCONNECTED
            else:
                self.bad_since = None
        return keep

    def _classify_and_adapt(self, t_now: float) -> None:
        t_now = float(t_now)
        window = self.clf.window(np.array(self.trace_t), np.array(self.trace_v), self.t_on)
        pred = self.clf.predict_fault(window)
        self.prediction = pred
        self.state = ADAPTED
        self.t_adapted = t_now
        if pred.line is None:
            self.unknown = True
            self.log.append((t_now, f"unrecognised disturbance (confidence {pred.confidence:.2f}): controller kept"))
            return
        code = pred.code if pred.code is not None else 0
        hit = self.db.lookup(self.agent, pred.line, code)
        if hit is None:
            self.unknown = True
            self.log.append((t_now, f"classified {pred.line} code {code}: no stored controller, controller kept"))
            return
        fields, used = hit
        self.found = (pred.line, used)
        self.target = np.clip(pss_to_3par(fields), self.lo, self.hi)
        self.log.append((t_now, f"classified {pred.line} code {code}: stored setting (page {used}) applied"))

    def report(self) -> dict:
        """What the agent tells the global agent at the end of an episode."""
        p = self.prediction
        return {"agent": self.agent, "t_on": self.t_on, "state": self.state, "unknown": self.unknown,
                "line": None if p is None or p.line is None else list(p.line),
                "code": None if p is None else p.code, "confidence": None if p is None else p.confidence,
                "found": self.found, "log": list(self.log)}
