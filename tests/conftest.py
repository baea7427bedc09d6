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
  t = np.sort(np.random.default_rng(1).uniform(0, 0.06, (3, 2, 7)), axis=1)
  return np.concatenate([t[:, 0], t[:, 1]], axis=-1)
