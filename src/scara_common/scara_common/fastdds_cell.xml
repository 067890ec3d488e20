<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile the cell's launcher gives its nodes by default (scara_cell.processes
     .node_env: the user sets no profile of their own, ROS_AUTOMATIC_DISCOVERY_RANGE unset or
     LOCALHOST): every socket on loopback. Shared memory plus UDPv4 restricted to 127.0.0.1
     (interface allowlist), discovery by unicast to 127.0.0.1 (up to 32 participants, as
     rmw_fastrtps's LOCALHOST mode) and no multicast. node_env then sets the range to
     SYSTEM_DEFAULT, because rmw_fastrtps's LOCALHOST mode adds a UDP transport of its own,
     open to every interface, beside the profile's (measured: 0.0.0.0 and the external
     address). Participants announce themselves every 250 ms instead of every 3 s, so a new
     one (the coordinator, a graph check, ros2 node list) sees the cell within about a second
     (cell up 3.0 s -> 0.65 s). ROS tools in a LOCALHOST shell see the cell as before.
     Reachable from other machines: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (fastdds_cell_network.xml). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>scara_loopback_udp</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <interfaces>
        <allowlist>
          <interface name="127.0.0.1"/>
        </allowlist>
      </interfaces>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>scara_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="scara_cell" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>scara_shm</transport_id>
        <transport_id>scara_loopback_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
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
