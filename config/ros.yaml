# ROS-only settings of the node graph (ROS 2 params file). Physics, sensors and
# controller numbers live in the other files; nothing here changes the simulation
# result, only how the nodes exchange it. Shared settings are under /** so that each
# value lives once (all three nodes must agree on them); node-only ones under the
# node's own section.
/**:
  ros__parameters:
    # Lock-step: the plant publishes /clock and advances one control period only when
    # it holds the command of the current sample; every node uses sim time.
    # The launcher's --mode realtime sets use_sim_time false and time_mode realtime.
    use_sim_time: true
    ros:
      # "lockstep" (deterministic, equal to the offline simulation) or "realtime".
      time_mode: "lockstep"
      # A peer that stops answering mid-run ends the wait with an error after this
      # wall time [s] (the node's own stalls beyond 0.5 s not counted). Before the run
      # starts, nodes wait for their peers indefinitely.
      peer_timeout_s: 5.0
      # Control steps the swing table publishes ahead of /clock (off the critical path).
      lockstep_window_steps: 50
      # /clock every N control steps (1 = every step). Data stamps are exact either way;
      # N > 1 saves every use_sim_time node one message per step (what it gained:
      # docs/STATUS.md "How the graph got there"). Must be < the window.
      clock_every_steps: 10
      # Samples per message on isp/truth, isp/controller/signals and isp/reference
      # (analysis and feed-forward topics, off the control loop); the gyro, encoder,
      # base motion and torque commands stay one sample per message. An rclpy publish
      # costs about the same whatever its size (docs/STATUS.md "Speed").
      # block_steps + clock_every_steps must not exceed lockstep_window_steps.
      block_steps: 10
      qos:
        # gyro, encoder, torque command: subscription depth [messages], as deep as the
        # writers' history (record_depth): a lock-step controller fed faster than it
        # steps (a bag replayed at rate 1) queues the samples instead of losing them
        sensor_depth: 2000
        # base motion and reference; must exceed lockstep_window_steps + 2
        stream_depth: 100
        # ground truth and controller signals, and the writer history of every per-step
        # publisher, for recorders that may lag [messages]
        record_depth: 2000
      # SCHED_FIFO priority of every thread of the graph's processes (plant, controller,
      # isp_record; swing table, the launcher's recorder and isp_conformance 10 below),
      # both time modes; 0 = normal scheduling. On a loaded machine it is what keeps
      # the 1 kHz loop on time and the lock-step hand-offs short (figures:
      # docs/STATUS.md). Needs CAP_SYS_NICE or an rtprio limit (/etc/security/limits.conf);
      # refused -> a warning, normal scheduling, and /diagnostics says so (key
      # "scheduling"). Results do not depend on it.
      realtime_priority: 50
      # /diagnostics period on the wall (steady) clock [s]
      diagnostics_period_s: 1.0
      # Plant and swing table start only once a recorder announced that it matched all
      # the topics it records (isp-graph sets it, so that no sample is lost).
      wait_for_recorder: false

isp_plant:
  ros__parameters:
    ros:
      # Real-time mode: torque goes to zero when no command arrived for this long
      # (steady clock) [ms]. Fifty control periods, as long as the controller's supervisor
      # holds the torque through a gyro dropout (safety.gyro_timeout_s): holding the last
      # command through a stall of the controller of up to 50 ms costs nothing in Case 1
      # (peak error 0.314 mrad, as without), zeroing it after 10 ms cost LOS-rate peaks of
      # 0.1-1 rad/s per stall (docs/STATUS.md).
      watchdog_ms: 50.0
