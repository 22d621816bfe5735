import importlib.util
import os
import pathlib

# OpenBLAS threads fight XLA's on a small machine: LAPACK calls (Cholesky, QR, SVD) ran up
# to ~300x slower under load with the default thread count. Set before numpy loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# The CLI's persistent compilation cache stays off in-process: tests must not write to
# the user's cache or depend on it (test_cli checks the cache in a subprocess).
os.environ["LOCOJAX_NO_CACHE"] = "1"
# XLA's CPU runtime can deadlock when two vmapped LAPACK kernels (QR, SVD, eig) run at
# once: each splits its batch over the 2-thread intra-op pool and waits for the other's
# queued work (gdb: both tf_XLAEigen threads in jax::ParallelBatchMap). A stress loop of
# vmapped stable_lstsq calls hung within 1-5 minutes without this flag and ran 7 minutes
# clean with it. Read when the backend starts, so it must be set before the first op.
if "xla_cpu_multi_thread_eigen" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()

import jax
import jaxtyping
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_numpy_dtype_promotion", "strict")

REPO = pathlib.Path(__file__).resolve().parents[1]


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "user_input: a bad-input test; it runs without the jaxtyping/beartype hook, so it sees "
        "locojax's own errors, the ones a user (who runs without the hook) gets",
    )


@pytest.fixture(autouse=True)
def _user_input_unchecked(request):
    """The suite runs with jaxtyping's import hook (pyproject's addopts): annotations are
    checked on every call. Tests marked ``user_input`` switch the checks off for their
    duration, to test locojax's own validation of bad input."""
    if request.node.get_closest_marker("user_input") is None:
        yield
        return
    before = jaxtyping.config.jaxtyping_disable
    jaxtyping.config.update("jaxtyping_disable", True)
    try:
        yield
    finally:
        jaxtyping.config.update("jaxtyping_disable", before)


def cmu_data_dir() -> pathlib.Path | None:
    """The CMU walking data: $LOCOJAX_CMU_DATA, else ../shared/data/cmu beside the repo."""
    explicit = os.environ.get("LOCOJAX_CMU_DATA")
    path = pathlib.Path(explicit) if explicit else REPO.parent / "shared" / "data" / "cmu"
    return path if path.is_dir() else None


@pytest.fixture(scope="session")
def cmu_dir() -> pathlib.Path:
    path = cmu_data_dir()
    if path is None:
        msg = "CMU data not found: set LOCOJAX_CMU_DATA or place it at ../shared/data/cmu"
        if os.environ.get("CI") == "true":
            pytest.fail(msg + " (CI=true: the data must be present)")
        pytest.skip(msg)
    return path


@pytest.fixture(scope="session")
def walkcheck(cmu_dir):
    """The independent gait checker ../shared/tools/walkcheck.py (numpy only, its own BVH
    reader and forward kinematics), imported as a module."""
    path = pathlib.Path(os.environ.get("LOCOJAX_WALKCHECK", cmu_dir.parent.parent / "tools" / "walkcheck.py"))
    if not path.is_file():
        msg = f"reference checker {path} not found: set LOCOJAX_WALKCHECK"
        if os.environ.get("CI") == "true":
            pytest.fail(msg + " (CI=true: it must be present)")
        pytest.skip(msg)
    spec = importlib.util.spec_from_file_location("walkcheck", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_code():
    """Drop JAX's compiled executables after each test module.

    Every XLA CPU executable holds memory mappings; a long test process that compiles
    thousands of shapes can exhaust the kernel's map limit (LLVM then fails with
    "Unable to allocate section memory"). Modules rarely share shapes, so little is lost.
    """
    yield
    jax.clear_caches()
