# Command link: 2 periods delay + 0..1 jitter, 1 % of the commands lost, whole run.
# Use on top of case1/case2 or alone: isp-sim config/scenarios/case1.yaml config/scenarios/faults_command_link.yaml
# Safety supervisor on and mechanical stops modelled (docs/SAFETY.md); the fault is seeded
# by scenario.seed per member, so every controller meets the same fault.
/**:
  ros__parameters:
    scenario:
      name: "faults_command_link"
      duration_s: 4.0
isp_swing_table:
  ros__parameters:
    profile:
      type: "case1"
isp_controller:
  ros__parameters:
    safety:
      enabled: true
isp_plant:
  ros__parameters:
    plant:
      travel_limits:
        enabled: true
    faults:
      command_link:
        enabled: true
        start_s: 0.0
        duration_s: 1000000.0
        delay_steps: 2
        jitter_steps: 1
        loss_probability: 0.01
