<!--
  The simulation world: ground, lights, the robot (sdu150_arm.xml), the grasp target (a
  camouflage supply bag, 0.25 x 0.15 x 0.12 m, 1 kg) and the scenario props (a wheeled sorting
  box that the DTS scenario drags with a scripted force), and four distractors of the detector's
  other classes (a toolbox, a bottle, a ball, a crate; grasp_scenario places N of them around
  the bag, the rest stay parked). Scenario code places the free bodies.
-->
<mujoco model="quadruped_grasp_world">
  <include file="sdu150_arm.xml"/>

  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
  </visual>

  <asset>
    <texture name="ground" type="2d" builtin="checker" rgb1="0.42 0.40 0.36" rgb2="0.36 0.34 0.31" width="512" height="512"/>
    <material name="ground" texture="ground" texrepeat="60 60" reflectance="0"/>
    <texture name="camo" type="2d" file="textures/camo.png"/>
    <material name="camo" texture="camo" texrepeat="1 1" texuniform="false" specular="0.05"/>
    <material name="sorting_box" rgba="0.15 0.35 0.65 1"/>
    <material name="toolbox" rgba="0.75 0.1 0.1 1" specular="0.3"/>
    <material name="toolbox_handle" rgba="0.15 0.15 0.17 1"/>
    <material name="bottle" rgba="0.2 0.4 0.85 1" specular="0.4"/>
    <material name="ball" rgba="0.9 0.35 0.05 1" specular="0.2"/>
    <material name="crate" rgba="0.55 0.38 0.2 1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 6" dir="0.2 0.1 -1" directional="true" diffuse="0.7 0.7 0.7" castshadow="true"/>
    <geom name="ground" type="plane" size="30 30 0.1" material="ground" friction="1.0 0.02 0.001"/>

    <body name="target_bag" pos="1.45 0 0.06">
      <freejoint name="target_bag_free"/>
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.0031 0.0064 0.0071"/>
      <!-- a soft-looking box: compliant contact, rounded edges from capsules -->
      <geom name="target_bag" type="box" size="0.125 0.075 0.06" material="camo" friction="1.2 0.02 0.002"
            condim="4" solref="0.01 1" solimp="0.9 0.95 0.002"/>
      <geom type="capsule" size="0.012" fromto="-0.115 0 0.062 0.115 0 0.062" material="camo" contype="0" conaffinity="0"/>
    </body>

    <body name="sorting_box" pos="0 4 0.16">
      <freejoint name="sorting_box_free"/>
      <inertial pos="0 0 0" mass="12" diaginertia="0.4 0.6 0.8"/>
      <geom name="sorting_box" type="box" size="0.3 0.22 0.12" pos="0 0 0.03" material="sorting_box"/>
      <!-- casters: low-friction spheres stand in for wheels -->
      <geom type="sphere" size="0.04" pos="0.25 0.17 -0.12" friction="0.02 0.001 0.0001" priority="1" rgba="0.1 0.1 0.1 1"/>
      <geom type="sphere" size="0.04" pos="0.25 -0.17 -0.12" friction="0.02 0.001 0.0001" priority="1" rgba="0.1 0.1 0.1 1"/>
      <geom type="sphere" size="0.04" pos="-0.25 0.17 -0.12" friction="0.02 0.001 0.0001" priority="1" rgba="0.1 0.1 0.1 1"/>
      <geom type="sphere" size="0.04" pos="-0.25 -0.17 -0.12" friction="0.02 0.001 0.0001" priority="1" rgba="0.1 0.1 0.1 1"/>
    </body>

    <!-- distractors (bodies named distractor_*), parked in a row behind the robot -->
    <body name="distractor_toolbox" pos="-4 -3 0.09">
      <freejoint name="distractor_toolbox_free"/>
      <inertial pos="0 0 0" mass="2.0" diaginertia="0.01 0.02 0.025"/>
      <geom type="box" size="0.2 0.1 0.072" pos="0 0 -0.018" material="toolbox"/>
      <geom type="box" size="0.204 0.102 0.018" pos="0 0 0.072" material="toolbox"/>
      <geom type="cylinder" size="0.008 0.02" pos="0.1 0 0.11" material="toolbox_handle"/>
      <geom type="cylinder" size="0.008 0.02" pos="-0.1 0 0.11" material="toolbox_handle"/>
      <geom type="capsule" size="0.012" fromto="-0.1 0 0.13 0.1 0 0.13" material="toolbox_handle"/>
    </body>
    <body name="distractor_bottle" pos="-4 -2 0.1">
      <freejoint name="distractor_bottle_free"/>
      <inertial pos="0 0 0" mass="0.8" diaginertia="0.003 0.003 0.0008"/>
      <geom type="cylinder" size="0.04 0.1" material="bottle"/>
      <geom type="ellipsoid" size="0.04 0.04 0.024" pos="0 0 0.1" material="bottle" contype="0" conaffinity="0"/>
      <geom type="cylinder" size="0.018 0.02" pos="0 0 0.14" material="bottle" contype="0" conaffinity="0"/>
      <geom type="cylinder" size="0.021 0.01" pos="0 0 0.17" rgba="0.9 0.9 0.9 1" contype="0" conaffinity="0"/>
    </body>
    <body name="distractor_ball" pos="-4 -1 0.08">
      <freejoint name="distractor_ball_free"/>
      <inertial pos="0 0 0" mass="0.4" diaginertia="0.001 0.001 0.001"/>
      <geom type="sphere" size="0.08" material="ball" friction="1.0 0.05 0.05"/>
      <geom type="cylinder" size="0.0802 0.01" material="toolbox_handle" contype="0" conaffinity="0"/>
    </body>
    <body name="distractor_crate" pos="-4 0 0.12">
      <freejoint name="distractor_crate_free"/>
      <inertial pos="0 0 0" mass="1.5" diaginertia="0.02 0.03 0.035"/>
      <geom type="box" size="0.22 0.16 0.01" pos="0 0 -0.11" material="crate"/>
      <geom type="box" size="0.22 0.01 0.12" pos="0 0.15 0" material="crate"/>
      <geom type="box" size="0.22 0.01 0.12" pos="0 -0.15 0" material="crate"/>
      <geom type="box" size="0.01 0.16 0.12" pos="0.21 0 0" material="crate"/>
      <geom type="box" size="0.01 0.16 0.12" pos="-0.21 0 0" material="crate"/>
    </body>
  </worldbody>
</mujoco>
