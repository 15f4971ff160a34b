<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for the fivesix_tracking node graph (shared/ROS_NOTES.md, "Large messages").

  The default participant of every process gets a 64 MB shared-memory segment instead of Fast
  DDS's default (about 512 KB), which cannot hold several 434 KB depth images or 7 MB organised
  clouds in flight: between processes, p99 latency of 30 Hz clouds fell from 158 ms to 23 ms.
  UDPv4 stays for discovery and for peers on other hosts. Selected with
  FASTRTPS_DEFAULT_PROFILES_FILE (the launcher and the nodes set it when it is unset).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>fivesix_shm</transport_id>
      <type>SHM</type>
      <segment_size>67108864</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>fivesix_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="fivesix_default_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>fivesix_shm</transport_id>
        <transport_id>fivesix_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
