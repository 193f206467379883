<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for ROS 2 peers (rclcpp/rclpy with rmw_fastrtps) that receive our
  point clouds. With its default 208 KiB socket buffer Fast DDS loses PointCloud2 samples
  of about 150 KB and more coming from a UDP-only peer (most 176 x 132 camera frames; see
  the README's table). With this profile every size up to 3.7 MB arrived at 10 and 25 Hz.
  Use with:
    sudo sysctl -w net.core.rmem_max=4194304
    export FASTDDS_DEFAULT_PROFILES_FILE=/path/to/fastdds_big_buffers.xml
    export FASTRTPS_DEFAULT_PROFILES_FILE=$FASTDDS_DEFAULT_PROFILES_FILE   # Jazzy and older
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="big_socket_buffers" is_default_profile="true">
    <rtps>
      <listenSocketBufferSize>4194304</listenSocketBufferSize>
      <sendSocketBufferSize>4194304</sendSocketBufferSize>
    </rtps>
  </participant>
</profiles>
