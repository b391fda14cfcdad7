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

# The suite is bound by XLA's compiles (about half its time; tracing another sixth), not by running what it
# compiles. LLVM's optimizations at level 0, without its expensive passes, compile 10-30 % faster (measured: the
# Pinocchio comparison 75 -> 69 s, RNEA's check_grads 44 -> 35 s); the programs are the same HLO (fusion
# included), only their machine code is less optimized, and the numbers agree to round-off. Users' runs keep
# XLA's defaults. JAXTHROW_TEST_XLA_DEFAULTS=1 runs the suite with them.
_FAST_COMPILE = ("--xla_backend_optimization_level=0", "--xla_llvm_disable_expensive_passes=true")
if not os.environ.get("JAXTHROW_TEST_XLA_DEFAULTS"):
    for _flag in _FAST_COMPILE:
        if _flag.split("=")[0] not in os.environ.get("XLA_FLAGS", ""):
            os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_flag}".strip()

import jax  # noqa: E402  (after XLA_FLAGS is set)
import numpy as np  # noqa: E402  (after XLA_FLAGS is set)
import pytest  # noqa: E402  (after XLA_FLAGS is set)

jax.config.update("jax_enable_x64", True)


def pytest_unconfigure(config):
    if _OWN_CACHE:
        shutil.rmtree(os.environ["JAXTHROW_CACHE_DIR"], ignore_errors=True)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
