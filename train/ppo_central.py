"""Centralised PPO on the Gymnasium view: one agent observing the global state and choosing every
DG's action at once (``gym.make("dgenv/IEEE37-3MT-v0")``: ``MultiDiscrete([K + 2] * A)``).

Same conventions as :mod:`train.ppo_shared` (arguments, ``--config`` with an ``algo`` object of
SB3 keyword arguments instead of ``ppo``, seeding, ``progress.csv``, ``eval.csv`` on the ``val``
set, checkpoints, ``best_model.zip``, ``model.zip``, ``policy.json`` with ``kind: centralised``).
Environments: ``--n-envs`` copies in SB3's ``DummyVecEnv`` (``make_vec_env``, seeded ``seed + i``),
scenarios of the ``train`` set. :func:`train_central` is shared with :mod:`train.sac_continuous`.

    python -m train.ppo_central --env ieee37_3mt_v0 --steps 100000 --seed 0 --out runs/ppo_central
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from train.ppo_shared import (DEFAULTS, PPO_DEFAULTS, ValEvalCallback, add_common_args, command_line, make_evaluator,
                              make_logger, merge, val_scenarios, versions, write_sidecar)

FIXED = {"scenarios": "train"}


def train_central(algo: str, module: str, argv, action_mode: str, algo_defaults: dict, run_defaults: dict) -> dict:
    """Train SB3 ``algo`` (``"PPO"`` or ``"SAC"``) on the centralised env in ``action_mode``;
    returns the ``policy.json`` content. ``module``: the script's module (for the command line)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog=f"python -m {module}")
    add_common_args(parser)
    args = parser.parse_args(argv)
    raw = _load_central_config(args.config) if args.config else {}
    run = merge(args, raw, run_defaults)
    algo_kwargs = {**algo_defaults, **raw.get("algo", {})}
    user_env = dict(raw.get("env_options", {}))
    for k in ("scenarios", "action_mode"):
        if k in user_env:
            raise ValueError(f"--config: env_options[{k!r}] is fixed by this script")
    env_options = {**FIXED, "action_mode": action_mode, **user_env}

    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.utils import set_random_seed

    from dgenv.benchmark import CentralLearned
    from dgenv.envs import info_for          # importing dgenv.envs registers the Gymnasium ids

    torch.set_num_threads(args.torch_threads)
    info = info_for(run["env"])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    set_random_seed(run["seed"])
    vec = make_vec_env(info.gym_id, n_envs=run["n_envs"], seed=run["seed"], env_kwargs=env_options)
    model = getattr(sb3, algo)("MlpPolicy", vec, verbose=0, device="cpu", seed=run["seed"], **algo_kwargs)
    model.set_logger(make_logger(out, verbose=not args.quiet))
    scns = val_scenarios(info.case, run["eval_n"])
    eval_opts = {k: v for k, v in env_options.items() if k != "scenarios"}
    evaluate = make_evaluator(info.case, scns, eval_opts, run["seed"] + 10_000,
                              lambda m: CentralLearned(m, "training", action_mode))
    evaluator = ValEvalCallback.make(evaluate, run["eval_every"], out)
    ckpt = CheckpointCallback(save_freq=max(run["checkpoint_every"] // vec.num_envs, 1),
                              save_path=str(out / "checkpoints"), name_prefix=module.split(".")[-1])
    t0 = time.time()
    model.learn(total_timesteps=run["steps"], callback=CallbackList([ckpt, evaluator]))
    train_s = time.time() - t0
    final = evaluator.history[-1] if evaluator.history and evaluator.history[-1]["timesteps"] == model.num_timesteps \
        else evaluator.run()
    model.save(str(out / "model.zip"))
    vec.close()
    meta = {"format": "dgenv-policy", "algo": algo, "kind": "centralised", "action_mode": action_mode,
            "script": module.replace(".", "/") + ".py", "command": command_line(module, argv), "env": run["env"],
            "gym_id": info.gym_id, "case": info.case, "seed": run["seed"], "steps": run["steps"],
            "num_timesteps": int(model.num_timesteps), "n_envs": run["n_envs"], "env_options": env_options,
            "algo_kwargs": algo_kwargs, "policy": "MlpPolicy",
            "eval": {"set": "val", "scenarios": len(scns), "every": run["eval_every"], "final": final},
            "observation_shape": list(model.observation_space.shape), "train_wall_s": round(train_s, 1),
            "torch_threads": args.torch_threads, "versions": versions()}
    write_sidecar(out, meta)
    return meta


def _load_central_config(path) -> dict:
    """A ``--config`` file of a centralised script: :func:`train.ppo_shared.load_config`'s keys
    with ``algo`` (SB3 keyword arguments) in place of ``ppo``."""
    import json

    with open(path) as fh:
        cfg = json.load(fh)
    if not isinstance(cfg, dict):
        raise ValueError(f"--config {path}: expected a JSON object")
    keys = set(DEFAULTS) | {"algo", "env_options"}
    unknown = sorted(set(cfg) - keys)
    if unknown:
        raise ValueError(f"--config {path}: unknown key(s) {unknown}; keys: {sorted(keys)}")
    for k in ("algo", "env_options"):
        if k in cfg and not isinstance(cfg[k], dict):
            raise ValueError(f"--config {path}: field {k!r} must be an object")
    return cfg


def main(argv=None) -> dict:
    """Train centralised PPO (discrete actions); returns the ``policy.json`` content."""
    return train_central("PPO", "train.ppo_central", argv, "discrete", PPO_DEFAULTS, DEFAULTS)


if __name__ == "__main__":
    main()
