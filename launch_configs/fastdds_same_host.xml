<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for ROS 2 tools (ros2cli, rclcpp/rclpy with rmw_fastrtps) on the same
  host as our nodes: UDP over loopback only, with big socket buffers for the clouds.

  Why loopback: the DDS layer of our nodes (RustDDS 0.15.1) writes every fragmented
  sample that carries inline QoS with a stray byte, and a service reply always carries
  its request's identity there; Fast DDS drops such fragments, so a reply that needs
  fragmenting never arrives. RustDDS fragments what does not fit one datagram of the
  reader's path: about 1.3 KB of reply on an Ethernet interface, 64 KB on loopback. With
  this profile the tool's readers are reachable only over loopback and replies of up to
  64 KB (`ros2 param dump` of any of our nodes) arrive whole. Without it, replies over
  about 1.3 KB are lost (the README's "Services and large replies").
  Use with:
    sudo sysctl -w net.core.rmem_max=4194304
    export FASTDDS_DEFAULT_PROFILES_FILE=/path/to/fastdds_same_host.xml
    export FASTRTPS_DEFAULT_PROFILES_FILE=$FASTDDS_DEFAULT_PROFILES_FILE   # Jazzy and older
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="same_host" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <listenSocketBufferSize>4194304</listenSocketBufferSize>
      <sendSocketBufferSize>4194304</sendSocketBufferSize>
    </rtps>
  </participant>
</profiles>
