import os

# The suite compiles far more than it runs (benchmarks/results/test_compiles.md): without LLVM's optimizations
# XLA's CPU backend compiles it in about 30 % less CPU time (docs/speed.md, "The test suite").  Set before JAX
# starts; the tests' subprocesses inherit it.  Results agree to round-off: the suite's tolerances hold either way.
os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_backend_optimization_level=0".strip()

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import pitchjax  # noqa: E402


@pytest.fixture
def x64():
  """Runs a test with float64 enabled."""
  with jax.enable_x64(True):
    yield


@pytest.fixture(scope="session")
def arm():
  """The packaged model with the default precision."""
  return pitchjax.load_model()


@pytest.fixture(scope="session")
def paper_x():
  """Table IV's timings as a (14,) array (s)."""
  return np.asarray(pitchjax.timings.as_array(pitchjax.paper_timings()))


@pytest.fixture(scope="session")
def random_x():
  """Three random valid timing vectors, (3, 14) (s)."""
  return pitchjax.timings.random_valid(1, 3)


def pytest_collection_modifyitems(config, items):
  """Marks ``float64`` the tests that enable float64 themselves: a run with x64 on everywhere need not repeat them."""
  for item in items:
    if "x64" in getattr(item, "fixturenames", ()):
      item.add_marker(pytest.mark.float64)
