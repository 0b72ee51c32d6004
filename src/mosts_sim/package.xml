<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mosts_sim</name>
  <version>0.2.0</version>
  <description>The simulated MOSTS hardware: the plant node (same interface as mosts_driver), the batch mission runner and the MCU emulator for hardware-in-the-loop runs.</description>
  <maintainer email="mosts-dev@example.com">MOSTS developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>scvt_core</exec_depend>
  <exec_depend>scvt_ros</exec_depend>
  <exec_depend>scvt_msgs</exec_depend>
  <exec_depend>mosts_driver</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
