<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the quadruped_grasp graph (grasp_launch sets FASTRTPS_DEFAULT_PROFILES_FILE
  to this file for every node it starts, unless the variable is set already; docs/running.md).

  Why: a 640 x 480 colour image is ~0.9 MB, sent as ~15 fragments. Fast DDS repairs a lost
  fragment of a reliable sample only at the writer's next heartbeat, every 3 s by default: in
  lockstep with perception in the loop, some frames then reached gdc 0.5-3 s late and the whole
  simulation waited (perception waits p99 2.7 s, real-time factor ~0.25). A 50 ms heartbeat and
  1 ms NACK responses bound a repair to tens of milliseconds (p99 < 0.1 s). Larger socket
  buffers (the kernel caps them at net.core.rmem_max / wmem_max) keep bursts of fragments from
  overflowing a receiver's UDP buffer when images cross a network.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="quadruped_grasp_participant" is_default_profile="true">
    <rtps>
      <sendSocketBufferSize>4194304</sendSocketBufferSize>
      <listenSocketBufferSize>4194304</listenSocketBufferSize>
    </rtps>
  </participant>
  <publisher profile_name="quadruped_grasp_publisher" is_default_profile="true">
    <times>
      <initialHeartbeatDelay><sec>0</sec><nanosec>10000000</nanosec></initialHeartbeatDelay>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
      <nackResponseDelay><sec>0</sec><nanosec>1000000</nanosec></nackResponseDelay>
    </times>
  </publisher>
  <subscriber profile_name="quadruped_grasp_subscriber" is_default_profile="true">
    <times>
      <heartbeatResponseDelay><sec>0</sec><nanosec>1000000</nanosec></heartbeatResponseDelay>
    </times>
  </subscriber>
</profiles>
