<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>scara_control</name>
  <version>0.1.0</version>
  <description>ROS-free control laws (fuzzy adaptive ILC and baselines), batch engine, metrics</description>
  <maintainer email="scara-cell@example.com">SCARA cell maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>scara_sim</exec_depend>
  <exec_depend>scara_traj</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>scara_common</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
