<?xml version="1.0"?>
<package format="3">
  <name>scara_external_example</name>
  <version>0.1.0</version>
  <description>An external controller for the SCARA cell written only against
    docs/protocol.md (PD-type ILC, no feedforward): ros2 run scara_external_example
    pd_ilc_controller</description>
  <maintainer email="scara@example.com">scara</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
