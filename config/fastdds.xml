<?xml version="1.0" encoding="UTF-8" ?>
<!--
  puma_osc's Fast DDS profile: faster discovery and acknowledgements on a small graph. Nothing of
  the ROS QoS changes: rmw_fastrtps still sets reliability, durability, history and depth from
  each publisher's and subscription's QoS, and ROS_AUTOMATIC_DISCOVERY_RANGE still decides
  where discovery goes.

  * Participant announcements: 20 at 100 ms after a participant starts (Fast DDS: 5), then every
    0.5 s (Fast DDS: 3 s). Nodes started together come up over a second or two (their imports);
    one created after another's five initial announcements found it only at the next periodic
    one, so bringup's start gate opened 2.5-3 s after the last node was up in most runs here,
    and in 0.03-0.13 s with this profile.
  * A participant's lease of 1.5 s (Fast DDS: 20 s), renewed by the announcements every 0.5 s:
    a node killed with SIGKILL says no goodbye, and its endpoints stayed matched for up to 20 s,
    so a restarted servo (or parameter node) counted as a second publisher for that long and
    the command authority refused both. Now the dead one is dropped within 1.5 s. The wire
    carries no more than before (the announcements were every 0.5 s already). A node cut off
    or stopped for longer than the lease is dropped too; when it is heard again its writers
    match again but the ROS graph no longer names them, and the command authority knows them
    by their GIDs (docs/clock-and-safety.md, "A node lost and taken back").
  * Socket buffers of 4 MiB (the kernel caps them at net.core.rmem_max / wmem_max; the OS
    default is 208 KiB). Between emulated hosts (the two-host study, UDPv4 only) a starved
    recorder's socket overflowed (37 UDP RcvbufErrors in one lockstep run) and samples were
    lost; with 4 MiB there were none. On one host the samples go through shared memory.
  * The default writer's heartbeat every 50 ms (Fast DDS: 3 s). A reliable reader acknowledges
    on a heartbeat, so a node that waits at its shutdown until every subscription acknowledged
    what it published (puma_osc.ros.node.wait_for_acks, at most 2 s) often waited the whole 2 s for
    the sim's last /clock samples; now tens of milliseconds. A sample lost on the way is
    repaired within 50 ms.

  bringup, the benchmarks and the tests set FASTRTPS_DEFAULT_PROFILES_FILE to this file unless
  it (or FASTDDS_DEFAULT_PROFILES_FILE) is set already. For nodes started by hand:
    export FASTRTPS_DEFAULT_PROFILES_FILE=<prefix>/share/puma_osc/config/fastdds.xml
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="puma_osc_participant" is_default_profile="true">
      <rtps>
        <sendSocketBufferSize>4194304</sendSocketBufferSize>
        <listenSocketBufferSize>4194304</listenSocketBufferSize>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>20</count>
              <period>
                <sec>0</sec>
                <nanosec>100000000</nanosec>
              </period>
            </initialAnnouncements>
            <leaseDuration>
              <sec>1</sec>
              <nanosec>500000000</nanosec>
            </leaseDuration>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>500000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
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
