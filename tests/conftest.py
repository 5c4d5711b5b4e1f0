import os
import shutil
import tempfile
from pathlib import Path

import pytest

from helpers import PAPER


@pytest.fixture(scope="session")
def paper_path() -> Path:
    return PAPER


@pytest.fixture(scope="session")
def paper():
    from vibrobowl import config

    return config.load(PAPER)


def pytest_configure(config):
    """Kernels compiled "fast" (vibrobowl.kernels.runtime.compile_mode: without Taichi's own
    IR passes, half the compile time), here and in the runs the tests start, unless the
    environment says otherwise; tests/test_compile_modes.py shows that a run gives the same
    results either way.

    The part-template cache (vibrobowl.geometry.template_cache) in a folder of this test
    process's own, shared with the runs it starts, removed at the end: the tests neither
    read nor fill the user's cache."""
    os.environ.setdefault("VIBROBOWL_COMPILE", "fast")
    if "VIBROBOWL_TEST_CACHE" not in os.environ:
        os.environ["VIBROBOWL_TEST_CACHE"] = tempfile.mkdtemp(prefix="vibrobowl-cache-")
        os.environ["VIBROBOWL_CACHE"] = os.environ["VIBROBOWL_TEST_CACHE"]
        config._vibrobowl_cache = os.environ["VIBROBOWL_TEST_CACHE"]


def pytest_unconfigure(config):
    folder = getattr(config, "_vibrobowl_cache", None)
    if folder:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(autouse=True, scope="module")
def _a_new_taichi_program_for_each_file():
    """The file's first ``runtime.init`` starts Taichi anew, even with the settings of the
    last. Taichi's offline cache keys a kernel by the ids of the fields it reads, counted
    from the program's start (taichi/analysis/gen_offline_cache_key.cpp emits each SNode's
    id): a model made after other files' fields would miss the cache on disk that the same
    model made first would hit. So a file's kernels are found on disk whichever files ran
    before it in the worker (the suite's second run on a machine). The pool loses little:
    of the suite's 87 new models, 6 had a key that an earlier file of their process had
    made (benchmarks/HISTORY.md, issue 23's eighteenth part)."""
    from vibrobowl.kernels import runtime

    runtime.restart_at_next_init()
    yield


@pytest.fixture(autouse=True)
def _reuse_the_tests_taichi_objects():
    """What a test makes of the DEM (models, states, engines' workspaces, machines) goes back
    to the pool when it ends (vibrobowl.dem.pool): the next test of the same shape compiles
    no kernel. What fixtures of a wider scope made (before this one) is kept as it is."""
    from vibrobowl.dem import pool

    with pool.scope():
        yield
