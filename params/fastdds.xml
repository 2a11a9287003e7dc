<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for 960x720 bgr8 images (2 MB each) at 30 fps between processes on one host.

  Why: with the default transports a best-effort (sensor data) 2 MB sample goes through a
  512 KB shared-memory segment / UDP fragments and most samples are lost (measured: 14-36 of
  150 images received at 30 Hz on loopback, 150 of 150 with this profile). A 16 MB
  shared-memory segment carries them whole; UDP stays on loopback (127.0.0.1) only.

  Use: FASTRTPS_DEFAULT_PROFILES_FILE=<this file> in the environment of every node (and of the
  test process). Fast DDS 2.14 (Jazzy) reads FASTRTPS_DEFAULT_PROFILES_FILE; the
  FASTDDS_DEFAULT_PROFILES_FILE spelling was not honoured by the PyPI wheels when measured.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>shm_large</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
        <maxMessageSize>4194304</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="tello_racing_large_images" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>shm_large</transport_id>
          <transport_id>udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
