"""pitchjax: predictive simulation of a baseball pitch in JAX and MuJoCo MJX."""

from pitchjax import devices

devices.configure_host_devices()

# The rest of the package comes after: its imports may start JAX.
from pitchjax.model import MODELS, Model, load_model
from pitchjax.sim import Trajectory, simulate
from pitchjax.solve import optimize
from pitchjax.timings import Timings, paper_timings

__version__ = "0.1.0"

__all__ = [
  "MODELS",
  "Model",
  "Timings",
  "Trajectory",
  "load_model",
  "optimize",
  "paper_timings",
  "simulate",
]
