<!--
  pitchjax: the 5-DOF trunk and throwing arm of Hanna-style predictive pitching
  simulation (paper in shared/seed, sections II.A-B).  Geometry and inertia only:
  every joint torque, passive ones included, comes from pitchjax.mtg.

  Conventions (docs/model.md):
    world: x toward the batter, y up, z to the pitcher's right (paper, Fig. 1);
    q = 0: trunk square to the batter, humerus horizontal along +z, arm straight,
    palm down (-y).  Positive joint directions follow Table II: trunk MAR,
    shoulder horizontal flexion, shoulder external rotation, elbow flexion,
    wrist extension.

  Segment masses, lengths and moments of inertia: the paper's Table I.
  Everything else (centre-of-mass positions, the moment about the long axis,
  the shoulder's place on the trunk, the ball's place in the hand) is derived in
  docs/model.md, with its source, from de Leva (1996) and Winter (2009).
-->
<mujoco model="pitcher">
  <compiler angle="radian" autolimits="true"/>
  <!-- jacobian="sparse": MJX factors the 5x5 mass matrix with its unrolled
       sparse LDL instead of a dense Cholesky, 1.4x faster per rollout on a CPU
       (benchmarks/results/step_profile.md); MuJoCo C's results do not change. -->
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
    <material name="ball" rgba="0.95 0.95 0.92 1"/>
  </asset>

  <worldbody>
    <light pos="1 3 1" dir="-0.3 -1 -0.3" directional="true"/>
    <!-- For pitchjax.render: the pitcher seen from his right, the batter to the right
         of the picture (as the paper's Fig. 3), and from behind his throwing arm. -->
    <camera name="side" pos="0.1 1.35 2.5" xyaxes="1 0 0 0 1 0"/>
    <camera name="behind" pos="-2.6 1.9 1.6" xyaxes="0.418 0 0.908 0.145 0.979 -0.067"/>
    <!-- The ground plane is a visual reference only (contacts are off). -->
    <geom name="ground" type="plane" size="3 3 0.01" zaxis="0 1 0" material="ground"/>

    <!-- Trunk + pelvis (Table I: 32 kg, 0.38 m, 0.44 kg m^2 about the long axis).
         Its origin is the hip level, 0.818 H - 0.38 m = 1.044 m above the ground
         (H = 1.741 m), so that the shoulder sits at Winter's 0.818 H. -->
    <body name="trunk" pos="0 1.0442 0">
      <joint name="trunk_rotation" axis="0 1 0"/>
      <inertial pos="0 0.19 0" mass="32" diaginertia="1.657 0.44 1.657"/>
      <geom name="trunk" type="capsule" fromto="0 0.05 0 0 0.33 0" size="0.14" material="shirt"/>
      <geom name="shoulders" type="capsule" fromto="0 0.38 -0.2255 0 0.38 0.2255" size="0.05"
            material="shirt"/>
      <geom name="head" type="sphere" pos="0 0.52 0" size="0.1" material="skin"/>

      <!-- Upper arm (Table I: 1.9783 kg, 0.284 m, 0.01 kg m^2).  The shoulder joint
           centre is half of Winter's shoulder width (0.259 H / 2 = 0.2255 m)
           lateral of the trunk axis, at the top of the trunk. -->
      <body name="upper_arm" pos="0 0.38 0.2255">
        <joint name="shoulder_horizontal" axis="0 1 0"/>
        <joint name="shoulder_rotation" axis="0 0 1"/>
        <inertial pos="0 0 0.1639" mass="1.9783" diaginertia="0.01 0.01 0.00307"/>
        <geom name="upper_arm" type="capsule" fromto="0 0 0 0 0 0.284" size="0.045"
              material="shirt"/>

        <!-- Forearm (Table I: 1.1826 kg, 0.271 m, 0.0052 kg m^2). -->
        <body name="forearm" pos="0 0 0.284">
          <joint name="elbow" axis="0 1 0"/>
          <inertial pos="0 0 0.124" mass="1.1826" diaginertia="0.0052 0.0052 0.000998"/>
          <geom name="forearm" type="capsule" fromto="0 0 0 0 0 0.271" size="0.035"
                material="skin"/>

          <!-- Hand (Table I: 0.4526 kg, 0.193 m, 0.0004 kg m^2).  The wrist axis is
               -x so that positive angles extend the wrist (hand toward +y, away
               from the palm, which faces -y at q = 0). -->
          <body name="hand" pos="0 0 0.271">
            <joint name="wrist" axis="-1 0 0"/>
            <inertial pos="0 0 0.0681" mass="0.4526" diaginertia="0.0004 0.0004 0.000163"/>
            <geom name="hand" type="box" pos="0 0 0.0965" size="0.045 0.008 0.0965"
                  material="skin"/>

            <!-- Ball (Table I: 0.145 kg solid sphere, radius 0.0375 m,
                 0.000082 kg m^2), welded to the hand: centre 0.0862 m from the
                 wrist (de Leva's wrist-to-MET3 length), one radius on the palm
                 side. -->
            <body name="ball" pos="0 -0.0375 0.0862">
              <inertial pos="0 0 0" mass="0.145" diaginertia="8.2e-5 8.2e-5 8.2e-5"/>
              <geom name="ball" type="sphere" size="0.0375" material="ball"/>
              <site name="ball" size="0.005"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
