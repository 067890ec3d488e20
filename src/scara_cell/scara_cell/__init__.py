"""The ROS 2 cell: controller, coordinator and replay nodes, the launcher, bags and their checks."""
