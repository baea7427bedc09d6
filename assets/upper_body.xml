<!--
  pitchjax: the upper body of a right-handed pitcher from front-foot contact to
  ball release (issue 33; docs/upper-body.md is the design and gives every
  number's source).  Geometry and inertia only: every joint torque, passive ones
  included, comes from pitchjax.mtg, and the MTGs' numbers live in
  pitchjax/upper_body.py.

  Conventions (docs/model.md, as the paper's arm): world x toward the batter, y
  up, z to the pitcher's right; the origin on the landing surface below the lead
  hip joint centre (LHJC).  q = 0: pelvis and thorax square to the batter, trunk
  upright, humerus horizontal along +z (90 deg of anatomical abduction), arm
  straight, palm down (-y).  Positive directions (docs/upper-body.md, 1.2):
  pelvis and lumbar rotation toward the plate, lumbar flexion, lumbar lateral
  flexion toward the glove side, shoulder horizontal flexion, abduction and
  external rotation, elbow flexion, forearm pronation, wrist extension.

  Segments: de Leva (1996), male, at the reference athlete (1.741 m, 73 kg),
  inertias I = m (r L)^2 about each centre of mass (docs/upper-body.md, 2.2);
  the upper arm's and forearm's masses are the paper's Table I (the same
  fractions of 73 kg).  The thorax is de Leva's upper and middle trunk, the
  head and the glove arm, one rigid body (1.3).  The legs are not modelled
  (the lead leg below is drawn only).
-->
<mujoco model="upper_body">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="1e-4" integrator="Euler" jacobian="sparse" gravity="0 -9.81 0">
    <flag contact="disable"/>
  </option>

  <default>
    <joint type="hinge" damping="0" stiffness="0" armature="0" frictionloss="0"/>
    <geom contype="0" conaffinity="0" group="1"/>
  </default>

  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.55 0.45 0.35" rgb2="0.5 0.4 0.3"/>
    <material name="ground" texture="grid" texrepeat="8 8"/>
    <material name="skin" rgba="0.85 0.65 0.5 1"/>
    <material name="shirt" rgba="0.2 0.3 0.6 1"/>
    <material name="pants" rgba="0.9 0.9 0.88 1"/>
    <material name="ball" rgba="0.95 0.95 0.92 1"/>
  </asset>

  <worldbody>
    <light pos="1 3 1" dir="-0.3 -1 -0.3" directional="true"/>
    <camera name="side" pos="0.3 1.2 3.2" xyaxes="1 0 0 0 1 0"/>
    <camera name="behind" pos="-2.8 1.9 1.8" xyaxes="0.418 0 0.908 0.145 0.979 -0.067"/>
    <geom name="ground" type="plane" size="3 3 0.01" zaxis="0 1 0" material="ground"/>
    <!-- The braced lead leg, drawn only: the LHJC 0.30 m behind the lead ankle
         and 0.81 m above the landing surface (docs/upper-body.md, 2.2). -->
    <geom name="lead_leg" type="capsule" fromto="0 0.81 0 0.30 0.07 0" size="0.06" material="pants"/>

    <!-- Pelvis (de Leva's lower trunk, OMPH-MIDH: 8.154 kg).  Its origin is the
         LHJC; MIDH lies 0.0822 m toward +z (Hara et al. 2016). -->
    <body name="pelvis" pos="0 0.81 0">
      <joint name="pelvis_rotation" axis="0 1 0"/>
      <inertial pos="0 0.0566 0.0822" mass="8.154" diaginertia="0.0655 0.0596 0.0526"/>
      <geom name="pelvis" type="capsule" fromto="0 0.03 -0.02 0 0.03 0.1844" size="0.09" material="pants"/>

      <!-- Thorax at the lumbar joint (OMPH, 0.1457 m above MIDH): upper and
           middle trunk, head and the tucked glove arm (32.244 kg), its full
           inertia tensor about its centre of mass. -->
      <body name="thorax" pos="0 0.1457 0.0822">
        <joint name="lumbar_flexion" axis="0 0 -1"/>
        <joint name="lumbar_lateral" axis="-1 0 0"/>
        <joint name="lumbar_rotation" axis="0 1 0"/>
        <inertial pos="0.0092 0.2730 -0.0252" mass="32.244"
                  fullinertia="1.3755 0.5293 1.1328 0.0546 0.0592 -0.0972"/>
        <geom name="thorax" type="capsule" fromto="0 0.04 0 0 0.31 0" size="0.14" material="shirt"/>
        <geom name="shoulders" type="capsule" fromto="0 0.3698 -0.2255 0 0.3698 0.2255" size="0.05"
              material="shirt"/>
        <geom name="head" type="sphere" pos="0 0.5791 0" size="0.1" material="skin"/>
        <geom name="glove_upper_arm" type="capsule" fromto="0 0.3698 -0.2255 0 0.0881 -0.2255" size="0.045"
              material="shirt"/>
        <geom name="glove_forearm" type="capsule" fromto="0 0.0881 -0.2255 0.2689 0.0881 -0.2255" size="0.035"
              material="skin"/>

        <!-- Upper arm at the right shoulder joint centre (de Leva's MIDS, 0.3698 m
             above OMPH; half of Winter's shoulder width lateral): 1.9783 kg,
             0.2817 m. -->
        <body name="upper_arm" pos="0 0.3698 0.2255">
          <joint name="shoulder_horizontal" axis="0 1 0"/>
          <joint name="shoulder_abduction" axis="-1 0 0"/>
          <joint name="shoulder_rotation" axis="0 0 1"/>
          <inertial pos="0 0 0.1626" mass="1.9783" diaginertia="0.01275 0.01136 0.00392"/>
          <geom name="upper_arm" type="capsule" fromto="0 0 0 0 0 0.2817" size="0.045" material="shirt"/>

          <!-- Forearm (1.1826 kg, 0.2689 m). -->
          <body name="forearm" pos="0 0 0.2817">
            <joint name="elbow" axis="0 1 0"/>
            <inertial pos="0 0 0.1230" mass="1.1826" diaginertia="0.00651 0.00600 0.00125"/>
            <geom name="forearm" type="capsule" fromto="0 0 0 0 0 0.2689" size="0.035" material="skin"/>

            <!-- Hand at the wrist joint centre (0.4453 kg; WJC-MET3 0.0862 m):
                 forearm rotation, then wrist flexion/extension about the axis it
                 turns.  The box is drawn to the fingertips (the paper's 0.193 m). -->
            <body name="hand" pos="0 0 0.2689">
              <joint name="forearm_rotation" axis="0 0 -1"/>
              <joint name="wrist" axis="-1 0 0"/>
              <inertial pos="0 0 0.0681" mass="0.4453" diaginertia="0.00087 0.00130 0.00053"/>
              <geom name="hand" type="box" pos="0 0 0.0965" size="0.045 0.008 0.0965" material="skin"/>

              <!-- Ball, as the paper's arm (Table I; docs/model.md). -->
              <body name="ball" pos="0 -0.0375 0.0862">
                <inertial pos="0 0 0" mass="0.145" diaginertia="8.2e-5 8.2e-5 8.2e-5"/>
                <geom name="ball" type="sphere" size="0.0375" material="ball"/>
                <site name="ball" size="0.005"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
