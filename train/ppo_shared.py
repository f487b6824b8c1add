"""PPO with parameter sharing over the PettingZoo environments (one policy for every DG agent).

The case's parallel environment (discrete actions, ``agent_death=False``, scenarios of the
frozen ``train`` set) goes through SuperSuit's ``pettingzoo_env_to_vec_env_v1`` and
``concat_vec_envs_v1(..., base_class="stable_baselines3")``: ``--n-envs`` copies x A agents
become one SB3 vector env, so each agent's (observation, action, reward) is one sample of the one
shared policy. ``--steps`` counts those agent-steps (SB3's ``num_timesteps``).

Run from the repository root::

    python -m train.ppo_shared --env ieee37_3mt_v0 --steps 100000 --seed 0 --out runs/ppo37

Outputs in ``--out``: ``progress.csv`` (SB3 logger; TensorBoard event files too when the
``tensorboard`` package is importable), ``eval.csv`` (the deterministic policy on the ``val``
set every ``--eval-every`` steps: mean summed J_LCA in pu^2 s, stable share, mean episode
reward), ``checkpoints/`` (``CheckpointCallback``), ``best_model.zip`` (best evaluation: highest
stable share, then lowest J_LCA), ``model.zip`` (the final model) and ``policy.json`` (the
exact command, seed, steps, environment options, hyperparameters, versions, final evaluation).

``--config FILE.json`` may hold any of ``env``, ``steps``, ``seed``, ``n_envs``, ``eval_every``,
``eval_n``, ``checkpoint_every`` and two objects: ``ppo`` (keyword arguments of SB3's ``PPO``)
and ``env_options`` (options of the environment, ``docs/environments.md``); command-line values
win over the file. Seeding: ``stable_baselines3.common.utils.set_random_seed(seed)`` (Python,
NumPy, torch) and the vector env reset with ``seed`` (copy ``i`` draws its scenarios from
``seed + i``); SB3's own ``seed=`` is not used (SuperSuit's ``ConcatVecEnv`` has no ``seed``).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shlex
import sys
import time
from pathlib import Path

DEFAULTS = {"env": "ieee37_3mt_v0", "steps": 100_000, "seed": 0, "n_envs": 4, "eval_every": 25_000, "eval_n": None,
            "checkpoint_every": 50_000}
PPO_DEFAULTS = {"learning_rate": 3e-4, "n_steps": 256, "batch_size": 512, "n_epochs": 5, "gamma": 0.99,
                "gae_lambda": 0.95, "ent_coef": 0.01, "clip_range": 0.2}
FIXED_ENV_OPTIONS = {"scenarios": "train", "agent_death": False, "action_mode": "discrete"}
CONFIG_KEYS = set(DEFAULTS) | {"ppo", "env_options"}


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


def load_config(path) -> dict:
    """The ``--config`` JSON file as a dict; ``ValueError`` names an unknown key or a bad field."""
    if path is None:
        return {}
    with open(path) as fh:
        cfg = json.load(fh)
    if not isinstance(cfg, dict):
        raise ValueError(f"--config {path}: expected a JSON object")
    unknown = sorted(set(cfg) - CONFIG_KEYS)
    if unknown:
        raise ValueError(f"--config {path}: unknown key(s) {unknown}; keys: {sorted(CONFIG_KEYS)}")
    for k in ("ppo", "env_options"):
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


def val_scenarios(case: str, n=None) -> list:
    """The first ``n`` (all when None) scenarios of the case's ``val`` set."""
    from dgenv.scenarios import get_set

    scns = list(get_set("val", case))
    return scns if n is None else scns[:n]


class ValEvalCallback:
    """Factory of an SB3 callback that evaluates the current model on ``val`` scenarios.

    ``evaluate(model) -> dict`` returns the metrics (``j_lca_mean`` pu^2 s, ``stable_share``,
    ``reward_mean``); each evaluation is appended to ``out/eval.csv`` and logged as ``eval/*``,
    and the best (highest stable share, then lowest J_LCA) model is saved as ``best_model.zip``.
    """

    FIELDS = ("timesteps", "wall_s", "episodes", "j_lca_mean", "stable_share", "online_share", "reward_mean")

    @staticmethod
    def make(evaluate, every: int, out: Path):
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
                res = {"timesteps": int(self.num_timesteps), "wall_s": round(time.time() - self.t0, 1),
                       **evaluate(self.model)}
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
    """``evaluate(model) -> dict``: ``wrap(model)`` (a :mod:`dgenv.benchmark` policy) on
    ``scenarios`` with deterministic actions, through the benchmark's episode runner, in one
    parallel environment with ``env_options`` (built once and reused; episode ``i`` resets with
    ``seed + i``): mean summed J_LCA (pu^2 s), stable share, DGs online, mean episode reward
    summed over the agents."""
    from dgenv.benchmark import run_policy_episode
    from dgenv.envs import make_parallel

    scenarios = list(scenarios)
    env = make_parallel(case, **{**env_options, "scenarios": scenarios})

    def evaluate(model) -> dict:
        pol = wrap(model)
        rows = [run_policy_episode(env, pol, s, i, seed + i) for i, s in enumerate(scenarios)]
        n = len(rows)
        return {"episodes": n, "j_lca_mean": sum(r["j_lca"] for r in rows) / n,
                "stable_share": sum(r["stable"] for r in rows) / n,
                "online_share": sum(r["online"] for r in rows) / sum(r["n_dgs"] for r in rows),
                "reward_mean": sum(r["reward"] for r in rows) / n}

    return evaluate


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


def main(argv=None) -> dict:
    """Train; returns the ``policy.json`` content. ``argv``: the arguments (default ``sys.argv[1:]``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="python -m train.ppo_shared", description=__doc__.split("\n\n")[0])
    add_common_args(parser)
    args = parser.parse_args(argv)
    config = load_config(args.config)
    run = merge(args, config, DEFAULTS)
    ppo_kwargs = {**PPO_DEFAULTS, **config.get("ppo", {})}
    user_env = dict(config.get("env_options", {}))
    clash = sorted(set(user_env) & set(FIXED_ENV_OPTIONS))
    if clash:
        raise ValueError(f"--config: env_options {clash} are fixed by this script ({FIXED_ENV_OPTIONS})")
    env_options = {**FIXED_ENV_OPTIONS, **user_env}

    import supersuit as ss
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecMonitor

    from dgenv.envs import info_for, make_parallel

    import torch

    if args.torch_threads < 1:
        raise ValueError(f"--torch-threads: must be >= 1, got {args.torch_threads}")
    torch.set_num_threads(args.torch_threads)
    case = info_for(run["env"]).case
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    set_random_seed(run["seed"])
    env = make_parallel(case, **env_options)
    n_agents = len(env.possible_agents)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, run["n_envs"], num_cpus=0, base_class="stable_baselines3")
    vec.venv.reset(seed=run["seed"])
    vec = VecMonitor(vec)
    model = PPO("MlpPolicy", vec, verbose=0, device="cpu", **ppo_kwargs)
    model.set_logger(make_logger(out, verbose=not args.quiet))
    scns = val_scenarios(case, run["eval_n"])
    from dgenv.benchmark import SharedLearned

    evaluate = make_evaluator(case, scns, env_options, run["seed"] + 10_000, lambda m: SharedLearned(m, "training"))
    n_vec = vec.num_envs
    evaluator = ValEvalCallback.make(evaluate, run["eval_every"], out)
    ckpt = CheckpointCallback(save_freq=max(run["checkpoint_every"] // n_vec, 1), save_path=str(out / "checkpoints"),
                              name_prefix="ppo_shared")
    t0 = time.time()
    model.learn(total_timesteps=run["steps"], callback=CallbackList([ckpt, evaluator]))
    train_s = time.time() - t0
    final = evaluator.history[-1] if evaluator.history and evaluator.history[-1]["timesteps"] == model.num_timesteps \
        else evaluator.run()
    model.save(str(out / "model.zip"))
    vec.close()
    meta = {"format": "dgenv-policy", "algo": "PPO", "kind": "shared", "action_mode": "discrete",
            "script": "train/ppo_shared.py", "command": command_line("train.ppo_shared", argv),
            "env": run["env"], "case": case, "seed": run["seed"], "steps": run["steps"],
            "num_timesteps": int(model.num_timesteps), "n_envs": run["n_envs"], "n_agents": n_agents,
            "vec_envs": n_vec, "env_options": env_options, "ppo": ppo_kwargs, "policy": "MlpPolicy",
            "eval": {"set": "val", "scenarios": len(scns), "every": run["eval_every"], "final": final},
            "observation_shape": list(model.observation_space.shape), "n_actions": int(model.action_space.n),
            "train_wall_s": round(train_s, 1), "torch_threads": args.torch_threads, "cpu_count": os.cpu_count(), "versions": versions()}
    write_sidecar(out, meta)
    return meta


if __name__ == "__main__":
    main()
