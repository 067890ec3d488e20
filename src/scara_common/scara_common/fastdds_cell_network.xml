<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile of a cell reachable from other machines: what the launcher gives its
     nodes (scara_cell.processes.node_env) when the user sets no profile of their own and
     ROS_AUTOMATIC_DISCOVERY_RANGE is SUBNET (or OFF, SYSTEM_DEFAULT): Fast DDS's default
     transports, and every participant announces itself every 250 ms instead of every 3 s,
     so a new participant (the coordinator, a graph check, ros2 node list) sees the cell
     within about a second. Measured here: cell up 3.0 s -> 0.65 s. The loopback-only
     default is fastdds_cell.xml. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="scara_cell" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>250000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
