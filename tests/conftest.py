import os

import jax

# the command line's compilation cache stays out of the tests (its own test sets it)
os.environ.setdefault("JAXROD_CACHE_DIR", "off")

# float64 for accuracy: enabled here, at the application edge, never inside the library.
jax.config.update("jax_enable_x64", True)
# as diffrax's tests do: an implicit broadcast between arrays of different ranks is a bug
jax.config.update("jax_numpy_rank_promotion", "raise")


import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compiled programs after each test module: a long run compiles thousands, and each
    holds memory mappings (the kernel allows 65530 per process; beyond, XLA's compiler crashes)."""
    yield
    jax.clear_caches()


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (`--dist loadgroup`), each test module runs in one worker (its module
    fixtures computed once), unless a test names another module's group to share its fixtures."""
    for item in items:
        if not any(m.name == "xdist_group" for m in item.iter_markers()):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
