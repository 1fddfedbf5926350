<!--
  16-DoF "mini biped" (the legs of HECTOR): a floating trunk and two 5-DoF legs
  (hip yaw z, hip roll x, hip pitch y, knee y, ankle y).

  Self-contained on purpose: no <include>, every default and asset lives in this file so that
  Pinocchio's MJCF parser reads the same model as MuJoCo.

  Units: metres, kilograms, seconds, radians. Masses and inertias come only from the explicit
  <inertial> elements (inertiafromgeom="false", geoms carry mass 0); total mass 14.046 kg.
  The body quaternions make the all-zero joint pose a crouch (thigh +54 deg, knee -108 deg,
  ankle +54 deg about y) whose soles lie 0.4956 m below the trunk origin (keyframe "nominal").

  The right leg mirrors the left in y (y -> -y). A mirrored principal-axes quaternion
  (w, x, y, z) becomes (w, -x, y, -z); principal moments are unchanged.
-->
<mujoco model="biped">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast" solver="Newton"/>

  <default>
    <!-- armature: the reflected rotor inertia of a geared actuator of the A1 class that HECTOR's legs use
         (MuJoCo Menagerie's unitree_a1 gives its joints 0.01 kg·m²). Without it the ankle's effective
         inertia is 0.4 g·m² and its PD servo (kp 200) chatters at the envs' 2 ms physics step: the standing
         robot rocks by 14 degrees and walks backwards, where at a converged 0.5 ms step it stands still.
         The free joint takes no armature. -->
    <joint damping="0.1" frictionloss="0.1" armature="0.01"/>
    <!-- Robot geoms: contype 0 / conaffinity 1 collide with anything of contype 1 (floor, terrain)
         but never with each other. They never add mass. -->
    <geom contype="0" conaffinity="1" mass="0" rgba="0.55 0.6 0.7 1"/>
    <position kp="30" kv="0.5" forcelimited="true" forcerange="-30 30"/>
    <default class="knee">
      <position forcerange="-50 50"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.3 0.35" rgb2="0.4 0.45 0.5"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="1"/>

    <body name="trunk" pos="0 0 0.4956">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="5.89" diaginertia="0.0479073 0.03785748 0.02538835"/>
      <geom name="trunk" type="box" size="0.0625 0.095 0.124"/>

      <!-- ============================ left leg ============================ -->
      <body name="L_hip" pos="0 0.047 -0.1265">
        <inertial pos="0.0651881 0.0105682 -0.05877" quat="-0.0733 0.8652 0.1367 0.4768" mass="0.874"
                  diaginertia="1.47219e-3 1.32639e-3 5.17101e-4"/>
        <joint name="L_hip_yaw" type="hinge" axis="0 0 1" range="-0.261799 0.261799"/>
        <!-- roll motor: placed at the link CoM, axis along x -->
        <geom name="L_hip" type="cylinder" size="0.045 0.02" pos="0.0651881 0.0105682 -0.05877"
              quat="0.7071068 0 0.7071068 0"/>

        <body name="L_hip2" pos="0.0465 0.015 -0.0705">
          <inertial pos="-0.0565847 -0.0143919 0" quat="0.4904 0.4904 0.5094 0.5094" mass="0.745"
                    diaginertia="7.70832e-4 5.52938e-4 4.93077e-4"/>
          <joint name="L_hip_roll" type="hinge" axis="1 0 0" range="-0.523599 0.261799"/>
          <!-- pitch motor: placed at the link CoM, axis along y -->
          <geom name="L_hip2" type="cylinder" size="0.045 0.02" pos="-0.0565847 -0.0143919 0"
                quat="0.7071068 0.7071068 0 0"/>

          <body name="L_thigh" pos="-0.06 0.018 0" quat="0.891007 0 0.45399 0">
            <inertial pos="-4.86e-5 0.0199702 -0.0592828" quat="0.98238 -0.186894 0.000253 0.000716"
                      mass="1.942" diaginertia="0.0111784 0.0106783 0.00282909"/>
            <joint name="L_hip_pitch" type="hinge" axis="0 1 0" range="-3.14 3.14"/>
            <geom name="L_thigh" type="box" size="0.03 0.0175 0.09" pos="0 0 -0.09"/>

            <body name="L_calf" pos="0 0 -0.22" quat="0.587785 0 -0.809017 0">
              <inertial pos="0 0.020417 -0.1141" mass="0.303" diaginertia="1.911e-3 1.91038e-3 6.8352e-5"/>
              <joint name="L_knee" type="hinge" axis="0 1 0" range="-3.14 3.14"/>
              <geom name="L_calf" type="cylinder" size="0.015 0.1" pos="0 0 -0.11"/>

              <body name="L_toe" pos="0 0 -0.22" quat="0.891007 0 0.45399 0">
                <inertial pos="0.010569 0.017949 -0.017118" quat="0.5 0.5 0.5 0.5" mass="0.214"
                          diaginertia="2.90752e-4 2.49491e-4 5.7298e-5"/>
                <joint name="L_ankle" type="hinge" axis="0 1 0" range="-1.4 1.4"/>
                <geom name="L_foot" type="box" size="0.075 0.01 0.02" pos="0.01 0.0194 -0.02"/>
                <site name="L_foot_site" pos="0.01 0.0194 -0.04" size="0.005"/>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- ============================ right leg =========================== -->
      <body name="R_hip" pos="0 -0.047 -0.1265">
        <inertial pos="0.0651881 -0.011743 -0.05877" quat="-0.0733 -0.8652 0.1367 -0.4768" mass="0.874"
                  diaginertia="1.44737e-3 1.30361e-3 5.18878e-4"/>
        <joint name="R_hip_yaw" type="hinge" axis="0 0 1" range="-0.261799 0.261799"/>
        <geom name="R_hip" type="cylinder" size="0.045 0.02" pos="0.0651881 -0.011743 -0.05877"
              quat="0.7071068 0 0.7071068 0"/>

        <body name="R_hip2" pos="0.0465 -0.015 -0.0705">
          <inertial pos="-0.0565847 0.0117826 0" quat="0.4904 -0.4904 0.5094 -0.5094" mass="0.745"
                    diaginertia="7.83544e-4 6.03818e-4 5.31245e-4"/>
          <joint name="R_hip_roll" type="hinge" axis="1 0 0" range="-0.261799 0.523599"/>
          <geom name="R_hip2" type="cylinder" size="0.045 0.02" pos="-0.0565847 0.0117826 0"
                quat="0.7071068 0.7071068 0 0"/>

          <body name="R_thigh" pos="-0.06 -0.018 0" quat="0.891007 0 0.45399 0">
            <inertial pos="-4.86e-5 -0.0199702 -0.0592828" quat="0.98238 0.186894 0.000253 -0.000716"
                      mass="1.942" diaginertia="0.0111784 0.0106783 0.00282909"/>
            <joint name="R_hip_pitch" type="hinge" axis="0 1 0" range="-3.14 3.14"/>
            <geom name="R_thigh" type="box" size="0.03 0.0175 0.09" pos="0 0 -0.09"/>

            <body name="R_calf" pos="0 0 -0.22" quat="0.587785 0 -0.809017 0">
              <inertial pos="0 -0.020417 -0.1141" mass="0.303" diaginertia="1.911e-3 1.91038e-3 6.8352e-5"/>
              <joint name="R_knee" type="hinge" axis="0 1 0" range="-3.14 3.14"/>
              <geom name="R_calf" type="cylinder" size="0.015 0.1" pos="0 0 -0.11"/>

              <body name="R_toe" pos="0 0 -0.22" quat="0.891007 0 0.45399 0">
                <inertial pos="0.010569 -0.017949 -0.017118" quat="0.5 -0.5 0.5 -0.5" mass="0.214"
                          diaginertia="2.90752e-4 2.49491e-4 5.7298e-5"/>
                <joint name="R_ankle" type="hinge" axis="0 1 0" range="-1.4 1.4"/>
                <geom name="R_foot" type="box" size="0.075 0.01 0.02" pos="0.01 -0.0194 -0.02"/>
                <site name="R_foot_site" pos="0.01 -0.0194 -0.04" size="0.005"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="L_hip_yaw" joint="L_hip_yaw" ctrlrange="-0.261799 0.261799"/>
    <position name="L_hip_roll" joint="L_hip_roll" ctrlrange="-0.523599 0.261799"/>
    <position name="L_hip_pitch" joint="L_hip_pitch" ctrlrange="-3.14 3.14"/>
    <position name="L_knee" class="knee" joint="L_knee" ctrlrange="-3.14 3.14"/>
    <position name="L_ankle" joint="L_ankle" ctrlrange="-1.4 1.4"/>
    <position name="R_hip_yaw" joint="R_hip_yaw" ctrlrange="-0.261799 0.261799"/>
    <position name="R_hip_roll" joint="R_hip_roll" ctrlrange="-0.261799 0.523599"/>
    <position name="R_hip_pitch" joint="R_hip_pitch" ctrlrange="-3.14 3.14"/>
    <position name="R_knee" class="knee" joint="R_knee" ctrlrange="-3.14 3.14"/>
    <position name="R_ankle" joint="R_ankle" ctrlrange="-1.4 1.4"/>
  </actuator>

  <keyframe>
    <key name="nominal"
         qpos="0 0 0.4956 1 0 0 0  0 0 0 0 0  0 0 0 0 0"
         ctrl="0 0 0 0 0  0 0 0 0 0"/>
  </keyframe>
</mujoco>
