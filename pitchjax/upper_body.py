"""The upper-body model's numbers (issue 33), each once, with its source: what ``paper.py`` is for the paper's arm.

Every value is derived, with its source and how it was checked (marked P, S,
U or E), in ``docs/upper-body.md``; the section of that page is given with
each block below.  Segment masses, lengths and inertias (de Leva 1996) live in
``assets/upper_body.xml``, where MuJoCo reads them.  The MTG law and its shape
constants (r, T_r, S, c1, the activation time constants) are the paper's,
``pitchjax.paper`` (docs/upper-body.md, 3.1): with one law, a difference in ball
speed between the two models is the body's.

No number here was chosen to reach a ball speed.  Angles are in degrees, as the
sources give them, converted once where they are used (``pitchjax.model``).
"""

from pitchjax import paper

# docs/upper-body.md, 1.1-1.2: the ten hinges, in the MJCF's (qpos) order.
JOINTS = (
  "pelvis_rotation",
  "lumbar_flexion",
  "lumbar_lateral",
  "lumbar_rotation",
  "shoulder_horizontal",
  "shoulder_abduction",
  "shoulder_rotation",
  "elbow",
  "forearm_rotation",
  "wrist",
)

# docs/upper-body.md, 1.2: each joint's positive direction, as plots label it.
POSITIVE = ("OPEN", "FLX", "LAT (glove)", "ROT (plate)", "H.FLX", "ABD", "ER", "E.FLX", "PRO", "W.EXT")

# docs/upper-body.md, 3.2: the twenty MTGs, proximal first, each with its joint, its sign there and its maximum
# isometric torque (N m) at the reference athlete (73 kg): the pelvis's the paper's trunk MTG reassigned (paper
# II.B, 450 N m); the lumbar flexors and extensors RBDL's GymnastWholeBody (LumbarFlexion 211.65 N m, extensors
# 1.3 x that) scaled by 73 / 69.6; lumbar lateral flexion and axial rotation estimates (E: equal to the flexors,
# half of them; Kumar et al. 1995 is the source to read); shoulder abduction and adduction Harbo et al. 2012's men's
# regressions (S); the rest RBDL's set scaled by 73 / 69.6 (P, the code at d2ca037).
MTGS = (
  ("PEL_OPEN", "pelvis_rotation", 1.0, 450.0),
  ("PEL_CLOSE", "pelvis_rotation", -1.0, 450.0),
  ("TR_FLX", "lumbar_flexion", 1.0, 222.0),
  ("TR_EXT", "lumbar_flexion", -1.0, 288.6),
  ("TR_LAT_G", "lumbar_lateral", 1.0, 222.0),
  ("TR_LAT_T", "lumbar_lateral", -1.0, 222.0),
  ("TR_ROT_OPEN", "lumbar_rotation", 1.0, 111.0),
  ("TR_ROT_CLOSE", "lumbar_rotation", -1.0, 111.0),
  ("SH_HFLX", "shoulder_horizontal", 1.0, 134.8),
  ("SH_HEXT", "shoulder_horizontal", -1.0, 99.3),
  ("SH_ABD", "shoulder_abduction", 1.0, 61.6),
  ("SH_ADD", "shoulder_abduction", -1.0, 82.2),
  ("SH_ER", "shoulder_rotation", 1.0, 45.7),
  ("SH_IR", "shoulder_rotation", -1.0, 53.0),
  ("EL_FLX", "elbow", 1.0, 106.3),
  ("EL_EXT", "elbow", -1.0, 73.3),
  ("FA_PRO", "forearm_rotation", 1.0, 13.6),
  ("FA_SUP", "forearm_rotation", -1.0, 14.2),
  ("WR_EXT", "wrist", 1.0, 16.3),
  ("WR_FLX", "wrist", -1.0, 41.1),
)

# docs/upper-body.md, 3.1: the maximum shortening rate (rad/s), the paper's: its trunk's for the pelvis and the three
# lumbar hinges, its arm's for the rest (paper II.B).
TRUNK_JOINTS = ("pelvis_rotation", "lumbar_flexion", "lumbar_lateral", "lumbar_rotation")
OMEGA_MAX = {"trunk": paper.OMEGA_MAX_TRUNK, "arm": paper.OMEGA_MAX_ARM}

# docs/upper-body.md, 4: the passive law's k1, k2, k3, k4, theta1, theta2 (deg here; the paper's form), per joint.
# The pelvis and lumbar k from 3dpredictsim (Anderson & Pandy's hip and trunk coefficients), the shoulder, elbow and
# wrist rows the paper's Table III, abduction and forearm rotation the paper's shoulder and wrist k (E); every
# breakpoint at its ROM end (the paper's rule), the elbow's theta1 as the paper prints it (docs/model.md), and
# abduction's at AAOS's anatomical ends (0 and 180 deg), outside its constraint (``ROM_DEG``).
PASSIVE = (
  (0.03, 14.94, 0.03, 14.94, -90.0, 45.0),
  (0.35, 30.72, 0.25, 20.36, -30.0, 75.0),
  (0.25, 20.36, 0.25, 20.36, -35.0, 35.0),
  (0.25, 20.36, 0.25, 20.36, -49.7, 49.7),
  (4.3, 1.65, 7.03, 2.31, -62.6, 130.7),
  (4.3, 1.65, 7.03, 2.31, -90.0, 90.0),
  (6.0, 6.0, 6.0, 6.0, -87.1, 170.0),
  (3.55, 20.6, 0.39, 7.85, 5.3, 134.3),
  (1.74, 2.01, 1.01, 2.03, -80.0, 80.0),
  (1.74, 2.01, 1.01, 2.03, -82.8, 75.2),
)

# docs/upper-body.md, 1.2: the range-of-motion constraints (deg), (lower, upper) per joint: the paper's (III.A) where
# its joints are kept; lumbar flexion and lateral flexion from compilations of normal lumbar ROM (S); shoulder
# abduction 45-135 deg anatomical, AAOS's 0-180 (S) kept 45 deg from its ends, where the three shoulder hinges lock
# (E: docs/upper-body.md 1.3); forearm rotation AAOS 80 / 80 (S); the pelvis an estimate (E).
ROM_DEG = (
  (-90.0, 45.0),
  (-30.0, 75.0),
  (-35.0, 35.0),
  (-49.7, 49.7),
  (-62.6, 131.7),
  (-45.0, 45.0),
  (-87.1, 170.0),
  (-5.4, 134.3),
  (-80.0, 80.0),
  (-82.8, 75.1),
)

# docs/upper-body.md, 5.1: the state at front-foot contact (deg; velocities deg/s, all 0: E, the motion starts here).
# Pelvis 63 deg closed (315 professionals, J Sports Sci 2021, by stride quartile); trunk tilt and twist at foot
# contact (Kageyama et al. 2015, Table 3; U); the shoulder at youth midpoints (Thompson et al. 2018, S) and about 90
# deg of anatomical abduction (Fortenbaugh et al. 2009, S); the elbow at 87 deg (Fleisig et al. 1999, S).
Q0_DEG = (-63.0, -4.0, 0.0, -48.2, -24.0, 0.0, 70.0, 87.0, 0.0, 0.0)
QDOT0_DEG = (0.0,) * len(JOINTS)

# docs/upper-body.md, 2.2: the pitcher's plate behind the lead hip (the origin's x) at release, a H + b m: the stride
# (lead ankle to plate) 78.3 % of the height (315 professionals, J Sports Sci 2021; P) less the lead ankle's 0.30 m
# ahead of the hip (E: thigh 0.422 m at 45 deg).
RUBBER = (0.783, -0.30)

# docs/upper-body.md, 5.2: front-foot contact to release (s; Seroyer et al. 2010), the default of a swept duration.
DURATION = 0.145
