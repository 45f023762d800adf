# Gyro dropouts: a 3 ms gap (held torque) at 2 s, a 20 ms gap (latched fault) at 3 s is in faults_gyro_lost.yaml.
# Use on top of case1/case2 or alone: isp-sim config/scenarios/case1.yaml config/scenarios/faults_gyro_dropout.yaml
# Safety supervisor on and mechanical stops modelled (docs/SAFETY.md); the fault is seeded
# by scenario.seed per member, so every controller meets the same fault.
/**:
  ros__parameters:
    scenario:
      name: "faults_gyro_dropout"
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
        duration_s: 0.003
        probability: 1.0
        mode: "nan"
