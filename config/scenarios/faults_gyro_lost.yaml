# Gyro lost for 0.3 s at 2 s: longer than safety.gyro_lost_latch_s (0.2 s), the supervisor latches a fault (zero torque).
# Use on top of case1/case2 or alone: isp-sim config/scenarios/case1.yaml config/scenarios/faults_gyro_lost.yaml
# Safety supervisor on and mechanical stops modelled (docs/SAFETY.md); the fault is seeded
# by scenario.seed per member, so every controller meets the same fault.
/**:
  ros__parameters:
    scenario:
      name: "faults_gyro_lost"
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
      gyro_dropout:
        enabled: true
        start_s: 2.0
        duration_s: 0.3
        probability: 1.0
        mode: "nan"
