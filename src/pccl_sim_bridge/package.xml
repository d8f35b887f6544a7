<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pccl_sim_bridge</name>
  <version>0.1.0</version>
  <description>The arm side of PCCL: UR5e description, Pinocchio FK, goal sampler, MuJoCo simulator and the arm nodes.</description>
  <maintainer email="maintainers@pccl-reach.dev">PCCL reach stack maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>pccl_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <!-- MuJoCo 4.0.1 comes from PyPI (docker/ and requirements.txt pin it) -->
  <exec_depend>python3-mujoco-pip</exec_depend>
  <!-- the viewer's web page and its playback of recordings (requirements.txt pins them) -->
  <exec_depend>python3-viser-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
