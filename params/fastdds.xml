<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS settings of every process of the graph (scripts/env.sh sets FASTRTPS_DEFAULT_PROFILES_FILE to
     this file; ROS QoS still decides reliability, history and depth). A reliable writer learns that its
     readers have everything from their acknowledgements, which answer its heartbeats: Fast DDS's default
     heartbeat period is 3 s, so a process that waits for the acknowledgement of its last messages before
     it exits (the plant at the end of a run) could wait that long. 50 ms.
     A participant announces itself every leaseAnnouncement period after its first few announcements: a process
     that missed those (seen in about half the starts of a run: the run's listener then saw the plant 3 s late,
     Fast DDS's default period) learns of it at the next one. 250 ms. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="tiltrotor_default_participant" is_default_profile="true">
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
  <data_writer profile_name="tiltrotor_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
