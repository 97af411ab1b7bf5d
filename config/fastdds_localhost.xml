<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile set by env.sh (FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE)
  when ROS_AUTOMATIC_DISCOVERY_RANGE is LOCALHOST and the user has no profile of their own.

  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST only limits where a participant *looks* for peers: its
  UDP sockets still listen on every interface, so a participant elsewhere that knows the address
  can still discover it and exchange data. This profile replaces the built-in transports with
  UDPv4 bound to the loopback interface only, plus shared memory (local by nature): nothing
  arrives from, or leaves to, another interface. Opting out: docs/security.md.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>exo_udpv4_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>exo_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="exo_localhost_transports" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>exo_udpv4_loopback</transport_id>
          <transport_id>exo_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
