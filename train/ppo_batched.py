"""PPO on the batched vector environment, in plain torch (one file, CleanRL's layout).

Run from the repository root::

    python -m train.ppo_batched --env ieee37_3mt_v1 --algo mappo --steps 1000000 --seed 0 --out runs/mappo37

The task's vector environment (``gym.make_vec(<id>, num_envs=N,
vectorization_mode="vector_entry_point")``: :class:`dgenv.envs.vector.DGVectorEnv` or
:class:`dgenv.envs.v1.DGVectorEnvV1`) with the fixed options :data:`FIXED_ENV_OPTIONS` (the
``train`` scenarios, every agent kept to the horizon, discrete actions) is stepped directly on its
arrays: every agent's own observation (``agent_observations()``, ``(N, A, S)``), the global
state (the vector env's observation, ``(N, state_size)``), the masks (``info["action_mask"]``,
``(N, A * sum(nvec))``) and the team reward (``(N,)``: the agents' rewards summed on v0, minus the
episode-cost increment on v1). One rollout is ``--num-steps`` steps of the ``N`` copies, i.e.
``num_steps * N * A`` agent-steps; ``--steps`` counts agent-steps (as ``train.ppo_shared``'s
SB3 ``num_timesteps`` does) and is rounded up to whole rollouts (a budget below one rollout
shortens ``num_steps`` to the fewest steps that cover it; ``policy.json`` records the value used).

Learner (:mod:`dgenv.policies.learned.native` holds the networks and the checkpoint format): one actor
shared by every agent (parameter sharing) on the agent's normalised observation with its one-hot
id appended; one categorical head per action component with the masked choices' logits set to
``-1e8`` (never sampled); the critic sees the agent's observation and id (``--algo ippo``) or the
normalised global state (``--algo mappo``, a centralised critic of the team's return). Every
agent is trained on the team reward. GAE(gamma, lambda) advantages, normalised per minibatch;
clipped surrogate, squared-error value loss, entropy bonus, ``--epochs`` passes over
``--minibatches`` minibatches, gradient-norm clip, Adam (eps 1e-5), learning rate annealed
linearly to 0 (``--no-anneal-lr`` keeps it).

Episode ends (Gymnasium NEXT_STEP autoreset): the step after a copy's episode ended resets it (its
action is ignored, its reward is 0); that step is not a transition and is left out of the loss,
and GAE does not carry over it. ``terminated`` (a failure) bootstraps with 0; ``truncated`` (the
horizon reached, stable) bootstraps with the critic's value of the final observation, which is the
observation the ending step returned (``--truncation terminal`` uses 0 there too: the horizon is
fixed and the observations carry the time).

Seeds: ``torch.manual_seed``, ``numpy.random.seed``, a ``torch.Generator`` for the action samples
and minibatch orders, and the vector env's ``reset(seed=seed)``: the same seed (and options) gives
the same ``progress.csv`` rows, wall-clock columns excepted.

Outputs in ``--out`` (written atomically): ``progress.csv`` (:data:`PROGRESS_FIELDS`, one row per
rollout and update), ``eval.csv`` (:data:`dgenv.policies.learned.evaluation.EVAL_FIELDS`: the
deterministic policy on the first ``--eval-n`` ``val`` scenarios through
:func:`dgenv.policies.learned.evaluation.evaluate_policy`, every ``--eval-every`` agent-steps and at the
end), ``model.pt`` (final), ``best_model.pt`` (the evaluation with the lowest ``cost_mean``, ties
broken by the higher ``secure_share``) and ``policy.json`` (the command, every option, the task,
environment options, hyperparameters, versions, the final and best evaluations, speed).
``dgenv benchmark ENV --policies native:DIR/model.pt`` runs a checkpoint.

``--config FILE.json``: an object whose keys are the options' names with underscores
(``num_envs``, ``lr``, ...) and ``env_options`` (environment options, ``docs/environments.md``);
command-line values win over the file's.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import platform
import shlex
import sys
import time
from pathlib import Path

from train.common import SHARED_ENV_OPTIONS, shared_env_options

FIXED_ENV_OPTIONS = SHARED_ENV_OPTIONS
DEFAULTS = {"env": "ieee37_3mt_v0", "algo": "ippo", "steps": 1_000_000, "seed": 0, "num_envs": 64, "num_steps": 128,
            "eval_every": 200_000, "eval_n": 20, "lr": 2.5e-4, "hidden": 64, "epochs": 4, "minibatches": 4,
            "gamma": 0.99, "gae_lambda": 0.95, "clip": 0.2, "ent_coef": 0.01, "vf_coef": 0.5, "max_grad_norm": 0.5,
            "anneal_lr": True, "truncation": "bootstrap", "torch_threads": 1}
"""Defaults: CleanRL's ``ppo.py`` (Huang et al. 2022, "The 37 implementation details of PPO")
except the rollout (64 copies x 128 steps) and ``eval_*``."""
PROGRESS_FIELDS = ("iteration", "agent_steps", "env_steps", "wall_s", "train_s", "agent_steps_per_s", "episodes",
                   "return_mean", "lr", "policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac",
                   "explained_variance")
CLOCK_FIELDS = ("wall_s", "train_s", "agent_steps_per_s")
"""The :data:`PROGRESS_FIELDS` that depend on the machine's speed (the others are reproducible)."""
SCHEMA = 1


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (``prog: error: ...``, exit status 2)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m train.ppo_batched", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", help=f"task: case, module or Gymnasium id (default {DEFAULTS['env']})")
    p.add_argument("--algo", choices=("ippo", "mappo"), help="critic on the agent's observation + id (ippo, "
                   "default) or on the global state (mappo)")
    p.add_argument("--steps", type=int, help="agent-steps to train (rounded up to whole rollouts)")
    p.add_argument("--seed", type=int, help="seed (default 0)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--num-envs", dest="num_envs", type=int, help="vector env copies (default 64)")
    p.add_argument("--num-steps", dest="num_steps", type=int, help="steps per copy per rollout (default 128)")
    p.add_argument("--eval-every", dest="eval_every", type=int, help="agent-steps between val evaluations")
    p.add_argument("--eval-n", dest="eval_n", type=int, help="evaluate on the first N val scenarios (default 20)")
    p.add_argument("--lr", type=float, help="Adam learning rate (default 2.5e-4)")
    p.add_argument("--hidden", type=int, help="units in each of the two hidden layers (default 64)")
    p.add_argument("--epochs", type=int, help="passes over each rollout (default 4)")
    p.add_argument("--minibatches", type=int, help="minibatches per pass (default 4)")
    p.add_argument("--gamma", type=float, help="discount per control interval (default 0.99)")
    p.add_argument("--gae-lambda", dest="gae_lambda", type=float, help="GAE lambda (default 0.95)")
    p.add_argument("--clip", type=float, help="surrogate clip range (default 0.2)")
    p.add_argument("--ent-coef", dest="ent_coef", type=float, help="entropy coefficient (default 0.01)")
    p.add_argument("--vf-coef", dest="vf_coef", type=float, help="value-loss coefficient (default 0.5)")
    p.add_argument("--max-grad-norm", dest="max_grad_norm", type=float, help="gradient-norm clip (default 0.5)")
    p.add_argument("--no-anneal-lr", dest="anneal_lr", action="store_const", const=False,
                   help="keep the learning rate constant (default: annealed linearly to 0)")
    p.add_argument("--truncation", choices=("bootstrap", "terminal"),
                   help="value after a truncated (horizon) end: the critic's of the final observation (default) or 0")
    p.add_argument("--torch-threads", dest="torch_threads", type=int, help="torch intra-op threads (default 1)")
    p.add_argument("--no-disconnect", dest="no_disconnect", action="store_true",
                   help="environment option allow_disconnect=False (the disconnect/breaker-open choices masked)")
    p.add_argument("--config", help="JSON file of options (module docstring)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def resolve(args) -> tuple:
    """``(options, env_options)`` from the arguments, the ``--config`` file and :data:`DEFAULTS`;
    ``ValueError`` names a bad option or value."""
    cfg = {}
    if args.config is not None:
        try:
            with open(args.config, encoding="utf-8") as fh:
                cfg = json.load(fh)
        except OSError as exc:
            raise ValueError(f"--config: cannot read {args.config} ({exc.strerror})") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"--config: {args.config} is not valid JSON ({exc})") from None
        if not isinstance(cfg, dict):
            raise ValueError(f"--config: {args.config} must hold a JSON object")
        unknown = sorted(set(cfg) - set(DEFAULTS) - {"env_options"})
        if unknown:
            raise ValueError(f"--config: unknown key(s) {unknown}; keys: {sorted(DEFAULTS) + ['env_options']}")
    opts = {}
    for k, v in DEFAULTS.items():
        cli = getattr(args, k, None)
        opts[k] = cli if cli is not None else cfg.get(k, v)
    for k in ("steps", "num_envs", "num_steps", "eval_every", "eval_n", "hidden", "epochs", "minibatches",
              "torch_threads"):
        v = opts[k]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"--{k.replace('_', '-')}: must be a positive integer, got {v!r}")
    if isinstance(opts["seed"], bool) or not isinstance(opts["seed"], int) or opts["seed"] < 0:
        raise ValueError(f"--seed: must be a non-negative integer, got {opts['seed']!r}")
    for k, lo, hi, lo_open in (("lr", 0.0, math.inf, True), ("gamma", 0.0, 1.0, True), ("gae_lambda", 0.0, 1.0, False),
                               ("clip", 0.0, math.inf, True), ("ent_coef", 0.0, math.inf, False),
                               ("vf_coef", 0.0, math.inf, False), ("max_grad_norm", 0.0, math.inf, True)):
        v = opts[k]
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v <= hi \
            and (v > lo if lo_open else v >= lo)
        if not ok:
            raise ValueError(f"--{k.replace('_', '-')}: must be a finite number in {'(' if lo_open else '['}{lo:g}, "
                             f"{hi:g}], got {v!r}")
    if opts["algo"] not in ("ippo", "mappo"):
        raise ValueError(f"algo: must be 'ippo' or 'mappo', got {opts['algo']!r}")
    if opts["truncation"] not in ("bootstrap", "terminal"):
        raise ValueError(f"truncation: must be 'bootstrap' or 'terminal', got {opts['truncation']!r}")
    if not isinstance(opts["anneal_lr"], bool):
        raise ValueError(f"anneal_lr: must be true or false, got {opts['anneal_lr']!r}")
    # one simulator thread unless the config says otherwise: beside torch in this process the
    # thread pool gained nothing and cost about 15 % (73,728 agent-steps on ieee37_3mt_v0,
    # 2026-12-21: 25,400 and 30,100 agent-steps/s with one thread, 21,600 and 25,600 with two)
    env_options = {"num_threads": 1, **shared_env_options(cfg.get("env_options", {}))}
    if args.no_disconnect:
        env_options["allow_disconnect"] = False
    return opts, env_options


def make_vec(gym_id: str, num_envs: int, env_options: dict):
    """The task's vector environment (``gym.make_vec(..., vectorization_mode="vector_entry_point")``)."""
    import warnings

    import gymnasium as gym

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*out of date.*")
        try:
            return gym.make_vec(gym_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **env_options)
        except TypeError as exc:
            raise ValueError(f"env_options: {exc}") from None


def versions() -> dict:
    import gymnasium
    import numpy
    import torch

    from dgenv import __version__ as dgenv_version

    return {"python": platform.python_version(), "dgenv": dgenv_version, "torch": torch.__version__,
            "numpy": numpy.__version__, "gymnasium": gymnasium.__version__}


def _csv_text(fields, rows) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


class Trainer:
    """One training run (module docstring): ``Trainer(env_name, opts, env_options).run(out)``."""

    def __init__(self, env_name: str, opts: dict, env_options: dict):
        import numpy as np
        import torch

        from dgenv.envs import info_for
        from dgenv.policies.learned.native import Agent, RunningNorm, agent_ids

        self.np, self.torch = np, torch
        self.info = info_for(env_name)
        self.opts, self.env_options = dict(opts), dict(env_options)
        torch.set_num_threads(opts["torch_threads"])
        torch.manual_seed(opts["seed"])
        np.random.seed(opts["seed"])
        self.gen = torch.Generator().manual_seed(opts["seed"])
        self.vec = make_vec(self.info.gym_id, opts["num_envs"], self.env_options)
        core = self.vec.core
        self.N, self.A = opts["num_envs"], core.A
        self.v1 = getattr(core, "version", 0) == 1
        self.nvec = [int(n) for n in core.nvec] if self.v1 else [int(core.n_actions)]
        self.C = len(self.nvec)
        self.obs_dim = int(max(core.spec.size.values()))
        self.state_dim = int(self.vec.single_observation_space.shape[0])
        self.mappo = opts["algo"] == "mappo"
        critic_dim = self.state_dim if self.mappo else self.obs_dim + self.A
        self.agent = Agent(self.obs_dim, self.A, self.nvec, critic_dim, opts["hidden"])
        self.optim = torch.optim.Adam(self.agent.parameters(), lr=opts["lr"], eps=1e-5)
        self.obs_norm = RunningNorm(self.obs_dim)
        self.state_norm = RunningNorm(self.state_dim) if self.mappo else None
        self.ids = agent_ids(self.N * self.A, self.A)
        if opts["steps"] < opts["num_steps"] * self.N * self.A:      # a budget below one rollout: a shorter one
            self.opts["num_steps"] = -(-opts["steps"] // (self.N * self.A))
        self.batch = self.opts["num_steps"] * self.N * self.A
        self.iterations = -(-opts["steps"] // self.batch)

    # ---------------- rollout ----------------
    def _observe(self, state, info):
        """``(actor input (N*A, S+A), mask (N*A, M) bool, critic input)`` of the current step,
        the normalisers updated with it."""
        torch = self.torch
        x = torch.from_numpy(self.vec.agent_observations()[:, :, :self.obs_dim]).reshape(self.N * self.A,
                                                                                          self.obs_dim)
        self.obs_norm.update(x)
        xa = torch.cat([self.obs_norm(x), self.ids], 1)
        mask = torch.from_numpy(info["action_mask"].reshape(self.N * self.A, -1) != 0)
        if self.mappo:
            s = torch.from_numpy(state)
            self.state_norm.update(s)
            crit = self.state_norm(s)
        else:
            crit = xa
        return xa, mask, crit

    def _values(self, crit):
        v = self.agent.value(crit)
        return v.repeat_interleave(self.A) if self.mappo else v

    def meta(self) -> dict:
        """The checkpoint's metadata (:mod:`dgenv.policies.learned.native`)."""
        return {"env": self.info.name, "case": self.info.case, "version": self.info.version,
                "algo": self.opts["algo"], "obs_dim": self.obs_dim, "n_agents": self.A, "agents": list(self.vec.agents),
                "nvec": self.nvec, "critic_dim": self.agent.critic_dim, "state_dim": self.state_dim,
                "hidden": self.opts["hidden"], "env_options": self.env_options}

    def run(self, out: Path, quiet: bool = False) -> dict:
        np, torch = self.np, self.torch
        from tqdm import tqdm

        from dgenv.atomic import write_text_atomic
        from dgenv.policies.learned.evaluation import EVAL_FIELDS, evaluate_policy
        from dgenv.policies.learned.native import NativePolicy, checkpoint, save

        o = self.opts
        N, A, T, C = self.N, self.A, o["num_steps"], self.C
        R = N * A
        M = sum(self.nvec)
        crit_dim = self.agent.critic_dim
        buf_x = torch.zeros(T, R, self.obs_dim + A)
        buf_mask = torch.zeros(T, R, M, dtype=torch.bool)
        buf_act = torch.zeros(T, R, C, dtype=torch.int64)
        buf_logp = torch.zeros(T, R)
        buf_val = torch.zeros(T, R)
        buf_crit = torch.zeros(T, N if self.mappo else R, crit_dim)
        buf_rew = torch.zeros(T, N)
        buf_term = torch.zeros(T, N)
        buf_done = torch.zeros(T, N)
        buf_valid = torch.zeros(T, N, dtype=torch.bool)

        state, info = self.vec.reset(seed=o["seed"])
        cur = self._observe(state, info)
        prev_done = np.zeros(N, dtype=bool)
        ep_ret = np.zeros(N)
        progress, evals = [], []
        best, best_key = None, None
        t_start = time.perf_counter()
        eval_s = 0.0
        next_eval = o["eval_every"]
        agent_steps = 0
        bar = tqdm(total=self.iterations * self.batch, disable=quiet, unit="agent-step", unit_scale=True,
                   file=sys.stderr, dynamic_ncols=True)

        def evaluate():
            nonlocal best, best_key, eval_s
            t0 = time.perf_counter()
            self.agent.eval()
            pol = NativePolicy(self.agent, self.obs_norm, self.meta(), "native")
            row = evaluate_policy(pol, self.info.name, "val", n=o["eval_n"], seed=o["seed"])
            self.agent.train()
            rec = {"agent_steps": agent_steps, "wall_s": round(time.perf_counter() - t_start, 3),
                   **{k: row[k] for k in EVAL_FIELDS if k not in ("agent_steps", "wall_s")}}
            evals.append(rec)
            write_text_atomic(out / "eval.csv", _csv_text(EVAL_FIELDS, evals))
            key = (rec["cost_mean"], -rec["secure_share"])
            if best_key is None or key < best_key:
                best_key, best = key, rec
                save(out / "best_model.pt", checkpoint(self.agent, self.obs_norm, self.state_norm,
                                                       {**self.meta(), "eval": rec}))
            eval_s += time.perf_counter() - t0
            return rec

        for it in range(1, self.iterations + 1):
            if o["anneal_lr"]:
                for g in self.optim.param_groups:
                    g["lr"] = o["lr"] * (1.0 - (it - 1) / self.iterations)
            finished = []
            with torch.no_grad():
                for t in range(T):
                    xa, mask, crit = cur
                    act, logp = self.agent.heads.sample(self.agent.actor(xa), mask, self.gen)
                    buf_x[t], buf_mask[t], buf_act[t], buf_logp[t] = xa, mask, act, logp
                    buf_crit[t] = crit
                    buf_val[t] = self._values(crit)
                    buf_valid[t] = torch.from_numpy(~prev_done)
                    env_act = act.reshape(N, A * C).numpy() if self.v1 else act[:, 0].reshape(N, A).numpy()
                    state, reward, term, trunc, info = self.vec.step(env_act)
                    done = term | trunc
                    buf_rew[t] = torch.from_numpy(reward.astype(np.float32))
                    term_or_cut = term | (trunc & (o["truncation"] == "terminal"))
                    buf_term[t] = torch.from_numpy(term_or_cut.astype(np.float32))
                    buf_done[t] = torch.from_numpy(done.astype(np.float32))
                    ep_ret += np.where(prev_done, 0.0, reward)
                    if done.any():
                        finished.extend(ep_ret[done].tolist())
                        ep_ret[done] = 0.0
                    prev_done = done
                    cur = self._observe(state, info)
                next_val = self._values(cur[2])
            agent_steps += self.batch
            stats = self._update(buf_x, buf_mask, buf_act, buf_logp, buf_val, buf_crit, buf_rew, buf_term, buf_done,
                                 buf_valid, next_val)
            train_s = time.perf_counter() - t_start - eval_s
            progress.append({"iteration": it, "agent_steps": agent_steps, "env_steps": agent_steps // A,
                             "wall_s": round(time.perf_counter() - t_start, 3), "train_s": round(train_s, 3),
                             "agent_steps_per_s": round(agent_steps / train_s, 1), "episodes": len(finished),
                             "return_mean": float(np.mean(finished)) if finished else "",
                             "lr": self.optim.param_groups[0]["lr"], **stats})
            write_text_atomic(out / "progress.csv", _csv_text(PROGRESS_FIELDS, progress))
            bar.update(self.batch)
            bar.set_postfix(ret=f"{progress[-1]['return_mean']:.3g}" if finished else "-",
                            sps=f"{agent_steps / train_s:.0f}")
            if agent_steps >= next_eval or it == self.iterations:
                while next_eval <= agent_steps:
                    next_eval += o["eval_every"]
                evaluate()
        bar.close()
        train_s = time.perf_counter() - t_start - eval_s
        save(out / "model.pt", checkpoint(self.agent, self.obs_norm, self.state_norm,
                                          {**self.meta(), "eval": evals[-1]}))
        self.vec.close()
        return {"agent_steps": agent_steps, "train_s": train_s, "eval_s": eval_s,
                "wall_s": time.perf_counter() - t_start, "agent_steps_per_s": agent_steps / train_s,
                "final": evals[-1], "best": best, "iterations": self.iterations}

    # ---------------- update ----------------
    def _update(self, buf_x, buf_mask, buf_act, buf_logp, buf_val, buf_crit, buf_rew, buf_term, buf_done, buf_valid,
                next_val) -> dict:
        """GAE, then ``epochs`` x ``minibatches`` clipped-PPO steps on the rollout's valid rows."""
        torch, o = self.torch, self.opts
        T, N, A = o["num_steps"], self.N, self.A
        gamma, lam = o["gamma"], o["gae_lambda"]
        vals = buf_val.view(T, N, A)
        adv = torch.zeros(T, N, A)
        last = torch.zeros(N, A)
        nv = next_val.view(N, A)
        for t in reversed(range(T)):
            nxt = nv if t == T - 1 else vals[t + 1]
            delta = buf_rew[t, :, None] + gamma * nxt * (1.0 - buf_term[t, :, None]) - vals[t]
            last = delta + gamma * lam * (1.0 - buf_done[t, :, None]) * last
            adv[t] = last
        ret = adv + vals
        rows = torch.nonzero(buf_valid.repeat_interleave(A, dim=1).reshape(-1))[:, 0]
        x, mask, act = buf_x.reshape(T * N * A, -1), buf_mask.reshape(T * N * A, -1), buf_act.reshape(T * N * A, -1)
        logp_old, adv_f, ret_f = buf_logp.reshape(-1), adv.reshape(-1), ret.reshape(-1)
        crit = buf_crit.reshape(T * N, -1) if self.mappo else buf_crit.reshape(T * N * A, -1)
        n = int(rows.numel())
        mb = max(1, n // o["minibatches"])
        stats = {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "approx_kl": 0.0, "clipfrac": 0.0}
        k = 0
        for _ in range(o["epochs"]):
            perm = rows[torch.randperm(n, generator=self.gen)]
            for s in range(0, n - mb + 1, mb):
                i = perm[s:s + mb]
                logp, ent = self.agent.heads.evaluate(self.agent.actor(x[i]), mask[i], act[i])
                v = self.agent.value(crit[i // A] if self.mappo else crit[i])
                log_ratio = logp - logp_old[i]
                ratio = log_ratio.exp()
                a = adv_f[i]
                a = (a - a.mean()) / (a.std() + 1e-8)
                pg = torch.max(-a * ratio, -a * ratio.clamp(1.0 - o["clip"], 1.0 + o["clip"])).mean()
                v_loss = 0.5 * (v - ret_f[i]).square().mean()
                entropy = ent.mean()
                loss = pg - o["ent_coef"] * entropy + o["vf_coef"] * v_loss
                self.optim.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.agent.parameters(), o["max_grad_norm"])
                self.optim.step()
                with torch.no_grad():
                    stats["policy_loss"] += float(pg)
                    stats["value_loss"] += float(v_loss)
                    stats["entropy"] += float(entropy)
                    stats["approx_kl"] += float(((ratio - 1.0) - log_ratio).mean())
                    stats["clipfrac"] += float(((ratio - 1.0).abs() > o["clip"]).float().mean())
                k += 1
        out = {key: round(v / max(k, 1), 6) for key, v in stats.items()}
        y, pred = ret_f[rows], buf_val.reshape(-1)[rows]
        var_y = float(y.var()) if n > 1 else 0.0
        out["explained_variance"] = round(1.0 - float((y - pred).var()) / var_y, 6) if var_y > 0 else ""
        return out


def main(argv=None) -> dict:
    """Train; returns the ``policy.json`` content. ``argv``: the arguments (default ``sys.argv[1:]``);
    ``ValueError`` names a bad option."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    opts, env_options = resolve(args)
    from dgenv.atomic import check_out_path, write_text_atomic
    from dgenv.envs import info_for

    info = info_for(opts["env"])
    check_out_path(args.out, "dir", "--out")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "python -m train.ppo_batched" + ("" if not argv else " " + shlex.join(argv))
    trainer = Trainer(info.name, opts, env_options)
    res = trainer.run(out, quiet=args.quiet)
    opts = trainer.opts
    from dgenv.speed.common import machine

    meta = {"format": "dgenv-native-ppo-run", "schema": SCHEMA, "algo": opts["algo"], "kind": "native",
            "script": "train/ppo_batched.py", "command": command, "options": opts, "env": info.name,
            "case": info.case, "version": info.version, "env_options": env_options,
            "hyperparameters": {k: opts[k] for k in ("num_envs", "num_steps", "lr", "hidden", "epochs", "minibatches",
                                                     "gamma", "gae_lambda", "clip", "ent_coef", "vf_coef",
                                                     "max_grad_norm", "anneal_lr", "truncation")},
            "network": {"obs_dim": trainer.obs_dim, "n_agents": trainer.A, "actor_input": trainer.obs_dim + trainer.A,
                        "critic_input": trainer.agent.critic_dim, "state_dim": trainer.state_dim,
                        "nvec": trainer.nvec, "hidden": [opts["hidden"]] * 2},
            "agent_steps": res["agent_steps"], "iterations": res["iterations"],
            "agent_steps_per_s": round(res["agent_steps_per_s"], 1), "train_s": round(res["train_s"], 2),
            "eval_s": round(res["eval_s"], 2), "wall_s": round(res["wall_s"], 2),
            "eval": {"set": "val", "scenarios": opts["eval_n"], "every": opts["eval_every"], "final": res["final"],
                     "best": res["best"]},
            "files": {"model": "model.pt", "best_model": "best_model.pt", "progress": "progress.csv",
                      "eval": "eval.csv"},
            "machine": machine(), "cpu_count": os.cpu_count(), "versions": versions()}
    write_text_atomic(out / "policy.json", json.dumps(meta, indent=2, default=str) + "\n")
    return meta


def cli(argv=None) -> int:
    """The command line: bad input exits 2 with one line on stderr."""
    try:
        main(argv)
    except ValueError as exc:
        print(f"python -m train.ppo_batched: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(cli())
