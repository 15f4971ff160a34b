<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for a fivesix_tracking graph spread over several hosts (issue 15): the
  segmenters on the PCs the Kinects hang off, fusion and the tracker on the robot's PC.

  Shared memory (64 MB segment, as config/fastdds_shm.xml) between the processes of one host,
  UDPv4 between hosts with 4 MB socket buffers: with the kernel's default buffers a split graph
  lost about 2000 datagrams per 45 s to receive-buffer overruns (fused sets missing a camera,
  latency p99 560-815 ms); with 4 MB, none (p99 270-295 ms). The kernel caps what a socket may
  ask for: raise net.core.rmem_max and net.core.wmem_max to at least 4194304 on every host
  (README, "Across hosts"). Selected with FASTRTPS_DEFAULT_PROFILES_FILE (`fivesix launch
  --role cameras|robot` sets it when it is unset).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>fivesix_shm</transport_id>
      <type>SHM</type>
      <segment_size>67108864</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>fivesix_udpv4_hosts</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="fivesix_hosts_participant" is_default_profile="true">
    <rtps>
      <sendSocketBufferSize>4194304</sendSocketBufferSize>
      <listenSocketBufferSize>4194304</listenSocketBufferSize>
      <userTransports>
        <transport_id>fivesix_shm</transport_id>
        <transport_id>fivesix_udpv4_hosts</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
