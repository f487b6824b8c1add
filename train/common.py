"""What the training scripts share: arguments and ``--config`` files, the SB3 logger
(``progress.csv``), the evaluation on the ``val`` set (``eval.csv``, ``best_model.zip``),
checkpoints, the training run itself and the ``policy.json`` sidecar.

Used by :mod:`train.ppo_shared`, :mod:`train.ppo_central` and :mod:`train.sac_continuous`;
``train/README.md`` documents their command lines. Stable-Baselines3 and torch are imported
inside the functions, so a bad argument or config file fails before they load.
"""

from __future__ import annotations

import argparse
import csv
import json
import shlex
import sys
import time
from pathlib import Path

DEFAULTS = {"env": "ieee37_3mt_v0", "steps": 100_000, "seed": 0, "n_envs": 4, "eval_every": 25_000, "eval_n": None,
            "checkpoint_every": 50_000}
PPO_DEFAULTS = {"learning_rate": 3e-4, "n_steps": 256, "batch_size": 512, "n_epochs": 5, "gamma": 0.99,
                "gae_lambda": 0.95, "ent_coef": 0.01, "clip_range": 0.2}


SHARED_ENV_OPTIONS = {"scenarios": "train", "agent_death": False, "action_mode": "discrete"}
"""The environment options every shared-policy trainer fixes: the ``train`` scenarios, every agent
kept to the horizon, discrete actions."""


def shared_env_options(user_env) -> dict:
    """:data:`SHARED_ENV_OPTIONS` with a ``--config`` file's ``env_options`` (``user_env``) added;
    ``ValueError`` for an object that is not a dict or that sets a fixed option."""
    if not isinstance(user_env, dict):
        raise ValueError("--config: field 'env_options' must be an object")
    clash = sorted(set(user_env) & set(SHARED_ENV_OPTIONS))
    if clash:
        raise ValueError(f"--config: env_options {clash} are fixed by this script ({SHARED_ENV_OPTIONS})")
    return {**SHARED_ENV_OPTIONS, **user_env}


def tensorboard_available() -> bool:
    """Whether the ``tensorboard`` package (needed by SB3's TensorBoard writer) is importable."""
    import importlib.util

    return importlib.util.find_spec("tensorboard") is not None


def make_logger(out: Path, verbose: bool = True):
    """SB3 logger writing ``out/progress.csv`` (and TensorBoard files when available)."""
    from stable_baselines3.common.logger import configure

    formats = ["csv"] + (["stdout"] if verbose else [])
    if tensorboard_available():
        formats.append("tensorboard")
    else:
        print("note: the 'tensorboard' package is not installed, so no TensorBoard logs are written "
              "(pip install tensorboard to get them); progress.csv is written", file=sys.stderr)
    return configure(str(out), formats)


def load_config(path, algo_key: str) -> dict:
    """The ``--config`` JSON file as a dict ({} when ``path`` is None): the keys of
    :data:`DEFAULTS` and two objects, ``algo_key`` (SB3 keyword arguments: ``ppo`` or ``algo``)
    and ``env_options``. ``ValueError`` names an unknown key or a bad field."""
    if path is None:
        return {}
    with open(path) as fh:
        cfg = json.load(fh)
    if not isinstance(cfg, dict):
        raise ValueError(f"--config {path}: expected a JSON object")
    keys = set(DEFAULTS) | {algo_key, "env_options"}
    unknown = sorted(set(cfg) - keys)
    if unknown:
        raise ValueError(f"--config {path}: unknown key(s) {unknown}; keys: {sorted(keys)}")
    for k in (algo_key, "env_options"):
        if k in cfg and not isinstance(cfg[k], dict):
            raise ValueError(f"--config {path}: field {k!r} must be an object")
    return cfg


def merge(args, config: dict, defaults: dict) -> dict:
    """Command-line value if given, else the config file's, else the default."""
    out = {}
    for k, v in defaults.items():
        cli = getattr(args, k, None)
        out[k] = cli if cli is not None else config.get(k, v)
    for k in ("steps", "n_envs", "eval_every", "checkpoint_every"):
        if not isinstance(out[k], int) or isinstance(out[k], bool) or out[k] < 1:
            raise ValueError(f"{k}: must be a positive integer, got {out[k]!r}")
    if out["eval_n"] is not None and (not isinstance(out["eval_n"], int) or out["eval_n"] < 1):
        raise ValueError(f"eval_n: must be a positive integer or null, got {out['eval_n']!r}")
    return out


def add_common_args(p: argparse.ArgumentParser) -> None:
    """The arguments every training script takes (defaults come from :data:`DEFAULTS` or --config)."""
    p.add_argument("--env", help=f"environment: case, module or Gymnasium id (default {DEFAULTS['env']})")
    p.add_argument("--steps", type=int, help="training steps (SB3 num_timesteps)")
    p.add_argument("--seed", type=int, help="seed (default 0)")
    p.add_argument("--n-envs", dest="n_envs", type=int, help="environment copies")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--eval-every", dest="eval_every", type=int, help="steps between evaluations on the val set")
    p.add_argument("--eval-n", dest="eval_n", type=int, help="evaluate on the first N val scenarios (default all)")
    p.add_argument("--checkpoint-every", dest="checkpoint_every", type=int, help="steps between checkpoints")
    p.add_argument("--config", help="JSON file of settings (see the module docstring)")
    p.add_argument("--torch-threads", dest="torch_threads", type=int, default=1,
                   help="torch intra-op threads (default 1: on a busy machine more threads make the small MLP "
                        "several times slower)")
    p.add_argument("--quiet", action="store_true", help="no stdout logging")


def prepare(args, run: dict):
    """Before the environments are built: torch's threads (``--torch-threads``), the environment's
    :func:`dgenv.envs.info_for`, the output folder (created) and ``set_random_seed(run["seed"])``
    (Python, NumPy, torch). Returns ``(info, out)``."""
    import torch
    from stable_baselines3.common.utils import set_random_seed

    from dgenv.envs import info_for  # importing dgenv.envs registers the Gymnasium ids

    torch.set_num_threads(args.torch_threads)
    info = info_for(run["env"])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    set_random_seed(run["seed"])
    return info, out


def val_scenarios(case: str, n=None) -> list:
    """The first ``n`` (all when None) scenarios of the case's ``val`` set."""
    from dgenv.scenarios import get_set

    scns = list(get_set("val", case))
    return scns if n is None else scns[:n]


class ValEvalCallback:
    """Factory of an SB3 callback that evaluates the current model on ``val`` scenarios.

    ``evaluate(model) -> dict`` returns the metrics (``j_lca_mean`` pu^2 s, ``stable_share``,
    ``reward_mean``, and the other columns of :data:`dgenv.policies.learned.evaluation.EVAL_FIELDS`:
    ``cost_mean`` kWh-equivalent, ``secure_share``, ``return_mean``); each evaluation is appended
    to ``out/eval.csv`` and logged as ``eval/*``, and the best (highest stable share, then lowest
    J_LCA) model is saved as ``best_model.zip``. ``agent_steps`` is SB3's ``timesteps`` times
    ``agents_per_step`` (1 when each SB3 sample is one agent's step, as with parameter sharing;
    the number of agents when each sample is a step of the whole system, as for a centralised
    policy).
    """

    FIELDS = ("timesteps", "agent_steps", "wall_s", "episodes", "cost_mean", "secure_share", "stable_share",
              "j_lca_mean", "online_share", "reward_mean", "return_mean")

    @staticmethod
    def make(evaluate, every: int, out: Path, agents_per_step: int = 1):
        from stable_baselines3.common.callbacks import BaseCallback

        class _Cb(BaseCallback):
            def __init__(self):
                super().__init__()
                self.next_at, self.best, self.t0, self.history = every, None, time.time(), []
                self.path = out / "eval.csv"

            def _on_training_start(self) -> None:
                self.t0 = time.time()
                with open(self.path, "w", newline="") as fh:
                    csv.DictWriter(fh, fieldnames=ValEvalCallback.FIELDS).writeheader()

            def run(self) -> dict:
                res = {"timesteps": int(self.num_timesteps), "agent_steps": int(self.num_timesteps) * agents_per_step,
                       "wall_s": round(time.time() - self.t0, 1), **evaluate(self.model)}
                self.history.append(res)
                with open(self.path, "a", newline="") as fh:
                    csv.DictWriter(fh, fieldnames=ValEvalCallback.FIELDS).writerow(res)
                for k in ("j_lca_mean", "stable_share", "online_share", "reward_mean"):
                    self.logger.record(f"eval/{k}", res[k])
                key = (res["stable_share"], -res["j_lca_mean"])
                if self.best is None or key > self.best:
                    self.best = key
                    self.model.save(str(out / "best_model.zip"))
                return res

            def _on_step(self) -> bool:
                if self.num_timesteps >= self.next_at:
                    self.next_at += every
                    self.run()
                return True

        return _Cb()


def make_evaluator(case: str, scenarios, env_options: dict, seed: int, wrap):
    """``evaluate(model) -> dict``: ``wrap(model)`` (a :class:`dgenv.policies.Policy`) on
    ``scenarios`` with deterministic actions, through the benchmark's episode runner, in one
    parallel environment with ``env_options`` (built once and reused; episode ``i`` resets with
    ``seed + i``): mean summed J_LCA (pu^2 s), stable share, DGs online, mean episode reward
    summed over the agents (``reward_mean``, and the same as ``return_mean``), mean episode cost
    (``cost_mean``, kWh-equivalent, ``docs/benchmark.md``) and secure share (stable at the
    horizon with every DG online), as :func:`dgenv.policy_benchmark.summarise` defines them. The
    function's ``n_agents`` attribute is the environment's number of agents."""
    from dgenv.envs import make_parallel
    from dgenv.policy_benchmark import run_policy_episode

    scenarios = list(scenarios)
    env = make_parallel(case, **{**env_options, "scenarios": scenarios})

    def evaluate(model) -> dict:
        pol = wrap(model)
        rows = [run_policy_episode(env, pol, s, i, seed + i) for i, s in enumerate(scenarios)]
        n = len(rows)
        reward = sum(r["reward"] for r in rows) / n
        return {"episodes": n, "cost_mean": sum(r["cost"] for r in rows) / n,
                "secure_share": sum(r["secure"] for r in rows) / n, "j_lca_mean": sum(r["j_lca"] for r in rows) / n,
                "stable_share": sum(r["stable"] for r in rows) / n,
                "online_share": sum(r["online"] for r in rows) / sum(r["n_dgs"] for r in rows),
                "reward_mean": reward, "return_mean": reward}

    evaluate.n_agents = len(env.possible_agents)
    return evaluate


def learn(model, vec, run: dict, out: Path, *, case: str, eval_options: dict, wrap, name_prefix: str,
          quiet: bool) -> dict:
    """Train ``model`` on the vector env ``vec`` for ``run["steps"]`` steps and save it.

    Sets the :func:`make_logger` logger, evaluates ``wrap(model)`` on the first ``run["eval_n"]``
    ``val`` scenarios of ``case`` (environment options ``eval_options``, seeds from
    ``run["seed"] + 10_000``) every ``run["eval_every"]`` steps and once more at the end unless
    the last evaluation fell on the last step (``eval.csv``'s ``agent_steps`` counts SB3's samples
    as agent-steps when ``vec`` has more environments than ``run["n_envs"]``, the agents of each
    copy concatenated as with SuperSuit, and as steps of every agent otherwise), checkpoints
    every ``run["checkpoint_every"]`` steps to ``out/checkpoints/{name_prefix}_*.zip``, then
    writes ``out/model.zip`` and closes ``vec``. Returns ``{"final": last evaluation,
    "scenarios": how many, "train_s": wall s}``.
    """
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    model.set_logger(make_logger(out, verbose=not quiet))
    scns = val_scenarios(case, run["eval_n"])
    evaluate = make_evaluator(case, scns, eval_options, run["seed"] + 10_000, wrap)
    agents_per_step = 1 if vec.num_envs > run["n_envs"] else evaluate.n_agents
    evaluator = ValEvalCallback.make(evaluate, run["eval_every"], out, agents_per_step)
    ckpt = CheckpointCallback(save_freq=max(run["checkpoint_every"] // vec.num_envs, 1),
                              save_path=str(out / "checkpoints"), name_prefix=name_prefix)
    t0 = time.time()
    model.learn(total_timesteps=run["steps"], callback=CallbackList([ckpt, evaluator]))
    train_s = time.time() - t0
    final = evaluator.history[-1] if evaluator.history and evaluator.history[-1]["timesteps"] == model.num_timesteps \
        else evaluator.run()
    model.save(str(out / "model.zip"))
    vec.close()
    return {"final": final, "scenarios": len(scns), "train_s": train_s}


def versions() -> dict:
    import gymnasium
    import stable_baselines3
    import torch

    out = {"python": sys.version.split()[0], "stable_baselines3": stable_baselines3.__version__,
           "torch": torch.__version__, "gymnasium": gymnasium.__version__}
    try:
        import supersuit

        out["supersuit"] = supersuit.__version__
    except ImportError:
        pass
    return out


def write_sidecar(out: Path, meta: dict) -> Path:
    """``out/policy.json`` (atomic write)."""
    from dgenv.atomic import write_text_atomic

    path = out / "policy.json"
    write_text_atomic(path, json.dumps(meta, indent=2, default=str) + "\n")
    return path


def command_line(module: str, argv) -> str:
    """The command that reproduces this run, from the repository root."""
    return "python -m " + module + ("" if not argv else " " + shlex.join(list(argv)))
