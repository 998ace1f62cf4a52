<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Optional Fast DDS profile (a performance option, not needed for correctness) for
  640 x 480 PointCloud2 (4.9 MB per message) between processes on one machine.
  Fast DDS's default shared-memory segment (0.5 MB) cannot hold one cloud, so large
  messages go as UDP fragments over loopback; the clothgrasp nodes subscribe RELIABLE
  to a reliable publisher, so lost fragments are sent again and no frame is lost,
  but a BEST_EFFORT publisher (a driver with the sensor-data profile) loses a cloud
  per lost fragment.  This profile gives the shared-memory transport a 64 MB segment
  (several clouds in flight, no fragments) and keeps UDPv4 (bigger socket buffers)
  for discovery and other hosts.  Export it in every process, the driver's too:

    export FASTDDS_DEFAULT_PROFILES_FILE=$PWD/config/fastdds_large_messages.xml
    export FASTRTPS_DEFAULT_PROFILES_FILE=$FASTDDS_DEFAULT_PROFILES_FILE
    clothgrasp_bringup ...      (or each node, and the camera driver, in this environment)

  `clothgrasp bench --graph --dds-profile shm` and the launch file's
  fastdds_profile argument use it.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>clothgrasp_shm</transport_id>
      <type>SHM</type>
      <segment_size>67108864</segment_size>
      <port_queue_capacity>512</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>clothgrasp_udp</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="clothgrasp_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>clothgrasp_shm</transport_id>
        <transport_id>clothgrasp_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
