"""Joint loads measured in real pitchers, each once, with its source: what the model's loads are read beside.

Inverse dynamics of motion-captured pitches, whole body, reported as peaks
over the pitch and in the components of ``pitchjax.loads`` (named the same).
The model is an arm on a fixed trunk driven by the paper's MTGs, so its loads
are compared with these, not fitted to them (``docs/loads.md``).
"""

from typing import NamedTuple


class Measured(NamedTuple):
  """A published mean peak of one load component (N or N m), and when in the pitch it came."""

  component: str
  value: float
  phase: str
  source: str


_FLEISIG = "Fleisig et al. 1995, Am J Sports Med 23:233, 26 adult pitchers (abstract; means, no spread given)"
_KAIZU = "Kaizu et al. 2018, J Phys Ther Sci 30:223, 19 amateur pitchers (means)"

MEASURED = (
  Measured("elbow_varus", 64.0, "shortly before maximum external rotation", _FLEISIG),
  Measured("shoulder_internal_rotation", 67.0, "shortly before maximum external rotation", _FLEISIG),
  Measured("shoulder_proximal_force", 1090.0, "shortly after release (compressive)", _FLEISIG),
  Measured("shoulder_anterior_force", 380.0, "arm cocking", _FLEISIG),
  Measured("shoulder_horizontal_adduction", -97.0, "after release (horizontal abduction)", _FLEISIG),
  Measured("elbow_proximal_force", 900.0, "after release (compressive, 800-1000 N)", _FLEISIG),
  Measured("elbow_varus", 26.0, "peak", _KAIZU),
  Measured("shoulder_internal_rotation", 31.0, "peak", _KAIZU),
)


def for_component(name: str) -> list[Measured]:
  """The published values of one component (``pitchjax.loads.NAMES``), in ``MEASURED``'s order."""
  return [m for m in MEASURED if m.component == name]
