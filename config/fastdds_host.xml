<?xml version="1.0" encoding="UTF-8" ?>
<!-- drive_ros default: DDS only on this host (shared memory, and UDP on the loopback interface
     only), so a run cannot be discovered or reached from another host or network namespace,
     whatever that peer configures. drive-ros run and bench.launch.py use it unless you set
     FASTDDS_DEFAULT_PROFILES_FILE yourself or choose network:=any (README, "Containment"). -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>drive_ros_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>drive_ros_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="drive_ros_host_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>drive_ros_shm</transport_id>
          <transport_id>drive_ros_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <!-- A reliable reader asks for what it missed 1 ms after it matched a writer (Fast DDS: 70 ms),
         so a short-lived publisher (a one-shot ros2 topic pub keeps alive 0.1 s) is still there to
         resend a message it published before this reader had discovered it. -->
    <data_reader profile_name="drive_ros_readers" is_default_profile="true">
      <times>
        <initial_acknack_delay><sec>0</sec><nanosec>1000000</nanosec></initial_acknack_delay>
        <heartbeat_response_delay><sec>0</sec><nanosec>1000000</nanosec></heartbeat_response_delay>
      </times>
    </data_reader>
  </profiles>
</dds>
