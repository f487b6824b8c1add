"""Training speed (``dgenv bench --train``, ``python -m dgenv.speed --train``): the native batched
PPO (``train/ppo_batched.py``) against the SB3 + SuperSuit shared PPO (``train/ppo_shared.py``) on
the same task with the same networks, one after the other in one run (:func:`train_bench`)."""

from __future__ import annotations

import os
import time
from pathlib import Path

from .common import machine

TRAIN_TASK = "ieee37_3mt_v0"
TRAIN_BUDGET = 73_728          # agent-steps: 3 native rollouts (64 copies x 128 steps x 3 agents), 24 SB3 ones
TRAIN_BUDGET_QUICK = 24_576


def _train_scripts() -> Path:
    """The repository's ``train`` folder (the training scripts are not part of the package)."""
    root = Path(__file__).resolve().parents[2]
    if not (root / "train" / "ppo_batched.py").is_file() or not (root / "train" / "ppo_shared.py").is_file():
        raise ValueError(f"bench --train: the training scripts are not there ({root / 'train'}); run it from a "
                         f"checkout of the repository")
    return root


def _run_trainer(root: Path, module: str, args: list) -> float:
    """Run ``python -m module args`` from ``root``; its wall time, s. ``RuntimeError`` with the
    last line of its stderr when it fails."""
    import subprocess
    import sys

    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", module, *args], cwd=root, capture_output=True, text=True)
    if p.returncode != 0:
        tail = (p.stderr.strip().splitlines() or [""])[-1]
        raise RuntimeError(f"bench --train: {module} failed (exit {p.returncode}): {tail}")
    return time.perf_counter() - t0


def _steady_rate(path: Path, steps_col: str, time_col: str):
    """Agent-steps per second after the first rollout (the simulators' cold start), from a
    trainer's ``progress.csv``; None with fewer than two rows or no time between them."""
    import csv

    with open(path, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r.get(steps_col) and r.get(time_col)]
    if len(rows) < 2:
        return None
    dt = float(rows[-1][time_col]) - float(rows[0][time_col])
    return round((float(rows[-1][steps_col]) - float(rows[0][steps_col])) / dt, 1) if dt > 0 else None


def train_bench(task: str = TRAIN_TASK, steps: int = None, quick: bool = False, seed: int = 0, hidden: int = 64,
                algo: str = "ippo") -> dict:
    """Training speed: the native batched PPO (``train/ppo_batched.py``, ``--algo algo``, 64 copies)
    and the SB3 + SuperSuit shared PPO (``train/ppo_shared.py``, its defaults: 4 copies, 256 steps,
    batch 512, 5 epochs) on the same task with the same networks (actor and critic two hidden
    layers of ``hidden`` tanh units) for ``steps`` agent-steps (default :data:`TRAIN_BUDGET`,
    :data:`TRAIN_BUDGET_QUICK` with ``quick``), one after the other, each in its own process with
    one torch thread, no evaluation during training (each scores one ``val`` scenario at the end,
    outside the timing).

    ``native_agent_steps_per_s``: agent-steps / training wall time (rollouts and updates, the
    cold start of the simulators included; the trainer's ``policy.json``); ``sb3_agent_steps_per_s``:
    SB3's ``num_timesteps`` / ``model.learn`` wall time (its ``policy.json``);
    ``ratio_native_vs_sb3`` their ratio. Both round the budget up to whole rollouts (``agent_steps``
    says how many each ran). ``*_steady_agent_steps_per_s`` and ``ratio_steady``: the same after
    the first rollout of each (SB3 logs whole seconds, so its figure is coarse on short budgets).
    ``load_avg``: the 1-minute load average before and after (other work
    on the machine makes both figures noisy).
    """
    import json
    import tempfile

    from ..envs import info_for

    info = info_for(task)
    steps = (TRAIN_BUDGET_QUICK if quick else TRAIN_BUDGET) if steps is None else steps
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps: must be a positive integer (agent-steps), got {steps!r}")
    root = _train_scripts()
    load0 = os.getloadavg()[0]
    never = str(10 * steps + 1)
    with tempfile.TemporaryDirectory(prefix="dgenv-bench-train-") as tmp:
        tmp = Path(tmp)
        nat_wall = _run_trainer(root, "train.ppo_batched", [
            "--env", info.name, "--algo", algo, "--steps", str(steps), "--seed", str(seed), "--hidden", str(hidden),
            "--eval-every", never, "--eval-n", "1", "--torch-threads", "1", "--quiet", "--out", str(tmp / "native")])
        nat = json.loads((tmp / "native" / "policy.json").read_text())
        cfg = tmp / "sb3.json"
        cfg.write_text(json.dumps({"ppo": {"policy_kwargs": {"net_arch": [hidden, hidden]}}}))
        sb3_wall = _run_trainer(root, "train.ppo_shared", [
            "--env", info.name, "--steps", str(steps), "--seed", str(seed), "--eval-every", never, "--eval-n", "1",
            "--checkpoint-every", never, "--torch-threads", "1", "--quiet", "--config", str(cfg),
            "--out", str(tmp / "sb3")])
        sb3 = json.loads((tmp / "sb3" / "policy.json").read_text())
        nat_steady = _steady_rate(tmp / "native" / "progress.csv", "agent_steps", "train_s")
        sb3_steady = _steady_rate(tmp / "sb3" / "progress.csv", "time/total_timesteps", "time/time_elapsed")
    sb3_rate = sb3["num_timesteps"] / sb3["train_wall_s"]
    native_rate = float(nat["agent_steps_per_s"])
    return {"task": info.name, "budget_agent_steps": steps, "hidden": [hidden, hidden], "seed": seed,
            "native": {"script": "train/ppo_batched.py", "algo": algo, "agent_steps": nat["agent_steps"],
                       "train_s": nat["train_s"], "process_wall_s": round(nat_wall, 2),
                       "num_envs": nat["options"]["num_envs"], "num_steps": nat["options"]["num_steps"]},
            "sb3": {"script": "train/ppo_shared.py", "agent_steps": sb3["num_timesteps"],
                    "train_s": sb3["train_wall_s"], "process_wall_s": round(sb3_wall, 2), "n_envs": sb3["n_envs"],
                    "ppo": sb3["ppo"]},
            "native_agent_steps_per_s": round(native_rate, 1), "sb3_agent_steps_per_s": round(sb3_rate, 1),
            "ratio_native_vs_sb3": round(native_rate / sb3_rate, 2),
            "native_steady_agent_steps_per_s": nat_steady, "sb3_steady_agent_steps_per_s": sb3_steady,
            "ratio_steady": round(nat_steady / sb3_steady, 2) if nat_steady and sb3_steady else None,
            "load_avg": [round(load0, 2), round(os.getloadavg()[0], 2)],
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "machine": machine()}
