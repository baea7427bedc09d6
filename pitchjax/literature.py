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


class Target(NamedTuple):
  """A published mean (and SD, None where none is given) of one quantity of the pitch, what the upper-body model
  is validated against (``pitchjax.validation``; docs/upper-body.md, section 6, marks how each was read)."""

  quantity: str
  mean: float
  sd: float | None
  unit: str
  source: str


_DOWLING = "Dowling et al. 2022, Orthop J Sports Med 10(11), 157 professionals (closed-pelvis group)"
_FLEISIG_1999 = "Fleisig et al. 1999, J Biomech 32:1371, 60 professionals (as transcribed)"
_KAGEYAMA_2015 = "Kageyama et al. 2015, J Sports Sci Med 14:246, 30 collegians (Table 3)"
_MARSH = "Marsh et al. 2018, PeerJ 6:e6003, 17 college and professional pitchers (pre)"
# Its trunk tilt at release is -33.4 deg in its convention, read as toward the glove side (docs/upper-body.md 8.11).
_MANZI = "Manzi, Dowling et al. 2021, J Orthop 27:28, 338 professionals (high consistency)"
# The midpoints of its ranges (pelvis 25-39 %, upper torso 51-52 %, elbow extension 90-95 %), as transcribed.
_SEROYER = "Seroyer et al. 2010, Sports Health 2:135 (review; timing as a fraction of foot contact to release)"

PITCHERS = (
  Target("ball_speed", 38.4, 2.1, "m/s", _DOWLING),
  Target("ball_speed", 35.2, 1.9, "m/s", "Kageyama et al. 2015, J Sports Sci Med 14:246, 30 collegians"),
  Target("peak_pelvis_angular_velocity", 620.0, 80.0, "deg/s", _FLEISIG_1999),
  Target("peak_pelvis_angular_velocity", 714.0, 71.2, "deg/s", _KAGEYAMA_2015),
  Target("peak_thorax_angular_velocity", 1200.0, 80.0, "deg/s", _FLEISIG_1999),
  Target("peak_thorax_angular_velocity", 1273.0, 141.9, "deg/s", _KAGEYAMA_2015),
  Target("peak_elbow_extension_velocity", 4595.0, None, "deg/s", "Pappas et al. 1985, 15 MLB pitchers (mean)"),
  Target("peak_shoulder_internal_rotation_velocity", 4527.0, 470.0, "deg/s", _MARSH),
  Target("max_external_rotation", 175.0, 11.0, "deg", _FLEISIG_1999),
  Target("shoulder_abduction_at_release", 96.0, 7.6, "deg", _MARSH),
  Target("trunk_forward_tilt_at_release", 33.0, 9.0, "deg", _FLEISIG_1999),
  Target("trunk_lateral_tilt_at_release", 33.4, 9.1, "deg", _MANZI),
  Target("time_of_peak_pelvis", 0.32, None, "of FC-BR", _SEROYER),
  Target("time_of_peak_thorax", 0.515, None, "of FC-BR", _SEROYER),
  Target("time_of_max_external_rotation", 0.81, None, "of FC-BR", _SEROYER),
  Target("time_of_peak_elbow_extension_velocity", 0.925, None, "of FC-BR", _SEROYER),
  Target("elbow_varus", 87.8, 14.7, "N m", _DOWLING),
  Target("shoulder_proximal_force", 1090.0, None, "N", _FLEISIG),
)
