"""Every task module ``dgenv.envs.<case>_v<N>`` is one call of :func:`task_module`: the case, the
task version and the name of its environment class give the module's documentation (built by
:func:`dgenv.envs.task_docs.task_doc` from the options table and the case's profile), the class,
``metadata`` and the PettingZoo constructors ``parallel_env``, ``raw_env`` and ``env``."""

from __future__ import annotations

from .defaults import ENVS, ENVS_V1
from .dg_parallel import DGParallelEnv, make_aec
from .task_docs import task_doc


def task_module(case: str, class_name: str, version: int = 0) -> dict:
    """The public names of the task module of ``case`` at ``version`` (0 or 1): ``__doc__``,
    ``INFO``, the environment class ``class_name`` (a subclass of :class:`DGParallelEnv`, or of
    :class:`~dgenv.envs.v1.DGParallelEnvV1` for v1), ``metadata``, ``parallel_env``, ``raw_env``
    and ``env``. The module puts them in its globals, so the class pickles by its name there."""
    if version == 0:
        info, base = ENVS[case], DGParallelEnv
    elif version == 1:
        from .v1 import DGParallelEnvV1

        info, base = ENVS_V1[case], DGParallelEnvV1
    else:
        raise ValueError(f"version: tasks have versions 0 and 1, got {version!r}")
    doc = task_doc(case, version)
    cls = type(class_name, (base,), {
        "__doc__": doc,
        "CASE": case, "metadata": {**base.metadata, "name": info.name},
        "__module__": f"{__package__}.{info.name}", "__qualname__": class_name})

    def parallel_env(**kwargs):
        return cls(**kwargs)

    parallel_env.__doc__ = f"The parallel environment of ``{info.name}`` (keyword options: ## Arguments).\n\n{doc}"

    def raw_env(**kwargs):
        """The AEC environment without wrappers (PettingZoo's parallel_to_aec of :func:`parallel_env`)."""
        return make_aec(parallel_env(**kwargs), wrap=False)

    def env(**kwargs):
        """The AEC environment: PettingZoo's parallel_to_aec of :func:`parallel_env`, order enforced."""
        return make_aec(parallel_env(**kwargs))

    return {"__doc__": doc, "INFO": info, class_name: cls, "metadata": cls.metadata,
            "parallel_env": parallel_env, "raw_env": raw_env, "env": env}
