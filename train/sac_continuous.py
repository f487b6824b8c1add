"""SAC on the centralised Gymnasium view in the continuous action mode.

``gym.make("dgenv/IEEE37-3MT-v0", action_mode="continuous")`` is supported by the centralised
env: the action is a Box ``(-1, 1)`` of every agent's scaled controller parameters and breaker
channel concatenated (IEEEST: ``Ks``, ``gamma``, ``sigma``, breaker; ``docs/environments.md``,
"Continuous mode"), the observation the global state. Same conventions as
:mod:`train.ppo_central` (arguments, ``--config`` with an ``algo`` object of SAC keyword
arguments, ``progress.csv``, ``eval.csv`` on the ``val`` set, checkpoints, ``model.zip``,
``policy.json`` with ``algo: SAC``, ``kind: centralised``, ``action_mode: continuous``).

    python -m train.sac_continuous --env ieee37_3mt_v0 --steps 50000 --seed 0 --n-envs 1 --out runs/sac

Every interval the policy writes all parameters (``Ks``, ``gamma``, ``sigma``) of every PSS; a
breaker channel above 0.5 opens the breaker, so a fresh policy (actions spread over [-1, 1])
disconnects DGs often in its first episodes.
"""

from __future__ import annotations

from train.common import DEFAULTS
from train.ppo_central import train_central

SAC_DEFAULTS = {"learning_rate": 3e-4, "buffer_size": 100_000, "learning_starts": 1000, "batch_size": 256,
                "tau": 0.005, "gamma": 0.99, "train_freq": 1, "gradient_steps": 1}
RUN_DEFAULTS = {**DEFAULTS, "steps": 50_000, "n_envs": 1, "eval_every": 10_000}


def main(argv=None) -> dict:
    """Train SAC (continuous actions); returns the ``policy.json`` content."""
    return train_central("SAC", "train.sac_continuous", argv, "continuous", SAC_DEFAULTS, RUN_DEFAULTS)


if __name__ == "__main__":
    main()
