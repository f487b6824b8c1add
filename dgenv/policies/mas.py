"""The benchmark's ``mas`` policy: an adapter of the dissertation's reference multi-agent system
(:class:`dgenv.agents_reference.MASPolicy`: one local control agent per DG with the case's shipped
classifiers and controller database) to the :class:`~dgenv.policies.base.Policy` protocol.
The agents themselves live in ``agents_reference``; here the global agent learns nothing between
episodes."""

from __future__ import annotations


class MAS:
    """The reference multi-agent system (``agents_reference``) of ``case`` without between-episode
    learning, in :func:`dgenv.agents_reference.mas_env`'s environment (``mode`` ``"mas"``); the
    :class:`~dgenv.agents_reference.MASPolicy` is built at the first episode of an environment (its
    ``modern`` classifiers of each DG, :func:`dgenv.baselines.classifier.load_shipped`) and reset
    with the episode's scenario at every ``start``. ``ValueError`` for a case without a shipped
    controller database."""

    mode = "mas"
    env_options = {}

    def __init__(self, case: str):
        from dgenv.agents_reference.mas import SHIPPED_DB

        if case not in SHIPPED_DB:
            raise ValueError(f"policies: 'mas' needs a shipped controller database; case {case!r} has none "
                             f"(have {sorted(SHIPPED_DB)})")
        self.case = case
        self.policy = None

    def start(self, env, infos, index: int) -> None:
        from dgenv.agents_reference import MASPolicy, shipped_database

        from ..baselines.classifier import load_shipped

        if self.policy is None or self.policy.env is not env:
            self.policy = MASPolicy(env, shipped_database(self.case),
                                    {g: load_shipped(self.case, g, "modern") for g in env.possible_agents})
        self.policy.reset(infos[env.possible_agents[0]]["scenario"])

    def __call__(self, obs, infos) -> dict:
        return self.policy(obs, infos)

