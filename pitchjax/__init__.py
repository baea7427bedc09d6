"""pitchjax: predictive simulation of a baseball pitch in JAX and MuJoCo MJX."""

from pitchjax.model import JOINTS, MTGS, Model, load_model
from pitchjax.sim import Trajectory, simulate
from pitchjax.timings import Timings, paper_timings

__version__ = "0.1.0"

__all__ = [
  "JOINTS",
  "MTGS",
  "Model",
  "Timings",
  "Trajectory",
  "load_model",
  "paper_timings",
  "simulate",
]
