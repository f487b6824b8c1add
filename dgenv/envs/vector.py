"""Batched Gymnasium vector environment: ``num_envs`` centralised episodes in one Simulator call.

:class:`DGVectorEnv` runs ``num_envs`` episodes of the centralised view
(:class:`~dgenv.envs.centralised.CentralisedEnv`: same spaces, rewards, episode ends and info
keys, as arrays over the environments) on one :class:`~dgenv.envs.core.EpisodeCore`: every
control interval is one batched ``Simulator.advance`` per operating point in use (environments
whose scenarios share an operating point share a Simulator; the others' slots are parked
there), followed by compiled bookkeeping over the batch.

Autoreset: ``AutoresetMode.NEXT_STEP`` (Gymnasium's default): the step after an environment's
episode ended resets it (its action is ignored) and returns the first observation of the new
episode with reward 0 and ``terminated = truncated = False``. Scenarios are drawn from one
``numpy`` Generator seeded by ``reset(seed=...)`` (an int seeds the whole vector; a list of
ints is accepted and only its first entry is used), so the same seed replays the same
scenario sequence.

``info`` holds, per key, an array over the environments (and ``"_key"`` all True, Gymnasium's
convention): ``j_lca``, ``les``, ``connected``, ``setting``, ``outside_envelope_s``,
``invalid_action`` ``(num_envs, A)``; ``ges``, ``verdict``, ``max_sep_deg``, ``t``,
``scenario`` ``(num_envs,)``; in discrete mode ``action_mask`` ``(num_envs, A * n_actions)``.
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .centralised import joint_spaces
from .core import VERDICT_STABLE, EpisodeCore
from .dg_parallel import make_config


class DGVectorEnv(VectorEnv):
    """``num_envs`` centralised episodes of ``case`` advanced together (module docstring).

    Parameters: ``case``, ``num_envs`` (default 64) and the keyword options of
    :class:`~dgenv.envs.dg_parallel.DGParallelEnv` (no rendering).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, case: str, num_envs: int = 64, render_mode=None, **options):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: must be a positive integer, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("render_mode: the vector environment does not render; render a CentralisedEnv")
        self.num_envs = int(num_envs)
        self.cfg, self.core = self._make_core(case, options)
        self.render_mode = None
        self.single_observation_space, self.single_action_space = self._joint_spaces()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.agents = list(self.core.agents)
        self._rng = None
        self._prev_done = np.zeros(self.num_envs, dtype=bool)
        self._started = False
        c = self.core
        self._act = np.zeros((self.num_envs, c.A), dtype=np.int64) if c.discrete \
            else np.zeros((self.num_envs, c.A, c.Pmax + 1))
        self._cols = []
        k = 0
        for a in range(c.A):
            p = int(c.P[a])
            self._cols.append((k, p))
            k += p + 1

    def _make_core(self, case, options):
        """``(config, core)`` of ``num_envs`` slots from the keyword options."""
        cfg = make_config(case, None, **options)
        return cfg, EpisodeCore(cfg, self.num_envs)

    def _joint_spaces(self):
        return joint_spaces(self.core)

    def _draw(self, k: int) -> list:
        scn = self.cfg.scenarios
        u = self._rng.random(k)
        return [scn[min(len(scn) - 1, int(np.floor(x * len(scn))))] for x in u]

    def reset(self, *, seed=None, options=None):
        if isinstance(seed, (list, tuple)):
            seed = seed[0] if seed else None
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        elif self._rng is None:
            self._rng = np.random.default_rng()
        if options and "scenario" in options:
            from .dg_parallel import find

            scns = [find(self.cfg.scenarios, options["scenario"])] * self.num_envs
        else:
            scns = self._draw(self.num_envs)
        self.core.reset_slots(range(self.num_envs), scns)
        self._prev_done[:] = False
        self._started = True
        z = np.zeros(self.num_envs)
        return self.core.state_obs(), self._info(np.zeros((self.num_envs, self.core.A), dtype=bool),
                                                 np.zeros((self.num_envs, self.core.A)), z)

    def _actions(self, actions) -> np.ndarray:
        c, N = self.core, self.num_envs
        if c.discrete:
            a = np.asarray(actions)
            if a.shape != (N, c.A) or not np.issubdtype(a.dtype, np.integer):
                raise ValueError(f"actions: expected integers of shape ({N}, {c.A}), got "
                                 f"{a.dtype} array of shape {a.shape}")
            if a.min() < 0 or a.max() >= c.n_actions:
                bad = np.argwhere((a < 0) | (a >= c.n_actions))[0]
                raise ValueError(f"actions[{bad[0]}, {bad[1]}] = {a[tuple(bad)]}: must be in 0..{c.n_actions - 1}")
            self._act[:] = a
            return self._act
        x = np.asarray(actions, dtype=float)
        size = int((c.P + 1).sum())
        if x.shape != (N, size):
            raise ValueError(f"actions: expected shape ({N}, {size}), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"actions: non-finite value(s) in rows {np.flatnonzero(~np.isfinite(x).all(1)).tolist()}")
        if np.any(np.abs(x) > 1.0 + 1e-6):
            raise ValueError(f"actions: values must lie in [-1, 1] (rows "
                             f"{np.flatnonzero((np.abs(x) > 1.0 + 1e-6).any(1)).tolist()})")
        x = np.clip(x, -1.0, 1.0)
        for a, (k, p) in enumerate(self._cols):
            self._act[:, a, :p] = x[:, k:k + p]
            self._act[:, a, c.Pmax] = x[:, k + p]
        return self._act

    def step(self, actions):
        if not self._started:
            raise RuntimeError("step: call reset() first")
        act = self._actions(actions)
        c = self.core
        redo = np.flatnonzero(self._prev_done)
        run = np.flatnonzero(~self._prev_done)
        res = c.step(run, act) if run.size else None
        if redo.size:                   # reset after the others advanced: a new episode starts now
            c.reset_slots(redo, self._draw(redo.size))
        N = self.num_envs
        reward = np.zeros(N, dtype=np.float64)
        terminated = np.zeros(N, dtype=bool)
        truncated = np.zeros(N, dtype=bool)
        if res is not None:
            reward[run] = res.rewards[run].sum(axis=1) if res.joint is None else res.joint[run]
            ended = c.done[run]
            trunc = ended & (c.verdict[run] == VERDICT_STABLE)
            truncated[run] = trunc
            terminated[run] = ended & ~trunc
            invalid, outside = res.invalid, res.outside
        else:
            invalid, outside = np.zeros((N, c.A), dtype=bool), np.zeros((N, c.A))
        self._prev_done = terminated | truncated
        return c.state_obs(), reward, terminated, truncated, self._info(invalid, outside, reward)

    def _info(self, invalid, outside, reward) -> dict:
        c, N = self.core, self.num_envs
        t = c.steps * c.cfg.control_interval
        info = {"j_lca": c.j_lca.copy(), "les": c.les.copy(), "connected": c.connected.copy(),
                "setting": c.setting.copy(), "outside_envelope_s": outside, "invalid_action": invalid,
                "ges": c.les.all(axis=1), "verdict": c.verdict.copy(), "max_sep_deg": c.sep_deg.copy(), "t": t,
                "scenario": c.scenario.copy()}
        if c.discrete:
            info["action_mask"] = c.flat_masks().reshape(N, -1).copy()
        ones = np.ones(N, dtype=bool)
        info.update({f"_{k}": ones for k in list(info)})
        return info

    def close_extras(self, **kwargs):
        self.core.sims.clear()
