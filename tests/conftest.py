import os

# The suite checks compiled code: a process with no finished compile for this source compiles in
# place (as after ``dgenv warmup``) instead of running uncompiled while a background process
# compiles (``dgenv.sim.tiers``). tests/test_tiers.py sets the other modes where it tests them.
os.environ.setdefault("DGENV_JIT", "inline")

import pytest  # noqa: E402

from dgenv.cases import load_case  # noqa: E402


@pytest.fixture(scope="session")
def cases():
    """Shipped cases, loaded once."""
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = load_case(name)
        return cache[name]

    return get
