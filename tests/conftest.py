import os

# Compile the tests' programs with XLA's backend (LLVM) optimisation level 0: the same programs
# (every XLA graph optimisation still runs), less optimised machine code, and less time for the
# suite, which is mostly compilation (875-1024 s in three runs against 1041 s, 2 cores).
# JAXROD_TEST_XLA_OPT=default compiles as users' runs do; another value sets that level. Set
# before JAX starts its CPU backend; child processes (CLI, multi-process tests) inherit it.
_OPT = os.environ.get("JAXROD_TEST_XLA_OPT", "0").strip()
if _OPT != "default" and not (_OPT.isdigit() and int(_OPT) <= 3):
    raise ValueError(f"`JAXROD_TEST_XLA_OPT` must be 'default' or 0-3, got {_OPT!r}.")
if _OPT != "default" and "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + f" --xla_backend_optimization_level={int(_OPT)}"
    ).strip()

import jax  # noqa: E402

# the command line's persistent compilation cache stays out of the tests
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


#: Rough seconds per xdist group on a 2-core machine (from `pytest --durations`), heaviest first:
#: with `--no-loadscope-reorder` (pyproject's addopts) groups are handed to the workers in
#: collection order, so the long ones start first and the two workers finish together
#: (longest-processing-time-first). Unlisted groups count as short.
GROUP_SECONDS = {
    "test_fitting": 230,
    "test_sweep": 170,
    "test_fit_batch": 150,
    "test_spectral": 110,
    "test_fitting_tip": 100,
    "test_gradients": 100,
    "test_batch": 100,
    "test_programs": 85,
    "test_docs": 80,
    "test_stress": 55,
    "test_sweep_two": 50,
    "test_quadrature": 50,
    "test_vmap": 50,
    "test_fuzz": 45,
    "test_expm": 45,
    "test_fitting_stiff": 43,
    "test_modes": 40,
    "test_cli": 40,
    "test_superposition": 35,
    "test_solver": 35,
}


def _group(item) -> str:
    return next(m.args[0] for m in item.iter_markers() if m.name == "xdist_group")


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (`--dist loadgroup`), each test module runs in one worker (its module
    fixtures computed once), unless a test names another module's group to share its fixtures;
    the heaviest groups come first (`GROUP_SECONDS`), each group's tests in their own order."""
    for item in items:
        if not any(m.name == "xdist_group" for m in item.iter_markers()):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
    order = {id(item): i for i, item in enumerate(items)}
    first = {}
    for item in items:
        first.setdefault(_group(item), order[id(item)])
    # within a group, the group's own module first: a guest test (the fit report's browser test)
    # then reuses the module's results before the module switch releases the compiled programs
    items.sort(
        key=lambda it: (
            -GROUP_SECONDS.get(_group(it), 0),
            first[_group(it)],
            it.module.__name__ != _group(it),
            order[id(it)],
        )
    )
