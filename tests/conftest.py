import os
import tempfile

import pytest

# No network here: never let ti.init wait on Taichi's version server.
os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
# The runs of the tests record their rate in a cache of their own, never the user's.
os.environ.setdefault("TAICHI_SHEAR_CACHE", tempfile.mkdtemp(prefix="taichi_shear_cache-"))


@pytest.fixture(scope="session")
def taichi_cpu():
    """One ti.init per pytest process (ti.init resets every field and kernel)."""
    from taichi_shear.model.engine.runtime import init_taichi

    return init_taichi("cpu")


def interrupt_case(monkeypatch, n):
    """Make the runner's n-th case (1-based) raise KeyboardInterrupt, as Ctrl-C would;
    returns the list of cases the runner was given."""
    import taichi_shear.runs.compute as run_module

    real = run_module.run_case
    calls = []

    def run_case(case, **kw):
        calls.append(case)
        if len(calls) == n:
            raise KeyboardInterrupt
        return real(case, **kw)

    monkeypatch.setattr(run_module, "run_case", run_case)
    return calls
