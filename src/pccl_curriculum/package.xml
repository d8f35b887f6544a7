<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pccl_curriculum</name>
  <version>0.1.0</version>
  <description>Precision curricula for PCCL: decay schedules and the node that latches epsilon.</description>
  <maintainer email="maintainers@pccl-reach.dev">PCCL reach stack maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>pccl_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
