"""Batched Gymnasium vector environment: ``num_envs`` centralised episodes in one Simulator call.

:class:`DGVectorEnv` runs ``num_envs`` episodes of the centralised view
(:class:`~dgenv.envs.centralised.CentralisedEnv`: same spaces, rewards, episode ends and info
keys, as arrays over the environments) on one :class:`~dgenv.envs.core.EpisodeCore`: every
control interval is one batched ``Simulator.advance`` for every slot, whatever operating points
their scenarios run at (each point is registered in the one Simulator), followed by compiled
bookkeeping over the batch.

Autoreset: ``AutoresetMode.NEXT_STEP`` (Gymnasium's default): the step after an environment's
episode ended resets it (its action is ignored) and returns the first observation of the new
episode with reward 0 and ``terminated = truncated = False``.

Seeds (``reset(seed=...)``): an int seeds one ``numpy`` Generator for the whole vector, which
draws one uniform number per episode start, the ``num_envs`` first episodes in slot order, then
each autoreset wave in slot order (so the same int replays the same scenario sequence). A list
of ``num_envs`` seeds (Gymnasium's per-sub-environment form) gives every slot a Generator of
its own, ``default_rng(seed[i])``, from which slot ``i`` draws its own episodes: its scenario
sequence is then that of ``CentralisedEnv.reset(seed=seed[i])`` followed by ``reset()``s,
whatever the other slots do. A ``None`` entry keeps slot ``i``'s own Generator (fresh entropy
if it has none). ``reset()`` continues the Generator(s) in force.

Threads: the scenarios of a step run on numba's thread pool, by default with every thread it has
(``num_threads=NUMBA_NUM_THREADS``; ``num_threads=1`` runs them in the calling thread), with the
same results either way. The single environments default to one thread (a trainer beside them
needs the other core). The pool's waiting threads should sleep rather than spin
(``OMP_WAIT_POLICY=PASSIVE``, which importing dgenv sets unless given): a script that imports
torch before dgenv starts OpenMP with spinning threads, which on a machine whose other cores are
busy makes two threads slower than one; set the variable before importing torch, or pass
``num_threads=1``.

``max_episode_steps`` (as ``gym.make_vec(..., max_episode_steps=N)`` passes it): an episode is
truncated after that many steps, as Gymnasium's ``TimeLimit`` would (``truncated`` True at the
``N``-th step even when ``terminated`` is too; the horizon, observations and rewards are
unchanged).

``call`` / ``get_attr`` / ``set_attr``: Gymnasium's semantics (a tuple of one value per
sub-environment; callables are called), over the attributes listed in :meth:`DGVectorEnv.call`.

``info`` holds, per key, an array over the environments (and ``"_key"`` all True, Gymnasium's
convention): ``j_lca``, ``les``, ``connected``, ``setting``, ``outside_envelope_s``,
``invalid_action`` ``(num_envs, A)``; ``ges``, ``verdict``, ``max_sep_deg``, ``t``,
``scenario`` ``(num_envs,)``; in discrete mode ``action_mask`` ``(num_envs, A * n_actions)``.

Per-agent views for multi-agent learners on the arrays: the observation is already the batch of
global states (``DGParallelEnv.state()`` of every slot); :meth:`DGVectorEnv.agent_observations`
gives every agent's own observation in every slot, as the parallel environment would give it,
at the same instant as the last ``reset``/``step``'s observation (after an episode's last step:
its final observations; after an autoreset: the new episode's first).
"""

from __future__ import annotations

import numba
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .centralised import joint_spaces
from .core import VERDICT_STABLE, EpisodeCore
from .dg_parallel import make_config
from .options import DEFAULTS


class DGVectorEnv(VectorEnv):
    """``num_envs`` centralised episodes of ``case`` advanced together (module docstring).

    Parameters: ``case``, ``num_envs`` (episodes), ``max_episode_steps`` (None, or the steps,
    i.e. control intervals, after which an episode is truncated) and the keyword options of
    :class:`~dgenv.envs.dg_parallel.DGParallelEnv` (no rendering); types, defaults and meaning:
    :data:`dgenv.envs.options.OPTIONS`.
    """

    SHARED_ATTRS = ("observation_space", "action_space", "render_mode", "scenarios", "agents", "cfg")
    SLOT_ATTRS = ("scenario", "np_random", "action_masks")

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, case: str, num_envs: int = DEFAULTS["num_envs"], render_mode=DEFAULTS["render_mode"],
                 max_episode_steps=DEFAULTS["max_episode_steps"], **options):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: must be a positive integer, got {num_envs!r}")
        if max_episode_steps is not None and (isinstance(max_episode_steps, (bool, np.bool_))
                                              or not isinstance(max_episode_steps, (int, np.integer))
                                              or max_episode_steps < 1):
            raise ValueError("max_episode_steps: must be None or a positive integer (steps), "
                             f"got {max_episode_steps!r}")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        if render_mode is not None:
            raise ValueError("render_mode: the vector environment does not render; render a CentralisedEnv")
        self.num_envs = int(num_envs)
        options.setdefault("num_threads", numba.config.NUMBA_NUM_THREADS)   # every core (same results)
        self.cfg, self.core = self._make_core(case, options)
        self.render_mode = None
        self.single_observation_space, self.single_action_space = self._joint_spaces()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.agents = list(self.core.agents)
        self._rng = None
        self._rngs = None               # per-slot Generators after reset(seed=[...]), else None
        self._slot_attrs = {}           # set_attr's other names: {name: tuple over the slots}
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

    def _draw(self, slots) -> list:
        """One scenario per slot of ``slots``: one uniform number each, from the vector's
        Generator (in slot order) or from each slot's own (module docstring)."""
        scn = self.cfg.scenarios
        u = self._rng.random(len(slots)) if self._rngs is None else [self._rngs[b].random() for b in slots]
        return [scn[min(len(scn) - 1, int(np.floor(x * len(scn))))] for x in u]

    def _seed(self, seed) -> None:
        """Seed the scenario draws from ``reset(seed=...)`` (module docstring)."""
        N = self.num_envs
        if isinstance(seed, (list, tuple, np.ndarray)):
            seeds = list(seed)
            if len(seeds) != N:
                raise ValueError(f"seed: a list of {len(seeds)} seeds for num_envs={N}; give one per "
                                 f"sub-environment (or None) or a single int")
            for i, s in enumerate(seeds):
                if s is not None and (isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer))
                                      or s < 0):
                    raise ValueError(f"seed[{i}]: must be None or a non-negative integer, got {s!r}")
            old = self._rngs or [None] * N
            self._rngs = [np.random.default_rng(s) if s is not None
                          else old[i] if old[i] is not None else np.random.default_rng() for i, s in enumerate(seeds)]
            self._rng = None
        elif seed is not None:
            self._rng = np.random.default_rng(seed)
            self._rngs = None
        elif self._rng is None and self._rngs is None:
            self._rng = np.random.default_rng()

    def reset(self, *, seed=None, options=None):
        self._seed(seed)
        if options and "scenario" in options:
            from .dg_parallel import find

            scns = [find(self.cfg.scenarios, options["scenario"])] * self.num_envs
        else:
            scns = self._draw(range(self.num_envs))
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
            c.reset_slots(redo, self._draw(redo))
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
        if self.max_episode_steps is not None:      # TimeLimit (just reset slots have 0 steps)
            truncated |= c.steps >= self.max_episode_steps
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

    def agent_observations(self) -> np.ndarray:
        """Every agent's own observation in every slot, ``(num_envs, A, S_max)`` float32 (a new
        array): agent ``a``'s vector (``DGParallelEnv``'s ``obs[agent]``, channels in
        :mod:`dgenv.envs.observation`) is ``[:, a, :S_a]``, zero-padded to the largest agent's
        size ``S_max``; agents in the order of :attr:`agents`."""
        if not self._started:
            raise RuntimeError("agent_observations: call reset() first")
        return self.core.local_obs()

    # ---------------- Gymnasium's sub-environment access ----------------
    def _slot_mask(self, b: int) -> np.ndarray:
        """Slot ``b``'s legal actions (``CentralisedEnv.action_masks``: bool ``A * n_actions``)."""
        if not self.core.discrete:
            raise ValueError("action_masks: only the discrete action mode has masks")
        return self.core.flat_masks()[b].reshape(-1).astype(bool)

    def _values(self, name: str) -> tuple:
        """The ``num_envs`` values of ``name`` (see :meth:`call`)."""
        N = self.num_envs
        if name in self.SHARED_ATTRS:
            shared = {"observation_space": self.single_observation_space, "action_space": self.single_action_space,
                      "render_mode": self.render_mode, "scenarios": self.cfg.scenarios, "agents": self.agents,
                      "cfg": self.cfg}
            return (shared[name],) * N
        if name == "scenario":
            return tuple(self.core.scenario[:N])
        if name == "np_random":
            if self._rngs is None and self._rng is None:
                self._rng = np.random.default_rng()
            return tuple(self._rngs) if self._rngs is not None else (self._rng,) * N
        if name == "action_masks":
            return tuple((lambda b=b: self._slot_mask(b)) for b in range(N))
        if name in self._slot_attrs:
            return self._slot_attrs[name]
        raise AttributeError(f"{name!r}: not an attribute of the sub-environments (per slot: "
                             f"{', '.join(self.SLOT_ATTRS)}; shared: {', '.join(self.SHARED_ATTRS)}; "
                             f"or a name given to set_attr)")

    def call(self, name: str, *args, **kwargs) -> tuple:
        """Gymnasium's ``VectorEnv.call``: a tuple of one value per sub-environment (slot), the
        attribute ``name`` of each, called with ``args``/``kwargs`` where callable.

        Per slot: ``scenario`` (the episode's Scenario; None before the first reset),
        ``np_random`` (the Generator the slot's scenarios are drawn from: the vector's one for
        every slot after ``reset(seed=int)``, the slot's own after ``reset(seed=[...])``),
        ``action_masks`` (a method: the slot's mask as ``CentralisedEnv.action_masks()``,
        discrete mode); shared (the same value in every slot): ``observation_space``,
        ``action_space`` (the single spaces), ``render_mode``, ``scenarios``, ``agents``, ``cfg``;
        and any name given to :meth:`set_attr`. Others raise ``AttributeError`` naming them.
        """
        return tuple(v(*args, **kwargs) if callable(v) else v for v in self._values(name))

    def get_attr(self, name: str) -> tuple:
        """Gymnasium's ``VectorEnv.get_attr``: :meth:`call` of ``name`` without arguments."""
        return self.call(name)

    def set_attr(self, name: str, values) -> None:
        """Gymnasium's ``VectorEnv.set_attr``: ``values`` a list or tuple of ``num_envs`` values
        (one per slot), or one value for every slot.

        ``np_random``: ``numpy.random.Generator`` s, one per slot (the same object for every
        slot shares one), from which each slot then draws its scenarios (at autoreset and at
        ``reset()`` without a seed). Other names not read-only (:meth:`call`'s list) and not
        environment options are stored per slot and read back by :meth:`get_attr`; they
        change nothing in the simulation. Read-only names and options raise ``AttributeError``.
        """
        from .dg_parallel import _OPTIONS

        N = self.num_envs
        vals = list(values) if isinstance(values, (list, tuple)) else [values] * N
        if len(vals) != N:
            raise ValueError(f"set_attr({name!r}): {len(vals)} values for num_envs={N}; give one per "
                             f"sub-environment or a single value")
        if name == "np_random":
            bad = [i for i, g in enumerate(vals) if not isinstance(g, np.random.Generator)]
            if bad:
                raise ValueError(f"set_attr('np_random'): value {bad[0]} is a {type(vals[bad[0]]).__name__}, "
                                 f"not a numpy.random.Generator")
            self._rngs, self._rng = vals, None
            return
        if name in self.SHARED_ATTRS or name in self.SLOT_ATTRS:
            raise AttributeError(f"set_attr: {name!r} is read-only")
        if name in _OPTIONS or name in ("max_episode_steps", "num_envs"):
            raise AttributeError(f"set_attr: {name!r} is an environment option, fixed at construction")
        self._slot_attrs[name] = tuple(vals)

    def close_extras(self, **kwargs):
        self.core.release()
