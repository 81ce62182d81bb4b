<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>quadruped_grasp</name>
  <version>0.1.0</version>
  <description>
    Grasp detection (YOLOv5 + DES-LGCNN) and visibility-aware joint trajectory planning for a
    quadruped robot with a 5-DoF manipulator and wrist RGB-D camera, with PID joint controllers
    and a MuJoCo stand-in for the hardware.
  </description>
  <maintainer email="maintainers@quadruped-grasp.invalid">quadruped_grasp maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>vision_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-onnxruntime-pip</exec_depend>
  <!-- No rosdep key in the rosdistro index for these (rosdep/python.yaml, rosdep/base.yaml);
       pip installs them (requirements.in, docs/running.md "Dependencies without a rosdep key"):
       onnx (exporting the nets: des_lgcnn export, the int8 models; pip install onnx),
       ompl (the planning baselines of grasp_eval: its Python bindings, pip install ompl; the
       ROS package ompl is the C++ library without them),
       ray (optional: grasp_scenario with a Ray cluster; pip install ray).
       mpl_toolkits comes with python3-matplotlib. The control_msgs action servers are created
       only where control_msgs is installed (not on PyPI). -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
