<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS transports for the suite (ros_ws/env.sh exports FASTRTPS_DEFAULT_PROFILES_FILE).
     Shared memory with a 16 MB segment: with the default 512 KB segment a best-effort
     (sensor-data) subscriber loses stereo pairs, because two 360 KB images do not fit in it.
     UDP only on the loopback interface, so nothing leaves the machine. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_large</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp_local</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="default_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_large</transport_id>
        <transport_id>udp_local</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
