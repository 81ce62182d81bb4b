<!--
  SDU-150-class hydraulic quadruped with a 5-DoF hydraulic manipulator, two-finger gripper and
  wrist RGB-D camera. The single robot description: MuJoCo simulates it, pinocchio
  (pin.buildModelFromMJCF) computes kinematics from it. Dimensions and their rationale are in
  docs/robot.md. Units: m, kg, rad, N, N*m.

  Arm geometry (paper eq. 19-21): d1 = 0.25 (arm base to shoulder pitch axis), a2 = 0.55
  (upper arm), a3 = 0.50 (forearm), d5 = 0.30 (wrist pitch axis to the tool centre point
  ee_link, between the finger pads). Pitch joints turn about -Y so positive angles lift the link.
  ee_link: +X is the approach direction. The camera sits 0.15 m off that axis along ee +Z (paper
  section 4.1.2) and looks along ee +X toed in by 35 deg towards the axis, which its line of sight
  crosses 0.21 m ahead of the tool centre point (MuJoCo cameras look along their own -Z).
-->
<mujoco model="sdu150_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <joint damping="0" armature="0"/>
    <geom contype="1" conaffinity="1" friction="0.8 0.02 0.001" solref="0.004 1" rgba="0.35 0.38 0.33 1"/>
    <default class="haa">
      <joint axis="1 0 0" range="-0.5 0.5" damping="40" armature="0.6" actuatorfrcrange="-500 500"/>
    </default>
    <default class="hfe">
      <joint axis="0 1 0" range="-1.6 1.6" damping="40" armature="0.6" actuatorfrcrange="-900 900"/>
    </default>
    <default class="kfe">
      <joint axis="0 1 0" range="0 2.6" damping="40" armature="0.6" actuatorfrcrange="-900 900"/>
    </default>
    <default class="thigh">
      <geom type="capsule" size="0.045" fromto="0 0 0 0 0 -0.35" contype="0" conaffinity="0" rgba="0.25 0.3 0.25 1"/>
    </default>
    <default class="shank">
      <geom type="capsule" size="0.035" fromto="0 0 0 0 0 -0.35" contype="0" conaffinity="0" rgba="0.2 0.2 0.2 1"/>
    </default>
    <default class="foot">
      <geom type="sphere" size="0.035" pos="0 0 -0.35" friction="1.2 0.02 0.002" condim="3" rgba="0.1 0.1 0.1 1"/>
    </default>
    <default class="arm">
      <geom contype="0" conaffinity="0" rgba="0.85 0.55 0.1 1"/>
    </default>
    <default class="finger">
      <joint type="slide" axis="0 1 0" range="0 0.15" damping="30" armature="0.2" actuatorfrcrange="-400 400"/>
      <geom type="box" size="0.06 0.01 0.035" friction="1.5 0.05 0.002" condim="4" solref="0.004 1" rgba="0.15 0.15 0.15 1"/>
    </default>
  </default>

  <worldbody>
    <body name="base_link" pos="0 0 0.62">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="196" diaginertia="6.0 30.0 33.0"/>
      <geom name="torso" type="box" size="0.71 0.2 0.1" rgba="0.3 0.33 0.28 1"/>

      <!-- Legs: hip abduction (HAA, about +X), hip flexion (HFE, about +Y), knee (KFE, about +Y).
           Thigh l1 = 0.35, shank l2 = 0.35, lateral hip offset 0.10 -->
      <body name="lf_hip" pos="0.55 0.2 0">
        <inertial pos="0 0.05 0" mass="2.0" diaginertia="0.01 0.01 0.01"/>
        <joint name="lf_haa" class="haa"/>
        <body name="lf_thigh" pos="0 0.1 0">
          <inertial pos="0 0 -0.15" mass="3.0" diaginertia="0.04 0.04 0.005"/>
          <joint name="lf_hfe" class="hfe"/>
          <geom class="thigh"/>
          <body name="lf_shank" pos="0 0 -0.35">
            <inertial pos="0 0 -0.15" mass="1.5" diaginertia="0.02 0.02 0.002"/>
            <joint name="lf_kfe" class="kfe" axis="0 -1 0"/>
            <geom class="shank"/>
            <geom name="lf_foot" class="foot"/>
            <site name="lf_foot" pos="0 0 -0.35"/>
          </body>
        </body>
      </body>
      <body name="rf_hip" pos="0.55 -0.2 0">
        <inertial pos="0 -0.05 0" mass="2.0" diaginertia="0.01 0.01 0.01"/>
        <joint name="rf_haa" class="haa"/>
        <body name="rf_thigh" pos="0 -0.1 0">
          <inertial pos="0 0 -0.15" mass="3.0" diaginertia="0.04 0.04 0.005"/>
          <joint name="rf_hfe" class="hfe"/>
          <geom class="thigh"/>
          <body name="rf_shank" pos="0 0 -0.35">
            <inertial pos="0 0 -0.15" mass="1.5" diaginertia="0.02 0.02 0.002"/>
            <joint name="rf_kfe" class="kfe" axis="0 -1 0"/>
            <geom class="shank"/>
            <geom name="rf_foot" class="foot"/>
            <site name="rf_foot" pos="0 0 -0.35"/>
          </body>
        </body>
      </body>
      <body name="lh_hip" pos="-0.55 0.2 0">
        <inertial pos="0 0.05 0" mass="2.0" diaginertia="0.01 0.01 0.01"/>
        <joint name="lh_haa" class="haa"/>
        <body name="lh_thigh" pos="0 0.1 0">
          <inertial pos="0 0 -0.15" mass="3.0" diaginertia="0.04 0.04 0.005"/>
          <joint name="lh_hfe" class="hfe"/>
          <geom class="thigh"/>
          <body name="lh_shank" pos="0 0 -0.35">
            <inertial pos="0 0 -0.15" mass="1.5" diaginertia="0.02 0.02 0.002"/>
            <joint name="lh_kfe" class="kfe" axis="0 -1 0"/>
            <geom class="shank"/>
            <geom name="lh_foot" class="foot"/>
            <site name="lh_foot" pos="0 0 -0.35"/>
          </body>
        </body>
      </body>
      <body name="rh_hip" pos="-0.55 -0.2 0">
        <inertial pos="0 -0.05 0" mass="2.0" diaginertia="0.01 0.01 0.01"/>
        <joint name="rh_haa" class="haa"/>
        <body name="rh_thigh" pos="0 -0.1 0">
          <inertial pos="0 0 -0.15" mass="3.0" diaginertia="0.04 0.04 0.005"/>
          <joint name="rh_hfe" class="hfe"/>
          <geom class="thigh"/>
          <body name="rh_shank" pos="0 0 -0.35">
            <inertial pos="0 0 -0.15" mass="1.5" diaginertia="0.02 0.02 0.002"/>
            <joint name="rh_kfe" class="kfe" axis="0 -1 0"/>
            <geom class="shank"/>
            <geom name="rh_foot" class="foot"/>
            <site name="rh_foot" pos="0 0 -0.35"/>
          </body>
        </body>
      </body>

      <!-- Manipulator {O_0} on the front of the torso top -->
      <body name="arm_base_link" pos="0.5 0 0.1">
        <inertial pos="0 0 0.03" mass="3.0" diaginertia="0.02 0.02 0.02"/>
        <geom class="arm" type="cylinder" size="0.09 0.03" pos="0 0 0.03"/>
        <body name="arm_link_1" pos="0 0 0">
          <inertial pos="0 0 0.15" mass="4.0" diaginertia="0.05 0.05 0.02"/>
          <joint name="arm_joint_1" axis="0 0 1" range="-2.9 2.9" damping="30" armature="0.5" actuatorfrcrange="-400 400"/>
          <geom class="arm" type="capsule" size="0.06" fromto="0 0 0.06 0 0 0.25"/>
          <body name="arm_link_2" pos="0 0 0.25">
            <inertial pos="0.25 0 0" mass="4.0" diaginertia="0.01 0.12 0.12"/>
            <joint name="arm_joint_2" axis="0 -1 0" range="-0.6 2.0" damping="30" armature="0.5" actuatorfrcrange="-900 900"/>
            <geom class="arm" type="capsule" size="0.05" fromto="0 0 0 0.55 0 0"/>
            <body name="arm_link_3" pos="0.55 0 0">
              <inertial pos="0.22 0 0" mass="3.0" diaginertia="0.008 0.08 0.08"/>
              <joint name="arm_joint_3" axis="0 -1 0" range="-2.7 0.3" damping="20" armature="0.3" actuatorfrcrange="-600 600"/>
              <geom class="arm" type="capsule" size="0.04" fromto="0 0 0 0.5 0 0"/>
              <body name="arm_link_4" pos="0.5 0 0">
                <inertial pos="0.06 0 0" mass="1.5" diaginertia="0.004 0.006 0.006"/>
                <joint name="arm_joint_4" axis="0 -1 0" range="-2.2 2.2" damping="8" armature="0.1" actuatorfrcrange="-250 250"/>
                <geom class="arm" type="capsule" size="0.035" fromto="0 0 0 0.12 0 0"/>
                <body name="arm_link_5" pos="0.12 0 0">
                  <inertial pos="0.05 0 0" mass="2.0" diaginertia="0.006 0.006 0.006"/>
                  <joint name="arm_joint_5" axis="1 0 0" range="-3.1 3.1" damping="3" armature="0.05" actuatorfrcrange="-80 80"/>
                  <geom class="arm" type="box" size="0.04 0.17 0.04" pos="0.04 0 0" rgba="0.3 0.3 0.3 1"/>
                  <!-- Tool centre point {O_5}: between the finger pads, d5 = 0.30 from the wrist axis -->
                  <site name="ee_link" pos="0.18 0 0"/>
                  <!-- Wrist camera: 0.15 m off the ee x-axis along ee +Z, looking along ee +X
                       toed in by 35 deg: -Z_cam = (cos 35, 0, -sin 35) in this frame -->
                  <site name="wrist_camera" pos="0.18 0 0.15" xyaxes="0 -1 0 0.57358 0 0.81915"/>
                  <camera name="wrist_camera" pos="0.18 0 0.15" xyaxes="0 -1 0 0.57358 0 0.81915" fovy="67"/>
                  <geom class="arm" type="box" size="0.03 0.05 0.02" pos="0.16 0 0.15" rgba="0.1 0.1 0.1 1"/>
                  <body name="finger_left" pos="0.14 0 0">
                    <inertial pos="0.04 0 0" mass="0.3" diaginertia="0.0005 0.0005 0.0005"/>
                    <joint name="gripper_joint" class="finger"/>
                    <geom name="finger_left" class="finger" pos="0.04 0.01 0"/>
                  </body>
                  <body name="finger_right" pos="0.14 0 0">
                    <inertial pos="0.04 0 0" mass="0.3" diaginertia="0.0005 0.0005 0.0005"/>
                    <joint name="gripper_mimic_joint" class="finger" axis="0 -1 0"/>
                    <geom name="finger_right" class="finger" pos="0.04 -0.01 0"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <custom>
    <!-- Drive velocity limits (rad/s; m/s for the gripper), which MJCF joints cannot carry: the
         controllers refuse trajectories faster than these (quadruped_grasp.robot_model reads
         them into JointLimits.velocity). The arm is hydraulic and slow (jtp plans at 0.6 rad/s); its wrist is faster. -->
    <numeric name="velocity_limit/lf_haa" data="5"/>
    <numeric name="velocity_limit/lf_hfe" data="8"/>
    <numeric name="velocity_limit/lf_kfe" data="8"/>
    <numeric name="velocity_limit/rf_haa" data="5"/>
    <numeric name="velocity_limit/rf_hfe" data="8"/>
    <numeric name="velocity_limit/rf_kfe" data="8"/>
    <numeric name="velocity_limit/lh_haa" data="5"/>
    <numeric name="velocity_limit/lh_hfe" data="8"/>
    <numeric name="velocity_limit/lh_kfe" data="8"/>
    <numeric name="velocity_limit/rh_haa" data="5"/>
    <numeric name="velocity_limit/rh_hfe" data="8"/>
    <numeric name="velocity_limit/rh_kfe" data="8"/>
    <numeric name="velocity_limit/arm_joint_1" data="1.5"/>
    <numeric name="velocity_limit/arm_joint_2" data="1.5"/>
    <numeric name="velocity_limit/arm_joint_3" data="1.5"/>
    <numeric name="velocity_limit/arm_joint_4" data="2.5"/>
    <numeric name="velocity_limit/arm_joint_5" data="2.5"/>
    <numeric name="velocity_limit/gripper_joint" data="0.3"/>
    <numeric name="velocity_limit/gripper_mimic_joint" data="0.3"/>
  </custom>

  <equality>
    <!-- The two fingers move symmetrically: one gripper DOF, opening = 2 * gripper_joint -->
    <joint joint1="gripper_mimic_joint" joint2="gripper_joint" polycoef="0 1 0 0 0" solref="0.005 1"/>
  </equality>

  <contact>
    <exclude body1="finger_left" body2="finger_right"/>
  </contact>

  <actuator>
    <motor name="lf_haa" joint="lf_haa"/>
    <motor name="lf_hfe" joint="lf_hfe"/>
    <motor name="lf_kfe" joint="lf_kfe"/>
    <motor name="rf_haa" joint="rf_haa"/>
    <motor name="rf_hfe" joint="rf_hfe"/>
    <motor name="rf_kfe" joint="rf_kfe"/>
    <motor name="lh_haa" joint="lh_haa"/>
    <motor name="lh_hfe" joint="lh_hfe"/>
    <motor name="lh_kfe" joint="lh_kfe"/>
    <motor name="rh_haa" joint="rh_haa"/>
    <motor name="rh_hfe" joint="rh_hfe"/>
    <motor name="rh_kfe" joint="rh_kfe"/>
    <motor name="arm_joint_1" joint="arm_joint_1"/>
    <motor name="arm_joint_2" joint="arm_joint_2"/>
    <motor name="arm_joint_3" joint="arm_joint_3"/>
    <motor name="arm_joint_4" joint="arm_joint_4"/>
    <motor name="arm_joint_5" joint="arm_joint_5"/>
    <motor name="gripper_joint" joint="gripper_joint"/>
  </actuator>
</mujoco>
