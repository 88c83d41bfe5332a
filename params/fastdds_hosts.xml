<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS settings of a graph that spans hosts (scripts/run.sh --host-role world|nuc; graph/hosts.py sets
     FASTRTPS_DEFAULT_PROFILES_FILE to this file instead of fastdds.xml). Discovery stays LOCALHOST and reaches
     the other host only through ROS_STATIC_PEERS (unicast to the named addresses; no multicast on any network).
     UDPv4 only: with the built-in shared-memory transport two "hosts" on one machine (network namespaces) pick
     shared memory, which ROS_STATIC_PEERS cannot reach and which no link between them would carry (measured
     here: 0 of ~110 messages delivered; UDP only: all). The writers' 50 ms heartbeat as in fastdds.xml. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>tiltrotor_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="tiltrotor_hosts_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>tiltrotor_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="tiltrotor_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
