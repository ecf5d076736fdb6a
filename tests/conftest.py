"""Test-wide settings: CPU only, quick XLA compilation, a persistent JAX compilation cache (one
per user), fixed seeds, and which test files share one process under pytest-xdist."""

import os
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# The suite's programs are small and run briefly: most of its time is XLA compiling them. Without
# LLVM's backend optimisations a cold run's CPU time for the POSHS tests fell from 100 s to 67 s;
# results are the same IEEE arithmetic (no fast-math), only the machine code is less tuned.
os.environ["XLA_FLAGS"] = " ".join(
    filter(None, (os.environ.get("XLA_FLAGS"), "--xla_backend_optimization_level=0"))
)

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from bayes_home.compilation_cache import use_for_jax  # noqa: E402

# One cache per user, shared by every clone (bayes_home.compilation_cache): a fresh clone then
# compiles only the programs its code changed. Pruned once per run, before the workers start.
use_for_jax(prune_first=os.environ.get("PYTEST_XDIST_WORKER") is None)
# Every program is kept, the many small ones too (single operations evaluated outside jit): on a
# fresh clone of d1c2e51 with the user's cache warm, pytest took 5 min 08 s keeping every program
# against 6 min 04 s keeping those of 0.5 s or more; cold, 10 min 30 s against 10 min 41 s.
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)

TEST_DATA = Path(__file__).resolve().parent / "data"

# Files whose expensive fixtures compile the same programs (or build the same session fixture):
# with ``pytest -n N --dist loadfile`` (``make test``) each group runs in one process, one file
# after the other, so the later files reuse the first one's compilations instead of compiling
# them at the same time in another process. (The two NUTS files are not grouped: their fits differ
# and compile apart anyway — together they made one worker's queue 5 minutes long.)
SHARED_COMPILATION = {
    "tests/bayes_home/cli/test_reproduce.py": "the tiny Experiment A run",
    "tests/experiments/test_exp_a.py": "the tiny Experiment A run",
    "tests/experiments/test_report.py": "the tiny Experiment A run",
}


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """With ``--dist loadfile``: a work unit per file, but one per ``SHARED_COMPILATION`` group."""
    if config.getoption("dist") != "loadfile":
        return None
    from xdist.scheduler import LoadFileScheduling

    class SharedCompilationScheduling(LoadFileScheduling):
        def _split_scope(self, nodeid: str) -> str:
            path = super()._split_scope(nodeid)
            return SHARED_COMPILATION.get(path, path)

    return SharedCompilationScheduling(config, log)


def pytest_collection_modifyitems(config, items):
    """Checks marked ``slow`` run only when ``-m`` names them (``make test-slow``), so that
    ``-m "not notebook"`` alone still leaves them out; they are reported as deselected."""
    if "slow" in (config.getoption("markexpr") or ""):
        return
    slow = [item for item in items if item.get_closest_marker("slow")]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if not item.get_closest_marker("slow")]


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded NumPy generator, fresh for every test."""
    return np.random.default_rng(20261213)


@pytest.fixture(autouse=True)
def fresh_jax_caches_for_mutation_stats():
    """In ``make mutants``' first pass (mutmut's stats, ``MUTANT_UNDER_TEST=stats``) mutmut records
    which tests call each function, and a jitted function is only called when it is traced: a test
    that reuses an earlier test's compilation would not be recorded, and its mutants never run
    against it. Empty JAX's caches before each test there (and nowhere else)."""
    if os.environ.get("MUTANT_UNDER_TEST") == "stats":
        jax.clear_caches()
