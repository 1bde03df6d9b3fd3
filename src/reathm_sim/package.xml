<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>reathm_sim</name>
  <version>0.1.0</version>
  <description>Simulator of everything physical in a ReaTHM test: moored platform, cables, J-3 winch plants, load cells, motion capture, and the ideal unpartitioned twin.</description>
  <maintainer email="reathm-cdpr@ntnu.no">ReaTHM-CDPR developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>reathm_common</exec_depend>
  <exec_depend>reathm_allocation</exec_depend>
  <exec_depend>reathm_numerical</exec_depend>
  <exec_depend>reathm_winch_driver</exec_depend>
  <exec_depend>reathm_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <!-- canopen (python-canopen) from PyPI: requirements.txt -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
