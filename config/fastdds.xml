<?xml version="1.0" encoding="UTF-8" ?>
<!--
  puma_osc's Fast DDS profile: the default writer's heartbeat every 50 ms instead of Fast DDS's
  3 s. A reliable reader acknowledges on a heartbeat, so with 3 s a node that waits at its
  shutdown for every subscription to acknowledge what it published (nodes/common.wait_for_acks)
  often waited its whole 2 s: the sim's last /clock samples were not acknowledged until the
  next periodic heartbeat. With 50 ms it waits some tens of milliseconds, and a sample lost
  on the wire is repaired within 50 ms. Nothing else of the ROS QoS changes: rmw_fastrtps still
  sets reliability, durability, history and depth from each publisher's QoS.

  bringup and the tests set FASTRTPS_DEFAULT_PROFILES_FILE to this file unless it (or
  FASTDDS_DEFAULT_PROFILES_FILE) is set already; for nodes started by hand:
    export FASTRTPS_DEFAULT_PROFILES_FILE=<share>/puma_osc/config/fastdds.xml
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="puma_osc_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>50000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
