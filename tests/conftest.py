import os

import pytest

# No network here: never let ti.init wait on Taichi's version server.
os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")


@pytest.fixture(scope="session")
def taichi_cpu():
    """One ti.init per test session (ti.init resets every field and kernel)."""
    from taichi_shear.runtime import init_taichi

    return init_taichi("cpu")
