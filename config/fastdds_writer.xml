<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS default writer profile of the wip_control processes (wip_control.ros.middleware).

  One change from the Fast DDS defaults: a NACK suppression duration of 10 ms instead of 0.
  With 0, every sample sent to a reliable reader (re)arms that reader's NACK-suppression timer,
  and arming an idle timer wakes the participant's event thread: one extra thread wake-up per
  reader per message, ~11 per control step of the lockstep graph. With 10 ms the timer is
  still armed when the next sample (1 ms later) goes out, so it is armed at most ~100 times
  a second per reader. What the setting means (RTPS 8.4.7.1): a NACK that arrives within
  10 ms of the sample's sending is ignored; the reader asks again on the writer's next
  heartbeat, so a repair can come later, never not at all. Every other writer setting stays
  at its default, and the ROS QoS of each topic still applies.

  Used only when the environment names no profile file of its own
  (FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE) and WIP_FASTDDS_PROFILE is
  not "off". Measured in bench/bench_middleware.py and bench/bench_graph.py (README).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="wip_control_writer" is_default_profile="true">
      <times>
        <nackSupressionDuration>
          <sec>0</sec>
          <nanosec>10000000</nanosec>
        </nackSupressionDuration>
      </times>
    </data_writer>
  </profiles>
</dds>
