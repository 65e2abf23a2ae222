<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS defaults for the quadsitl graph (ros2_ws/env.sh points FASTRTPS_DEFAULT_PROFILES_FILE here).
     A reliable writer announces what it has (a heartbeat) every 50 ms instead of Fast DDS's
     3 s, so a sample a busy reader lost (its shared-memory port full) is repaired within a
     few steps' wall time, long before any lockstep watchdog (run.timeout_s, 2 s). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="quadsitl_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
