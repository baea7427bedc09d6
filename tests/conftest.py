import socket

import jax
import numpy as np
import pytest

import pitchjax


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


@pytest.fixture
def free_port() -> int:
  """A port of this machine nothing listens on: a multi-process runtime's coordinator."""
  with socket.socket() as s:
    s.bind(("localhost", 0))
    return s.getsockname()[1]


def pytest_collection_modifyitems(config, items):
  """Marks ``float64`` the tests that enable float64 themselves: a run with x64 on everywhere need not repeat them."""
  for item in items:
    if "x64" in getattr(item, "fixturenames", ()):
      item.add_marker(pytest.mark.float64)
