import os
import shutil
import tempfile

# The tests never write to the user's compilation cache (jaxthrow._cache). One run of the suite shares a fresh
# cache of its own across its workers (pytest-xdist) and the command-line subprocesses the tests start: a
# program one test compiled (the pipeline on the bundled pitches, say) is read by the next, not compiled again.
# The folder is removed when the run ends. JAXTHROW_CACHE_DIR=DIR (or off) overrides.
_OWN_CACHE = "PYTEST_XDIST_WORKER" not in os.environ and "JAXTHROW_CACHE_DIR" not in os.environ
if _OWN_CACHE:
    os.environ["JAXTHROW_CACHE_DIR"] = tempfile.mkdtemp(prefix="jaxthrow-tests-")

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)


def pytest_unconfigure(config):
    if _OWN_CACHE:
        shutil.rmtree(os.environ["JAXTHROW_CACHE_DIR"], ignore_errors=True)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
