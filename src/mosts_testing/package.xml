<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mosts_testing</name>
  <version>0.2.0</version>
  <description>Test-only fixtures shared by the MOSTS packages: node processes, ROS domains, test plants.</description>
  <maintainer email="mosts-dev@example.com">MOSTS developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>scvt_core</exec_depend>
  <exec_depend>scvt_msgs</exec_depend>
  <exec_depend>python3-pytest</exec_depend>
  <exec_depend>scvt_ros</exec_depend>
  <exec_depend>mosts_bringup</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>unique_identifier_msgs</exec_depend>
  <exec_depend>ament_flake8</exec_depend>
  <exec_depend>ament_pep257</exec_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
