"""The paper's numbers, each once, with the table or section it comes from.

Source: "Predictive Modelling and Simulation of Baseball Pitching by Optimizing
Muscle Torque Generator Temporal Activation Patterns" (``shared/seed``), cited
below as "the paper".  Segment masses, lengths and moments of inertia (Table I)
live in ``assets/pitcher.xml`` instead, where MuJoCo reads them.

The style guide puts these in ``model.py``; they live here because
``pitchjax.mtg`` must stay free of MuJoCo and still default to them, and
``model.py`` imports MuJoCo.  ``model.py`` builds everything else on them.

Angles here are in the paper's units (degrees) where the paper gives degrees,
and are converted once, where they are used.  Joint order is
``pitchjax.model.PAPER.joints``; MTG order is Table IV's, ``PAPER.mtgs``.
"""

# Section II.A: the average male whose segments Table I gives (de Leva 1996):
# body height (m) and mass (kg).  pitchjax.athlete scales the arm from them.
REFERENCE_HEIGHT = 1.741
REFERENCE_MASS = 73.0

# Section III.A: the simulated arm acceleration phase (s).
DURATION = 0.06

# Section II.B: maximum isometric torque (N m) of the trunk, shoulder, elbow and
# wrist MTGs, and the maximum shortening rate (rad/s).
T_MAX_TRUNK = 450.0
T_MAX_SHOULDER = 160.0
T_MAX_ELBOW = 90.0
T_MAX_WRIST = 60.0
OMEGA_MAX_TRUNK = 30.0
OMEGA_MAX_ARM = 60.0

# Section II.B: torque-velocity shape factor r, eccentric/isometric ratio T_r,
# eccentric/concentric slope ratio S.
SHAPE_R = 1.5
ECCENTRIC_TR = 1.5
SLOPE_S = 2.0

# Section II.B: activation and deactivation time constants (s) and exponent n.
T_ACT = 1e-8
T_DEACT = 4e-8
ACTIVATION_N = 1

# Section II.B: passive damping coefficient c1 (N m s/rad).
DAMPING_C1 = 0.1

# Table III: passive torque k1, k2, k3, k4, theta1 (rad), theta2 (rad), per joint.
PASSIVE = (
  (5.57, 2.02, 5.56, 1.97, -0.868, 0.868),  # MAR/LAR
  (4.3, 1.65, 7.03, 2.31, -1.092, 2.281),  # H.FLX/EXT
  (6.0, 6.0, 6.0, 6.0, -1.521, 2.967),  # IR/ER
  (3.55, 20.6, 0.39, 7.85, 0.093, 2.344),  # E.FLX/EXT
  (1.74, 2.01, 1.01, 2.03, -1.446, 1.313),  # W.FLX/EXT
)

# Section III.A: range-of-motion constraints (deg), (lower, upper) per joint.
ROM_DEG = (
  (-49.7, 49.7),  # LAR .. MAR
  (-62.6, 131.7),  # H.EXT .. H.FLX
  (-87.1, 170.0),  # IR .. ER
  (-5.4, 134.3),  # E.EXT .. E.FLX
  (-82.8, 75.1),  # W.FLX .. W.EXT
)

# Table II: initial joint angles (deg) and velocities (deg/s), signed by
# Table II's positive directions.  The shoulder's "120 deg EXT from neutral" is
# 30 deg of extension from the frontal plane (section II.A): -30 here.
Q0_DEG = (-35.0, -30.0, 160.0, 90.0, 0.0)
QDOT0_DEG = (489.0, 205.0, 0.0, -1212.0, 0.0)

# Table IV: optimized activation and deactivation times (ms), in MTG order.
TABLE_IV_T_ON_MS = (14.5, 3.3, 13.7, 0.0, 1.7, 4.8, 29.0)
TABLE_IV_T_OFF_MS = (50.9, 60.0, 49.1, 0.0, 36.0, 11.1, 39.6)

# Section IV: the paper's ball velocity at release (m/s), x, y, z, and speed.
BALL_VELOCITY = (35.51, -14.83, -34.45)
BALL_SPEED = 51.64

# Table V: joint angles at release (deg), literature average and the paper's
# simulation, in joint order and signed as Table II.  The elbow entries ("63.3
# EXT", "51 EXT") are read as extension travelled from the initial 90 deg of
# flexion, since an elbow 63.3 deg past straight is far outside the paper's own
# ROM (docs/model.md): flexion at release is Q0_DEG[3] - 63.3 and - 51.
TABLE_V_LITERATURE_DEG = (14.0, 13.6, 26.3, Q0_DEG[3] - 63.3, 0.0)
TABLE_V_SIMULATION_DEG = (4.0, -11.0, 34.0, Q0_DEG[3] - 51.0, -9.0)
