<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS transports for the suite on two computers joined by a network link (README,
     "Keeping the graph private"). Export on both computers:
       FASTRTPS_DEFAULT_PROFILES_FILE=<repo>/config/fastdds_two_hosts.xml
       ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST   (no multicast, neither sent nor heard)
       ROS_STATIC_PEERS=<the other computer's address on the link>
     tests/integration/test_two_hosts.py runs the suite so over a link with 5 ms delay and 1 %
     packet loss.
     Shared memory between the nodes of one computer, with a 16 MB segment as in
     config/fastdds.xml: with LOCALHOST, rmw_fastrtps adds a shared-memory transport of the
     default 512 KB to the profile's, too small for two 360 KB images (a best-effort subscriber
     then loses a third of the stereo pairs); listed first, this one carries them. Fast DDS uses
     shared memory only between participants of the same host.
     UDPv4 between the computers, on every interface: a 360 KB image travels as 6 datagrams of
     up to 64 KB, each split into IP fragments at the link's MTU. The socket buffers hold several
     stereo pairs (4 MB each; the kernel grants at most net.core.rmem_max / wmem_max: set both to
     4194304 or more on each computer). To keep the suite off the computers' other networks
     (Wi-Fi, the building's LAN), add to the UDPv4 descriptor, with each computer's own address,
       <interfaceWhiteList><address>127.0.0.1</address><address>ADDRESS ON THE LINK</address>
       </interfaceWhiteList> -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_large</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp_two_hosts</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
      <maxMessageSize>65500</maxMessageSize>
      <!-- Participants tried at each static peer (the suite has up to 6 per computer). -->
      <maxInitialPeersRange>16</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="two_hosts_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_large</transport_id>
        <transport_id>udp_two_hosts</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
