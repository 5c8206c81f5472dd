<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS on one machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST): shared memory with segments that hold a
     640x480 depth image, and UDP on loopback only with socket buffers that hold one. With Fast DDS's defaults
     (512 KiB segments, the OS's 208 KiB socket buffers) a 1.2 MB image travels as UDP fragments and a best-effort
     reader loses about one in five on this 2-core machine. safelang/ros/ros2.py uses this file unless a profile
     is configured already. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>safelang_shm</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>safelang_loopback</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="safelang_loopback" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>safelang_shm</transport_id>
        <transport_id>safelang_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
