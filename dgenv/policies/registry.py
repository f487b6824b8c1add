"""The policy names of ``dgenv benchmark --policies`` (:func:`parse_policies`, :func:`make_policy`)
and of ``dgenv play --policy`` (:func:`make_play_policy`).

Benchmark policies (``--policies``, comma separated):

=================  ============================================================================
``no-pss``         discrete mode, every agent applies setting 0 ("PSS off", action 1) at every
                   interval (for a fuel cell setting 0 is its slow gains, see
                   :mod:`dgenv.envs.settings`)
``fixed-pss``      discrete mode, action 0 ("keep") at every interval: the case's own controller
                   (``initial_setting`` 1) throughout, no disconnection
``ieee1547-trip``  discrete mode, the case's own controller, and each DG's breaker opened from its
                   own observation by the voltage trip rules of
                   :class:`~dgenv.policies.rules.IEEE1547Trip`
``all-trip``       the case's own controller until the first sample outside IEEE 1547-2018's
                   continuous-operation range, then the DG disconnects
                   (:class:`~dgenv.policies.rules.AllTrip`)
``time-only``      one open-loop schedule by time since the disturbance, tuned on ``train``
                   (:class:`~dgenv.policies.time_only.TimeOnly`, :mod:`dgenv.time_only`;
                   ``time-only:FILE`` for another schedule)
``mas``            the reference multi-agent system (``agents_reference``: local agents with the
                   shipped classifiers and controller database, no global-agent learning between
                   episodes) in its own continuous-mode environment (:func:`dgenv.agents_reference.mas_env`)
                   (:class:`~dgenv.policies.mas.MAS`)
``random``         discrete mode, a uniformly drawn legal action per agent and interval (the
                   action mask), seeded per episode from ``seed`` and the episode's index
                   (:class:`~dgenv.policies.rules.RandomLegal`)
``ppo:PATH``       a Stable-Baselines3 model (``model.zip``, :func:`dgenv.policies.learned.sb3.load`)
                   trained by ``train/ppo_shared.py`` (one policy applied to every agent's
                   observation) or ``train/ppo_central.py`` / ``train/sac_continuous.py`` (one
                   policy on the global state); deterministic actions; its ``policy.json``
                   sidecar, when present, gives its kind and action mode, and the options of
                   :data:`~dgenv.policies.learned.POLICY_ENV_OPTIONS` it was trained with; its
                   recorded task (``env``, ``case``) and other options must be the benchmark's
                   (``ValueError`` otherwise, :func:`~dgenv.policies.learned.check_task`); a model
                   without one runs unchecked, noted in the report
``native:PATH``    a native PPO checkpoint of ``train/ppo_batched.py`` (:mod:`dgenv.policies.learned.native`)
``maskable:PATH``  an sb3-contrib MaskablePPO model of ``train/ppo_maskable.py``
                   (:mod:`dgenv.policies.learned.maskable`)
``rllib:DIR``      an RLlib checkpoint of ``train/rllib.py`` (:mod:`dgenv.policies.learned.rllib`)
=================  ============================================================================

``dgenv play`` policies (``--policy``; :mod:`dgenv.policies.play`): ``keep``, ``random`` (the
action spaces sampled, seeded), ``setting:K`` and ``MODULE:CALLABLE``.
"""

from __future__ import annotations

import importlib

BUILTIN_POLICIES = ("no-pss", "fixed-pss", "ieee1547-trip", "all-trip", "time-only", "mas", "random")
TIME_ONLY_PREFIX = "time-only:"
LEARNED_PREFIX = "ppo:"
LEARNED_LOADERS = {
    "ppo:": "dgenv.policies.learned.sb3:load",
    "native:": "dgenv.policies.learned.native:load",
    "maskable:": "dgenv.policies.learned.maskable:load",
    "rllib:": "dgenv.policies.learned.rllib:load",
}
"""``--policies`` prefix of a learned policy -> ``module:function`` that loads it. The function takes
``(path, name, env_name)`` (the file or checkpoint after the prefix, the whole entry, the task) and
returns a :class:`~dgenv.policies.base.Policy` with ``name``, ``recorded_options`` and ``note``
(:mod:`dgenv.policies.learned`); a bad file, or one recorded for another task, is a
``ValueError`` naming it."""
LEARNED_HELP = "ppo:PATH, native:PATH, maskable:PATH, rllib:CHECKPOINT"
PLAY_POLICIES = "keep, random, setting:K or MODULE:CALLABLE"


def parse_policies(spec) -> list:
    """The policy names of ``spec`` (a comma-separated string or a list); ``ValueError`` names
    an unknown one or a ``ppo:`` entry without a path."""
    names = [p.strip() for p in (spec.split(",") if isinstance(spec, str) else list(spec))]
    names = [p for p in names if p]
    if not names:
        raise ValueError("policies: at least one policy is needed")
    for p in names:
        prefix = learned_prefix(p)
        if prefix:
            if not p[len(prefix):]:
                raise ValueError(f"policies: {p!r} needs a model path, e.g. {prefix}out/run/model")
        elif p.startswith(TIME_ONLY_PREFIX):
            if not p[len(TIME_ONLY_PREFIX):]:
                raise ValueError(f"policies: {p!r} needs a schedule file, e.g. time-only:schedule.json")
        elif p not in BUILTIN_POLICIES:
            raise ValueError(f"policies: unknown policy {p!r}; known: {', '.join(BUILTIN_POLICIES)}, {LEARNED_HELP}")
    if len(set(names)) != len(names):
        raise ValueError(f"policies: {names} names a policy twice")
    return names


def make_policy(name: str, env_name: str, seed: int = 0):
    """The :class:`~dgenv.policies.base.Policy` of one ``--policies`` entry (module docstring) for
    task ``env_name`` (a case, module name or Gymnasium id); ``seed`` seeds ``random``.
    ``ValueError`` names an unknown policy, a bad schedule or model file, or a model of another
    task."""
    from ..envs import info_for

    info = info_for(env_name)
    case = info.case
    if name == "no-pss":
        from .rules import Constant

        return Constant(1)
    if name == "fixed-pss":
        from .rules import Constant

        return Constant(0)
    if name == "ieee1547-trip":
        from .rules import IEEE1547Trip

        return IEEE1547Trip()
    if name == "all-trip":
        from .rules import AllTrip

        return AllTrip()
    if name == "time-only" or name.startswith(TIME_ONLY_PREFIX):
        from ..time_only import load_schedule, shipped_path
        from .time_only import TimeOnly

        path = shipped_path(env_name) if name == "time-only" else name[len(TIME_ONLY_PREFIX):]
        return TimeOnly(load_schedule(path, case, info.version))
    if name == "random":
        from .rules import RandomLegal

        return RandomLegal(seed)
    if name == "mas":
        from .mas import MAS

        return MAS(case)
    if learned_prefix(name):
        return load_learned_any(name, env_name)
    raise ValueError(f"policies: unknown policy {name!r}; known: {', '.join(BUILTIN_POLICIES)}, {LEARNED_HELP}")


def learned_prefix(name: str):
    """The :data:`LEARNED_LOADERS` prefix ``name`` starts with, or None."""
    return next((p for p in LEARNED_LOADERS if name.startswith(p)), None)


def load_learned_any(name: str, env_name: str = None):
    """The policy of a learned ``--policies`` entry (``PREFIX:PATH``) through its
    :data:`LEARNED_LOADERS` function; ``ValueError`` when that loader's optional packages are
    missing (the message names the extra to install)."""
    prefix = learned_prefix(name)
    module, func = LEARNED_LOADERS[prefix].split(":")
    try:
        loader = getattr(importlib.import_module(module), func)
    except ImportError as exc:
        raise ValueError(f"policies: {name}: the {prefix[:-1]} loader needs a package that is not installed "
                         f"({exc}); pip install 'dgenv[marl]'") from None
    return loader(name[len(prefix):], name, env_name)


def make_play_policy(name: str, seed: int = 0):
    """The :class:`~dgenv.policies.base.Policy` of ``dgenv play --policy NAME``: ``keep``,
    ``random`` (seeded with ``seed``), ``setting:K`` or ``MODULE:CALLABLE`` (a function
    ``f(env, obs, infos) -> {agent: action}``, imported here). ``ValueError`` names a function
    that cannot be imported or an unknown name; ``setting:K``'s ``K`` is checked against the
    environment at ``start``."""
    from .play import Imported, Keep, SampledRandom, SettingOnce

    if name == "keep":
        return Keep()
    if name == "random":
        return SampledRandom(seed)
    if name.startswith("setting:"):
        return SettingOnce(name)
    if ":" in name:
        mod, _, fn = name.partition(":")
        try:
            f = getattr(importlib.import_module(mod), fn)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"--policy {name}: cannot import {fn!r} from {mod!r} ({exc})") from None
        return Imported(f)
    raise ValueError(f"--policy {name!r}: expected {PLAY_POLICIES}")
