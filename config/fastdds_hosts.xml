<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant defaults for the emulated hosts (puma_osc.tools.two_hosts, through
     FASTRTPS_DEFAULT_PROFILES_FILE): socket buffers of 4 MiB (the kernel caps them at
     net.core.rmem_max / wmem_max). With the OS default (208 KiB) a starved recorder's socket
     overflowed (UDP RcvbufErrors on its host) and a KEEP_LAST 10 writer at 1 kHz could not
     repair the loss. Transports: UDPv4 only (FASTDDS_BUILTIN_TRANSPORTS=UDPv4). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="puma_osc_hosts" is_default_profile="true">
    <rtps>
      <sendSocketBufferSize>4194304</sendSocketBufferSize>
      <listenSocketBufferSize>4194304</listenSocketBufferSize>
    </rtps>
  </participant>
</profiles>
