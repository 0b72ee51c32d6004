<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mosts_analysis</name>
  <version>0.2.0</version>
  <description>Recording and offline analysis of MOSTS runs: rosbag2 tooling (storage, CDR decoding, salvage), the per-mission energy account against the paper, figures, and the recorder node.</description>
  <maintainer email="mosts-dev@example.com">MOSTS developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>scvt_core</exec_depend>
  <!-- bag_from_batch: bags from the batch mode (mosts_sim.batch) -->
  <exec_depend>mosts_sim</exec_depend>
  <exec_depend>scvt_ros</exec_depend>
  <exec_depend>scvt_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <!-- optional: the fleet on a Dask cluster (energy_fleet with a scheduler); a LocalCluster in the tests -->
  <test_depend>python3-dask</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
